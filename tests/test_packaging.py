"""An install without the training extras, a pip install without the checkout's configs, and
``make setup``'s choice of torch build: each ends in one line that says what to do, or in the right build."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from planrl.cli import main
from planrl.experiments import compose

REPO = Path(__file__).resolve().parents[1]
CPU_INDEX = "--extra-index-url https://download.pytorch.org/whl/cpu"


def _without(module: str, argv: list[str]) -> subprocess.CompletedProcess:
    """``planrl <argv>`` in a process where ``module`` cannot be imported, as if never installed."""
    code = f"import sys; sys.modules[{module!r}] = None; from planrl.cli import main; main({argv!r})"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=120)


@pytest.mark.parametrize("module", ["lightning", "jsonargparse"])
@pytest.mark.parametrize(
    "argv", [["fit", "-c", "conf/pretrain/crowdnav.yaml"], ["configs", "pretrain", "crowdnav"]]
)
def test_without_the_training_extras_the_cli_says_what_to_install(module: str, argv: list[str]) -> None:
    proc = _without(module, argv)
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == "" and "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"planrl: error: the planrl command needs planrl's training extras ({module} is not installed): "
        "pip install 'planrl[train]'"
    ]


def test_the_training_extras_are_what_the_cli_checks_for() -> None:
    import tomllib

    from planrl.cli import TRAIN_MODULES

    extras = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    train = " ".join(extras["train"])
    for module in TRAIN_MODULES:
        # yaml comes with lightning and jsonargparse (PyYAML); the others are named in the extra
        assert module == "yaml" or module in train, module


def test_configs_outside_a_checkout_is_one_line(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(compose, "REPO", tmp_path)  # where a pip install puts planrl: no conf/ beside it
    with pytest.raises(SystemExit) as exit_:
        main(["configs", "pretrain", "crowdnav"])
    assert exit_.value.code == 2
    out, err = capsys.readouterr()
    assert out == ""
    [line] = err.strip().splitlines()
    assert line.startswith("planrl: error: the configs are read from a checkout of the planrl repository")
    assert str(tmp_path / "conf") in line and "pip install -e '.[train]'" in line


def _torch_install(path: str) -> list[str]:
    """The torch line of ``make setup``'s recipe under ``PATH=path``, printed as if .venv were missing."""
    env = {**os.environ, "PATH": path}
    env.pop("TORCH_INDEX", None)
    proc = subprocess.run(["make", "-n", "-B", "setup"], capture_output=True, text=True, cwd=REPO, env=env)
    assert proc.returncode == 0, proc.stderr
    return [line.rstrip() for line in proc.stdout.splitlines() if "torch==" in line]


def test_make_setup_takes_the_cpu_torch_without_a_gpu_and_cuda_with_one(tmp_path: Path) -> None:
    dirs = os.environ["PATH"].split(os.pathsep)
    no_gpu = os.pathsep.join(d for d in dirs if not (Path(d) / "nvidia-smi").exists())
    assert _torch_install(no_gpu) == [f".venv/bin/pip install -q torch==2.13.0 {CPU_INDEX}"]
    fake = tmp_path / "nvidia-smi"
    fake.write_text("#!/bin/sh\nexit 0\n")
    fake.chmod(0o755)
    assert _torch_install(f"{tmp_path}{os.pathsep}{no_gpu}") == [".venv/bin/pip install -q torch==2.13.0"]
