"""Two sweep workers share one study on a real PostgreSQL; one is SIGKILLed mid-trial and nothing is lost.

The test starts a throwaway cluster (``initdb`` + ``pg_ctl`` in a temp dir, on a loopback port). Without
the PostgreSQL binaries it skips with the reason, except under ``CI=true`` (``.ci/run`` installs them).
"""

from __future__ import annotations

import glob
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import optuna
import pytest
import yaml
from optuna.trial import TrialState

from tests._support import LAMBDA, REPO, tiny_spec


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


def _wait_for(ready: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``ready`` until it holds; fail naming ``what`` after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not ready():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.1)


def test_two_workers_one_killed_mid_trial(
    crowdnav_backbone: dict[str, Path], tmp_path: Path, postgres_url: str
) -> None:
    spec = tiny_spec(tmp_path, crowdnav_backbone, {"lambda_collision": LAMBDA}, name="pg", trials=4)
    spec.write_text(spec.read_text().replace("trainer.max_epochs: 2", "trainer.max_epochs: 4"))
    # Every trial's fit waits at its first step until the test releases it: the victim is killed while its
    # trial is provably RUNNING, and the survivor cannot use up the budget first, however fast trials are.
    gate = tmp_path / "gate"
    gate.mkdir()
    holder = {"class_path": "tests._support.HoldAtFirstStep", "init_args": {"gate": str(gate)}}
    with_hold = yaml.safe_load(spec.read_text())
    with_hold["args"] += [f"--trainer.callbacks+={json.dumps(holder)}"]
    spec.write_text(yaml.safe_dump(with_hold, sort_keys=False))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO)}
    heartbeat, grace = 1, 3

    def worker(i: int) -> subprocess.Popen:
        log = open(tmp_path / f"worker{i}.log", "w")  # noqa: SIM115 (closed with the process)
        cmd = [sys.executable, "-m", "planrl.cli", "sweep", str(spec), "--worker", str(i), "--storage",
               postgres_url, "--out", str(tmp_path / "t"), "--heartbeat", str(heartbeat), "--grace",
               str(grace)]  # fmt: skip
        return subprocess.Popen(cmd, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)

    def hold(p: subprocess.Popen, i: int) -> None:
        held = gate / f"held-{p.pid}"
        _wait_for(lambda: held.exists() or p.poll() is not None, 300, f"worker {i} to hold in a fit")
        assert held.exists(), (tmp_path / f"worker{i}.log").read_text()[-2000:]

    # The survivor starts once the victim has made the study: two workers creating Optuna's schema on an
    # empty PostgreSQL at once can collide (CREATE TYPE ... already exists).
    victim, survivor = worker(0), None
    try:
        hold(victim, 0)
        survivor = worker(1)
        hold(survivor, 1)
        study = optuna.load_study(study_name="pg", storage=postgres_url)
        running = [
            t for t in study.get_trials(states=(TrialState.RUNNING,)) if t.user_attrs.get("worker") == 0
        ]
        assert len(running) == 1, [(t.number, t.state.name, t.user_attrs) for t in study.get_trials()]
        victim.kill()
        victim.wait(timeout=30)
        killed = running[0].number
        # The survivor counts a trial RUNNING until its heartbeat is older than the grace period; the victim
        # is dead, so after heartbeat + grace (plus a margin) it is stale for good: a lower bound, no race.
        time.sleep(heartbeat + grace + 1)
        (gate / "release").touch()
        assert survivor.wait(timeout=300) == 0, (tmp_path / "worker1.log").read_text()[-3000:]
    finally:
        (gate / "release").touch()
        for p in (victim, survivor):
            if p is not None and p.poll() is None:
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
