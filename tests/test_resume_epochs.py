"""logged_epochs: how far a run's CSV logs got, to tell when a resume re-trains epochs."""

from __future__ import annotations

from planrl.experiments.resume import logged_epochs


def test_logged_epochs_reads_every_log_version(tmp_path) -> None:
    assert logged_epochs(tmp_path) == 0
    first, second = tmp_path / "logs" / "version_0", tmp_path / "logs" / "version_1"
    first.mkdir(parents=True)
    second.mkdir()
    (first / "metrics.csv").write_text("epoch,step,val/ade\n0,99,0.5\n1,199,\n4,499,0.4\n")
    (second / "metrics.csv").write_text("epoch,step,val/ade\n2,299,0.45\n")
    assert logged_epochs(tmp_path) == 5  # epochs 0..4 were logged
    (second / "metrics.csv").write_text("step,loss\n1,2\n")  # not a per-epoch log: ignored
    assert logged_epochs(tmp_path) == 5
