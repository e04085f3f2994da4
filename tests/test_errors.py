"""Bad input a user meets ends in one clear line and exit status 2, never a traceback (issue #10)."""

from __future__ import annotations

from pathlib import Path

import pytest

from planrl.cli import main
from planrl.data.cli import data_main
from planrl.errors import ConfigError, DataError, MissingFileError, PlanRLError, find_planrl_error
from tests._support import TINY_CROWDNAV, TINY_DDIM, TINY_ETH, TINY_MODEL, TINY_PRETRAIN_SAMPLER, stage


def _one_line_error(capsys: pytest.CaptureFixture, argv: list[str], prefix: str = "planrl: error: ") -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err and err[-1].startswith(prefix), err[-5:]
    assert not any("Traceback" in line for line in err)
    return err[-1]


def _eth_pretrain(*extra: str) -> list[str]:
    return ["fit", *stage("pretrain/eth_ucy.yaml"), *TINY_ETH, *TINY_MODEL, *TINY_PRETRAIN_SAMPLER, *extra]


def test_missing_data_root_is_one_line(capsys: pytest.CaptureFixture) -> None:
    argv = _eth_pretrain("--data.forecast_ckpt", "null", "--data.data_root", "/tmp/planrl-no-such-root")
    line = _one_line_error(capsys, argv)
    assert "/tmp/planrl-no-such-root" in line and "PLANRL_DATA_DIR" in line


def test_missing_forecaster_names_the_command_that_makes_it(capsys: pytest.CaptureFixture) -> None:
    line = _one_line_error(capsys, _eth_pretrain("--data.forecast_ckpt", "/tmp/no/forecaster.ckpt"))
    assert "/tmp/no/forecaster.ckpt" in line and "planrl fit $(planrl configs forecaster eth_ucy)" in line


def test_missing_backbone_names_the_command_that_makes_it(capsys: pytest.CaptureFixture) -> None:
    argv = ["fit", *stage("finetune/eth_ucy.yaml"), "--data.forecast_ckpt", "null"]
    line = _one_line_error(capsys, [*argv, "--model.init_args.init_ckpt", "/tmp/no/backbone.ckpt"])
    assert "/tmp/no/backbone.ckpt" in line and "planrl fit $(planrl configs pretrain " in line


def test_unknown_reward_is_one_line_that_lists_the_known_ones(capsys: pytest.CaptureFixture) -> None:
    argv = ["fit", *stage("finetune/eth_ucy.yaml"), "--model.init_args.reward_weights", "{colision: 1}"]
    line = _one_line_error(capsys, argv)
    assert "unknown reward 'colision'" in line and "'collision'" in line


def test_missing_ckpt_path_fails_before_any_data_loads(capsys: pytest.CaptureFixture) -> None:
    argv = ["test", *stage("pretrain/eth_ucy.yaml"), "--data.forecast_ckpt", "null"]
    line = _one_line_error(capsys, [*argv, "--data.data_root", "/tmp/nope", "--ckpt_path", "/tmp/no.ckpt"])
    assert line == "planrl: error: --ckpt_path /tmp/no.ckpt does not exist"  # not the data root's error


def test_unknown_split_is_one_line(capsys: pytest.CaptureFixture) -> None:
    line = _one_line_error(capsys, _eth_pretrain("--data.forecast_ckpt", "null", "--data.split", "foo"))
    assert "unknown ETH-UCY split 'foo'" in line and "zara1" in line


def test_debug_shows_the_traceback() -> None:
    with pytest.raises(ConfigError, match="unknown ETH-UCY split"):
        main([*_eth_pretrain("--data.forecast_ckpt", "null", "--data.split", "foo"), "--debug"])


