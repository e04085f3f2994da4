"""Two sweep workers share one study on a real PostgreSQL; one is SIGKILLed mid-trial and nothing is lost.

The test starts a throwaway cluster (``initdb`` + ``pg_ctl`` in a temp dir, on a loopback port). Without
the PostgreSQL binaries it skips with the reason, except under ``CI=true`` (``.ci/run`` installs them).
"""

from __future__ import annotations

import glob
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from tests._support import REPO
from tests.test_sweep import LAMBDA, tiny_spec


def _pg_bin(name: str) -> str | None:
    found = shutil.which(name) or sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return found if isinstance(found, str) else (found[-1] if found else None)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def postgres_url() -> Iterator[str]:
    initdb, pg_ctl = _pg_bin("initdb"), _pg_bin("pg_ctl")
    missing = [n for n, b in (("initdb", initdb), ("pg_ctl", pg_ctl)) if b is None]
    try:
        import psycopg  # noqa: F401
    except ImportError:
        missing.append("psycopg (pip install 'planrl[pg]')")
    if missing:
        reason = f"PostgreSQL test needs {', '.join(missing)} (Debian: apt-get install postgresql)"
        if os.environ.get("CI") == "true":
            pytest.fail(reason + "; under CI=true it must run (.ci/run installs it)")
        pytest.skip(reason)
    root = Path(tempfile.mkdtemp(prefix="planrl-pg-"))  # not under pytest's tmp: postgres must reach it
    as_user: list[str] = []
    if os.geteuid() == 0:  # initdb refuses to run as root
        shutil.chown(root, "postgres")
        as_user = ["runuser", "-u", "postgres", "--"]
    port = _free_port()
    data = root / "data"
    subprocess.run([*as_user, initdb, "-D", str(data), "-U", "postgres", "--auth=trust"], check=True,
                   capture_output=True)  # fmt: skip
    opts = f"-p {port} -k {root} -c listen_addresses=127.0.0.1"
    subprocess.run([*as_user, pg_ctl, "-D", str(data), "-o", opts, "-l", str(root / "log"), "-w", "start"],
                   check=True, capture_output=True)  # fmt: skip
    try:
        subprocess.run([_pg_bin("createdb"), "-h", "127.0.0.1", "-p", str(port), "-U", "postgres", "optuna"],
                       check=True, capture_output=True)  # fmt: skip
        yield f"postgresql://postgres@127.0.0.1:{port}/optuna"
    finally:
        subprocess.run([*as_user, pg_ctl, "-D", str(data), "-m", "immediate", "stop"], capture_output=True)
        shutil.rmtree(root, ignore_errors=True)


def test_two_workers_one_killed_mid_trial(
    crowdnav_backbone: dict[str, Path], tmp_path: Path, postgres_url: str
) -> None:
    spec = tiny_spec(tmp_path, crowdnav_backbone, {"lambda_collision": LAMBDA}, name="pg", trials=4)
    spec.write_text(spec.read_text().replace("trainer.max_epochs: 2", "trainer.max_epochs: 4"))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}

    def worker(i: int) -> subprocess.Popen:
        log = open(tmp_path / f"worker{i}.log", "w")  # noqa: SIM115 (closed with the process)
        cmd = [sys.executable, "-m", "planrl.cli", "sweep", str(spec), "--worker", str(i), "--storage",
               postgres_url, "--out", str(tmp_path / "t"), "--heartbeat", "1", "--grace", "3"]  # fmt: skip
        return subprocess.Popen(cmd, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)

    victim, survivor = worker(0), worker(1)
    try:
        deadline = time.time() + 180
        killed = None
        while time.time() < deadline and killed is None:
            time.sleep(0.5)
            try:
                study = optuna.load_study(study_name="pg", storage=postgres_url)
            except KeyError:  # not created yet
                continue
            running = [
                t for t in study.get_trials(states=(TrialState.RUNNING,)) if t.user_attrs.get("worker") == 0
            ]
            if not running:
                continue
            time.sleep(1.0)  # inside its fit
            # Freeze, then confirm the trial is still RUNNING before the kill: a short trial can finish
            # between the poll and the signal (CI once saw that), and then there is nothing to recover.
            victim.send_signal(signal.SIGSTOP)
            number = running[0].number
            fresh = optuna.load_study(study_name="pg", storage=postgres_url).get_trials()
            if fresh[number].state == TrialState.RUNNING:
                victim.send_signal(signal.SIGKILL)
                killed = number
            else:
                victim.send_signal(signal.SIGCONT)
        assert killed is not None, (tmp_path / "worker0.log").read_text()[-2000:]
        assert survivor.wait(timeout=300) == 0, (tmp_path / "worker1.log").read_text()[-3000:]
    finally:
        for p in (victim, survivor):
            if p.poll() is None:
                p.kill()
    trials = optuna.load_study(study_name="pg", storage=postgres_url).get_trials()
    states = {t.number: t.state for t in trials}
    print("trials:", {n: s.name for n, s in states.items()}, "killed:", killed)
    assert TrialState.RUNNING not in states.values() and TrialState.WAITING not in states.values()
    assert states[killed] == TrialState.FAIL and "error" not in trials[killed].user_attrs
    retried = [t for t in trials if t.system_attrs.get("failed_trial") == killed]
    assert retried and retried[0].state in (TrialState.COMPLETE, TrialState.PRUNED)
    finished = [t for t in trials if t.state in (TrialState.COMPLETE, TrialState.PRUNED)]
    assert len(finished) >= 4
    params = [t.params["lambda_collision"] for t in finished]
    assert len(set(params)) == len(params)
