"""Where a result came from: the code version and the machine. Everything that writes a result uses it."""

from __future__ import annotations

import os
import platform
import subprocess
from pathlib import Path

_REPO = Path(__file__).resolve().parents[1]


def git_commit() -> str:
    """The current commit (with ``-dirty`` when the tree has changes), or ``unknown``."""
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=_REPO, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=_REPO,
            capture_output=True,
            text=True,
        ).stdout.strip()
        return sha + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def machine() -> dict:
    """The machine a result was measured on: platform, processor, CPUs, Python, torch and its threads."""
    import torch

    return {
        "platform": platform.platform(),
        "processor": platform.processor(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
    }


#: A wall is contended when its process CPU time falls below this share of wall x threads.
CLEAN_CPU_SHARE = 0.8


#: A record whose CPU time exceeds this share of wall x threads counted other processes' CPU too (before
#: :func:`run_clocked`, a lane's clock took in every child its process reaped), so its wall is unmeasured.
OVERCOUNTED_CPU_SHARE = 1.1


def wall_kind(record: dict) -> str:
    """``clean``, ``contended`` or ``unmeasured``: how far a run record's wall can be trusted.

    Unmeasured: the record has no ``contended`` flag, or CPU time above :data:`OVERCOUNTED_CPU_SHARE` of
    wall x threads, which one process of that many threads cannot use.

    Example:
        >>> [wall_kind(r) for r in ({"wall_s": 100, "cpu_s": 97, "threads": 1, "contended": False},
        ...                         {"wall_s": 100, "cpu_s": 50, "threads": 1, "contended": True},
        ...                         {"wall_s": 100, "cpu_s": 180, "threads": 1, "contended": False}, {})]
        ['clean', 'contended', 'unmeasured', 'unmeasured']
    """
    if "contended" not in record:
        return "unmeasured"
    capacity = float(record.get("wall_s") or 0) * int(record.get("threads") or 1)
    if capacity > 0 and float(record.get("cpu_s") or 0) > OVERCOUNTED_CPU_SHARE * capacity:
        return "unmeasured"
    return "contended" if record["contended"] else "clean"


def load_average() -> float | None:
    """The machine's 1-minute load average, or None where the OS has none."""
    try:
        return round(os.getloadavg()[0], 2)
    except (AttributeError, OSError):
        return None


class ChildClock:
    """Wall, CPU time and machine load of the child processes run while it is open.

    A wall alone cannot say whether a run had the cores to itself: ``record()`` adds the children's CPU
    seconds (user + system, from ``os.times``), the threads each was given (``OMP_NUM_THREADS``), the
    load average at both ends, and ``contended``: CPU time below :data:`CLEAN_CPU_SHARE` of wall x
    threads, so that projections can use only clean walls.

    Example:
        >>> with ChildClock() as clock:
        ...     _ = subprocess.run(["true"])
        >>> sorted(clock.record())[:3]
        ['contended', 'cpu_s', 'load_end']
    """

    def __init__(self, threads: int | None = None) -> None:
        self.threads = threads or int(os.environ.get("OMP_NUM_THREADS") or 0) or (os.cpu_count() or 1)
        #: One child's own CPU seconds (:func:`run_clocked`); None: every child reaped while open.
        self.child_cpu_s: float | None = None

    def __enter__(self) -> ChildClock:
        import time

        self._t0, self._times0, self.load_start = time.perf_counter(), os.times(), load_average()
        return self

    def __exit__(self, *exc: object) -> None:
        import time

        self.wall_s = time.perf_counter() - self._t0
        t1 = os.times()
        self.cpu_s = (t1.children_user - self._times0.children_user) + (
            t1.children_system - self._times0.children_system
        )
        if self.child_cpu_s is not None:
            self.cpu_s = self.child_cpu_s
        self.load_end = load_average()

    def record(self) -> dict:
        """The provenance fields: ``wall_s``, ``cpu_s``, ``threads``, ``load_start``, ``load_end``,
        ``contended``."""
        share = self.cpu_s / max(self.wall_s * self.threads, 1e-9)
        return {
            "wall_s": round(self.wall_s, 1),
            "cpu_s": round(self.cpu_s, 1),
            "threads": self.threads,
            "load_start": self.load_start,
            "load_end": self.load_end,
            "contended": bool(share < CLEAN_CPU_SHARE),
        }


def run_clocked(cmd: list[str], threads: int | None = None, **popen: object) -> tuple[int, dict]:
    """Run ``cmd`` to its end; its exit code and :meth:`ChildClock.record`, with this child's CPU alone.

    The CPU seconds come from ``os.wait4``: the child's own usage (its reaped descendants included), so
    that runs side by side in one process (``make table1``'s lanes) do not count each other's.
    """
    with ChildClock(threads) as clock:
        proc = subprocess.Popen(cmd, **popen)
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        proc.returncode = os.waitstatus_to_exitcode(status)
        clock.child_cpu_s = usage.ru_utime + usage.ru_stime
    return proc.returncode, clock.record()
