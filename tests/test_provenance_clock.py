"""Run clocks (planrl/provenance.py): each run's CPU time is its own, also with runs side by side."""

from __future__ import annotations

import sys
from concurrent.futures import ThreadPoolExecutor

from planrl.provenance import ChildClock, run_clocked

BUSY = "import time\nt = time.process_time()\nwhile time.process_time() - t < {s}: pass"
IDLE = "import time; time.sleep({s})"


def test_side_by_side_runs_do_not_count_each_others_cpu() -> None:
    # the busy child ends first, inside the idle one's window: a clock over every reaped child counts it
    with ThreadPoolExecutor(2) as pool:
        idle = pool.submit(run_clocked, [sys.executable, "-c", IDLE.format(s=1.5)], 1)
        busy = pool.submit(run_clocked, [sys.executable, "-c", BUSY.format(s=0.6)], 1)
        (rc_idle, idle_clock), (rc_busy, busy_clock) = idle.result(), busy.result()
    assert rc_idle == rc_busy == 0
    assert busy_clock["cpu_s"] >= 0.5
    assert idle_clock["cpu_s"] < 0.4 and idle_clock["contended"]  # asleep: its CPU is well below its wall


def test_the_exit_code_is_the_childs() -> None:
    rc, clock = run_clocked([sys.executable, "-c", "raise SystemExit(3)"])
    assert rc == 3 and clock["wall_s"] >= 0


def test_a_plain_clock_still_counts_every_child() -> None:
    import subprocess

    with ChildClock(1) as clock:
        subprocess.run([sys.executable, "-c", BUSY.format(s=0.3)], check=True)
    assert clock.record()["cpu_s"] >= 0.25
