"""What one new page costs the server to build: ``python benchmarks/dashboard_build.py``.

Builds a :class:`app.page.dashboard.Dashboard` into a fresh Bokeh document (as a served session
does: the sidebar, the first tab's figures and the first run) and serializes it with
``Document.to_json`` (what the page's pull sends). Prints the median and best build and
serialize times over ``--repeat`` pages, the number of Bokeh models and the JSON size.
Indicative only on a shared machine: compare two versions in the same run.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def one_page() -> tuple[float, float, int, int]:
    """(build ms, to_json ms, models, JSON bytes) of one new page."""
    from bokeh.document import Document
    from panel.io.state import set_curdoc

    from app.page.dashboard import Dashboard

    doc = Document()
    t0 = time.perf_counter()
    with set_curdoc(doc):
        dash = Dashboard()
        dash.__panel__().server_doc(doc)
    t1 = time.perf_counter()
    js = doc.to_json()
    t2 = time.perf_counter()
    size = len(json.dumps(js, default=str))
    return 1e3 * (t1 - t0), 1e3 * (t2 - t1), len(doc.models), size


def main(argv=None) -> int:
    """Build ``--repeat`` pages after one warm-up; print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=10)
    ns = ap.parse_args(argv)
    one_page()  # warm-up: imports, numba, first figure
    rows = [one_page() for _ in range(ns.repeat)]
    build = [r[0] for r in rows]
    ser = [r[1] for r in rows]
    print(f"new Dashboard page: build median {statistics.median(build):.0f} ms (best {min(build):.0f}), "
          f"to_json median {statistics.median(ser):.0f} ms (best {min(ser):.0f}); "
          f"{rows[-1][2]} Bokeh models, {rows[-1][3] / 1024:.0f} KB JSON")
    return 0


if __name__ == "__main__":
    from results import main_writing_results  # benchmarks/results.py: --write-results

    sys.exit(main_writing_results(main, 'Building a dashboard page (benchmarks/dashboard_build.py)'))
