"""The machine's speed this hour, for the benchmarks' figures: ``python benchmarks/machine.py``.

The 2-core machines these benchmarks run on change speed from hour to hour (the README's
module-level loop ran at 2.4-5.4 M iterations/s on one of them on 2026-12-17; the loop of
:func:`loop_rate`, with a local counter, runs ~1.3x that: 6.9 against 5.3 M/s in the same
minute), and a latency or a test time measured in a slow hour is no measurement of a slower
program. Each benchmark that times the dashboard prints :func:`speed_line` first, so two
figures are compared only when their lines agree.
"""

from __future__ import annotations

import os
import time


def loop_rate(seconds: float = 1.0) -> float:
    """Iterations per second of a one-thread Python loop that reads the clock (M/s), over ``seconds``."""
    t0 = time.perf_counter()
    n = 0
    while time.perf_counter() - t0 < seconds:
        n += 1
    return n / seconds / 1e6


def speed_line(seconds: float = 1.0) -> str:
    """One line: the loop's rate and the load average, to print beside the figures."""
    return (f"machine: a one-thread Python loop ran {loop_rate(seconds):.2f} M iterations/s; load average "
            f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    print(speed_line(2.0))