def test_help_lists_data_and_not_predict(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "data " in out and "planrl data --help" in out
    assert "{fit,validate,test}" in out and "predict" not in out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--episodes", "3"], "episodes=3"),
        (["--episodes", "30", "--workers", "-1"], "workers=-1"),
    ],
)
def test_crowdnav_generation_refuses_what_would_leave_a_split_empty(
    capsys: pytest.CaptureFixture, tmp_path: Path, args: list[str], message: str
) -> None:
    assert data_main(["crowdnav", *args, "--out", str(tmp_path / "cn")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("planrl data: error: ") and message in err and len(err.splitlines()) == 1
    assert not (tmp_path / "cn" / "manifest.json").exists()


def test_corrupt_crowdnav_manifest_names_its_file_and_line(tmp_path: Path) -> None:
    from planrl.data.crowdnav import load_generated

    (tmp_path / "manifest.json").write_text('{"splits": {\n  "val": oops}\n')
    with pytest.raises(DataError, match=r"manifest\.json:2: not valid JSON.*regenerate"):
        load_generated(tmp_path, "val")


def test_error_classes_keep_their_builtin_bases_and_are_found_through_wrappers() -> None:
    assert issubclass(ConfigError, ValueError) and issubclass(MissingFileError, FileNotFoundError)
    inner = ConfigError("the real reason")
    try:
        try:
            raise inner
        except ConfigError as err:
            raise ValueError("Does not validate against any of the Union subtypes") from err
    except ValueError as wrapped:
        assert find_planrl_error(wrapped) is inner
    assert find_planrl_error(ValueError("plain")) is None
    try:  # an internal failure while handling a user error is not that error
        try:
            raise ConfigError("handled")
        except ConfigError:
            raise KeyError("a bug") from None
    except KeyError as bug:
        assert find_planrl_error(bug) is None
    assert isinstance(inner, PlanRLError)


def test_table1_never_overwrites_results_with_fewer_rows(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    import json

    import pandas as pd

    from planrl.experiments import runner
    from reports.paper import table1

    committed = pd.DataFrame(
        [{"method": "Backbone", "dataset": "crowdnav", "metric": "test/ade", "mean": 0.43, "std": 0.0,
          "n_seeds": 3, "values": "0.43 0.43 0.43", "seeds": "0 1 2"}]
    )  # fmt: skip
    out = tmp_path / "out"
    out.mkdir()
    (out / "table1.csv").write_text(committed.to_csv(index=False))
    monkeypatch.setattr(table1, "OUT", out)
    monkeypatch.setattr(runner, "RUNS", tmp_path / "runs")
    monkeypatch.setattr(table1, "reference_results", lambda ds: {})
    # A fresh clone with no runs: the committed row is kept (and said so), not replaced by nothing.
    table1.main(["--render-only", "--datasets", "crowdnav", "--seeds", "7"])
    kept = pd.read_csv(out / "table1.csv")
    assert kept.loc[kept.method == "Backbone", "n_seeds"].tolist() == [3]
    assert "Backbone / crowdnav" in json.loads((out / "table1_provenance.json").read_text())[
        "kept_from_previous_call"]["cells"]  # fmt: skip
    # One seed where the table holds three: refused, and the file is untouched.
    before = (out / "table1.csv").read_text()
    result = table1.Run("pretrain", "crowdnav", 7).results
    result.parent.mkdir(parents=True)
    result.write_text(json.dumps({"metrics": {"test/ade": 0.5}, "seed": 7}))
    with pytest.raises(SystemExit) as exit_info:
        table1.main(["--render-only", "--datasets", "crowdnav", "--seeds", "7"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "refusing to overwrite" in err and "Backbone / crowdnav (3 seeds there, 1 now)" in err
    assert (out / "table1.csv").read_text() == before


def test_a_fine_tune_with_another_network_than_its_backbone_names_the_options(
    capsys: pytest.CaptureFixture, crowdnav_backbone: dict[str, Path]
) -> None:
    argv = ["fit", *stage("finetune/crowdnav.yaml"), *TINY_CROWDNAV, *TINY_MODEL, *TINY_DDIM,
            "--data.forecast_ckpt", "null",
            "--model.init_args.init_ckpt", str(crowdnav_backbone["backbone"]),
            "--model.init_args.net.init_args.d_model", "24"]  # fmt: skip
    line = _one_line_error(capsys, argv)
    assert "d_model: 24 here, 16 in the checkpoint" in line and "conf/model/<dataset>.yaml" in line
