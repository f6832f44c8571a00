"""Load figures of the classroom server: N browser-equivalent students on 127.0.0.1.

    .venv/bin/python benchmarks/deploy_load.py                 # 30 students x 10 changes
    .venv/bin/python benchmarks/deploy_load.py --sessions 60 --changes 20 --think 0.5 2

Starts the real serve command (``inscore dashboard``) on a free loopback port, connects the
students a few at a time (page, token, websocket, document pull), lets them all change values
with random think time, and prints p50/p95/max of change-to-data, of the connection and of
``/liveness`` during the run, and the server's memory before and after. Every loop is
bounded in count and time; the server is stopped by PID at the end.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # support (tests/support)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks.load

from support.client import run
from support.server import ServerProcess

from benchmarks.load import LivenessProbe, class_load, figures, percentile


def main(argv: list[str] | None = None) -> int:
    """Run the load and print its figures; exit code 1 if any student saw an error."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sessions", type=int, default=30, help="students at once (default 30)")
    p.add_argument("--changes", type=int, default=10, help="slider releases per student (default 10)")
    p.add_argument("--think", type=float, nargs=2, default=(1.0, 4.0), metavar=("MIN", "MAX"),
                   help="random think time between releases, s (default 1 4)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--num-threads", type=int, default=None, help="the server's --num-threads")
    p.add_argument("--check", action="store_true", help="exit code 1 when a latency target is missed")
    a = p.parse_args(argv)
    if not (1 <= a.sessions <= 200 and 1 <= a.changes <= 100 and 0 <= a.think[0] <= a.think[1] <= 30):
        p.error("sessions 1..200, changes 1..100, 0 <= think MIN <= MAX <= 30")
    extra = [] if a.num_threads is None else ["--num-threads", str(a.num_threads)]
    with ServerProcess(*extra, prepared=None) as s:  # the serve command's defaults
        before = s.read_metrics()
        with LivenessProbe(s.url, interval=0.1) as probe:
            t0 = time.perf_counter()
            log = run(class_load(s.url, a.sessions, a.changes, tuple(a.think), a.seed), timeout=1200)
            wall = time.perf_counter() - t0
        after = s.read_metrics()
    print(f"{a.sessions} sessions x {a.changes} slider changes, think {a.think[0]:g}-{a.think[1]:g} s, "
          f"{wall:.1f} s wall")
    print(figures("connect (page + websocket + pull)", log.connect))
    print(figures("change-to-data", log.latencies))
    print(figures("/liveness while the pages open", probe.between(0, log.t_sliders)))
    print(figures("/liveness while the students move sliders", probe.between(log.t_sliders)))
    mib = 2**20
    print(f"server memory: {before['rss_bytes'] / mib:.0f} MiB before, {after['rss_bytes'] / mib:.0f} MiB "
          f"with {after['sessions']} sessions still open")
    print(f"errors: {len(log.errors)}")
    for e in log.errors[:10]:
        print("  ", e)
    # The targets for sessions already open (checked by this benchmark, not by a timed unit test).
    p95 = percentile(log.latencies, 95) if log.latencies else float("inf")
    live = probe.between(log.t_sliders)
    live95 = percentile(live, 95) if live else float("inf")
    ok = p95 <= 0.5 and live95 <= 0.2
    print(f"target change-to-data p95 <= 500 ms: {1000 * p95:.0f} ms; /liveness p95 <= 200 ms while "
          f"sliders move: {1000 * live95:.0f} ms -> {'met' if ok else 'NOT met'}")
    return 1 if log.errors or (a.check and not ok) else 0


if __name__ == "__main__":
    from results import main_writing_results  # benchmarks/results.py: --write-results

    sys.exit(main_writing_results(main, 'A class on one server (benchmarks/deploy_load.py)'))
