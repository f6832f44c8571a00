"""The machine's speed this hour, for the benchmarks' figures: ``python benchmarks/machine.py``.

The shared machines these benchmarks run on change speed from hour to hour (a pure-Python
loop's rate varies by a factor of two), and a latency or a test time measured in a slow hour
is no measurement of a slower program. Each benchmark that times the dashboard prints
:func:`speed_line` first, so two figures are compared only when their lines agree.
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
