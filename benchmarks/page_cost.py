"""What a new page costs the server, and a class opening the link at the same instant.

    .venv/bin/python benchmarks/page_cost.py                       # this checkout
    .venv/bin/python benchmarks/page_cost.py --both                # pages built in the request, then prepared
    git worktree add --detach /tmp/before REV                      # an older commit
    .venv/bin/python benchmarks/page_cost.py --repo /tmp/before --repo .   # before and after
    .venv/bin/python benchmarks/page_cost.py --pages 30,60,100 --patches all --write-results

For each checkout (``--repo DIR``, served as ``python -m app`` with DIR first on
``PYTHONPATH``; default: this one) it starts the serve command on a free loopback port with
its default settings plus ``ARGS`` (``--args``), then:

1. opens a few warm-up pages (imports, caches), waits until every process has its prepared
   pages ready (:mod:`app.server.pool`; a server started before the class), then opens ``--open``
   sessions that keep moving a slider (random think time 0.3-0.8 s) for the whole burst, and
   waits for the prepared pages again;
2. releases ``--pages`` Bokeh-protocol clients at the same instant (GET the page, websocket,
   pull the document, ``document_ready``; 30 s time-out each, as a browser tab);
3. prints the server's CPU per new page (psutil: the server process and its workers), the
   burst's time-to-document p50/p95/max, errors and time-outs, ``/liveness`` latency during
   the burst and the open sessions' change-to-data of the changes under way during it;
4. prints the bytes of a first visit (the page and every JS/CSS file it and its document
   name) with and without ``Accept-Encoding: gzip``.

``--pages`` may list several sizes (``30,60,100``): each burst on the same server, the
prepared pages ready again before each (the open sessions pause meanwhile: a server whose
sessions never stop moving sliders is never idle, so it prepares no page).

``--patches NAMES`` (comma-separated names of ``app.server.internals.CHECKED_AGAINST``, or
``all`` for every server-side patch that changes the server's cost) measures what each patch
buys, in the same run: after the (last) checkout's own server, one server of it per patch with that patch
switched off (``INSCORE_INTERNALS_OFF``), each measured as the first: server CPU per page opened
alone (the median of 15 pages opened one after the other), time-to-document p95 of a burst of
the first ``--pages`` size, and the open sessions' change-to-data p95 at rest (before the burst)
and during it (a handful of changes: shown, not counted). A control server, the checkout again
with nothing switched off, gives the run's noise: a patch that buys less than 10 %, or less
than the control differs by chance, on every counted figure is marked so. ``--write-results``
rewrites this benchmark's section of ``benchmarks/RESULTS.md`` with the bursts and the patch
table.

The target (a 2-core server): p95 <= 5 s with 0 errors, ``/liveness`` <= 1 s,
open sessions' change-to-data p95 <= 500 ms. ``--check`` makes the exit code 1 when the last
checkout misses it. Every wait is bounded; each server is stopped by PID.
"""

from __future__ import annotations

import argparse
import asyncio
import datetime
import json
import random
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # support (tests/support)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks.load

from machine import speed_line
from support.client import BokehClient, run
from support.server import ServerProcess, http_get, worker_processes

from benchmarks.load import (
    MOVES,
    LivenessProbe,
    StudentLog,
    figures,
    first_visit_bytes,
    move_sliders,
    open_burst,
    open_student,
    percentile,
    server_cpu_seconds,
)

TARGET_P95_S, TARGET_LIVENESS_S, TARGET_CHANGE_S = 5.0, 1.0, 0.5
RESULTS = Path(__file__).resolve().parent / "RESULTS.md"
SECTION = "## Page cost, bursts and what each patch buys (benchmarks/page_cost.py)"
#: The server-side patches whose effect is on the server's cost (the others fix a lost change or
#: keep a traceback from the browser: kept for that, not for a figure).
COST_PATCHES = ("prepared_pages", "json_ahead", "css_once", "set_values_only", "class_answers")
#: A patch that buys less than this (relative, on every figure) is dropped.
WORTH = 0.10
#: Pages opened one at a time for the page CPU alone (its median).
ALONE_PAGES = 15
#: The name of the control row: the checkout's server again, nothing switched off. Its
#: differences from the first are the run's noise; a patch must buy more than that too.
CONTROL = "(none: the same server again)"


def _prepared(server: ServerProcess) -> list[dict]:
    """Each server process's prepared pages (``app.server.pool.stats``; none for an older checkout).
    The cheap snapshot: the full one's garbage collection would stall the server's event loop,
    which the open sessions' changes would measure as theirs (an older checkout ignores the
    query and answers the full one)."""
    ports = [port for _, port in worker_processes(server)] or [server.port]
    out = []
    for port in ports:
        try:
            status, body = http_get(f"http://127.0.0.1:{port}/inscore-metrics?documents=0", timeout=30)
        except OSError:  # a server too busy to answer in time: no figures from it this time
            continue
        if status == 200 and "prepared" in (m := json.loads(body)):
            out.append(m["prepared"])
    return out


async def _at_rest_of(server: ServerProcess, limit: float = 300.0) -> float:
    """Wait (bounded) until every process has its prepared pages ready, as a server started
    before the class has; returns the seconds waited."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < limit:
        stats = await asyncio.to_thread(_prepared, server)
        if all(p["ready"] >= p["size"] for p in stats):
            break
        await asyncio.sleep(0.5)
    return time.perf_counter() - t0


async def _measure(server: ServerProcess, sizes: list[int], n_open: int, timeout: float,
                   rest_s: float = 8.0, pool: bool = True) -> list[dict]:
    """One result per burst size of ``sizes`` (each burst on this server, at rest before it);
    the page alone and the changes at rest are measured once, before the first. ``pool``:
    whether the server prepares pages (waited for before each measure)."""
    url, pid = server.url, server.proc.pid

    async def _at_rest(server):
        if pool:
            await _at_rest_of(server)
    for _ in range(2):  # warm-up: the first pages pay for imports and caches
        async with BokehClient(url, timeout=60) as c:
            await c.pull()
    await _at_rest(server)
    alone = []
    for _ in range(ALONE_PAGES):  # one page at a time: what a page costs the server when alone,
        cpu0 = server_cpu_seconds(pid)  # from its GET to its pull (one after the other, well
        async with BokehClient(url, timeout=60) as c:  # within the pool's quiet time: no page is
            await c.pull()  # prepared again meanwhile)
        alone.append(server_cpu_seconds(pid) - cpu0)
    cpu_alone = statistics.median(alone)
    open_log = StudentLog()
    opened = [await open_student(url, open_log) for _ in range(n_open)]
    stop, moving = asyncio.Event(), asyncio.Event()
    moving.set()

    async def keep_moving(c: BokehClient, rng: random.Random) -> None:
        while not stop.is_set():
            await moving.wait()
            await move_sliders(c, rng, 1, (0.3, 0.8), open_log, timeout=timeout)

    await _at_rest(server)  # the teacher started the server before the class came in
    movers = [asyncio.create_task(keep_moving(c, random.Random(7 + i))) for i, c in enumerate(opened)]
    t_rest = time.perf_counter()
    await asyncio.sleep(rest_s)  # the changes at rest: nothing else on the server
    at_rest = [lat for t, lat in zip(open_log.started, open_log.latencies, strict=True)
               if t >= t_rest and t + lat <= time.perf_counter()]
    out = [] if sizes else [{"pages": 0, "cpu_alone": cpu_alone, "change_at_rest": at_rest, "burst": None,
                            "change": [], "open_errors": list(open_log.errors)}]
    for i, pages in enumerate(sizes):
        if i and pool:  # the next class: the open sessions pause while the pages are prepared
            moving.clear()  # again (a server moving sliders without a break is never idle)
            await _at_rest(server)
            moving.set()
            await asyncio.sleep(2.0)
        pool0 = await asyncio.to_thread(_prepared, server)
        cpu0 = server_cpu_seconds(pid)
        with LivenessProbe(url, interval=0.1, max_s=120) as probe:
            burst = await open_burst(url, pages, timeout)
        cpu1 = server_cpu_seconds(pid)
        pool1 = await asyncio.to_thread(_prepared, server)
        out.append({"pages": pages, "cpu_per_page": (cpu1 - cpu0) / pages, "cpu_alone": cpu_alone,
                    "burst": burst, "change_at_rest": at_rest,
                    "liveness": probe.between(burst.t0, burst.t1), "liveness_failures": probe.failures,
                    "change": [lat for t, lat in zip(open_log.started, open_log.latencies, strict=True)
                               if t < burst.t1 and t + lat > burst.t0],  # the changes under way during it
                    "open_errors": list(open_log.errors),
                    "prepared": {k: sum(p.get(k, 0) for p in pool1) - sum(p.get(k, 0) for p in pool0)
                                 for k in ("taken", "missed", "json_reused")}
                    if pool0 and pool1 and sum(p["size"] for p in pool1) else None})
    stop.set()
    moving.set()
    await asyncio.gather(*movers)
    async with BokehClient(url, timeout=60) as c:
        doc = json.dumps(await c.pull())
    await asyncio.gather(*(c.close() for c in opened))
    plain, _ = await asyncio.to_thread(first_visit_bytes, url, False, doc)
    gz, files = await asyncio.to_thread(first_visit_bytes, url, True, doc)
    for r in out:
        r.update(bytes_plain=plain, bytes_gzip=gz, files=len(files), doc_bytes=len(doc))
    return out


def _report(name: str, r: dict, pages: int) -> list[str]:
    b = r["burst"]
    if b is None:
        return [f"== {name}: no burst",
                f"server CPU per new page: {1e3 * r['cpu_alone']:.0f} ms opened alone",
                figures("open sessions' change-to-data at rest", r["change_at_rest"])
                + (f" ({len(r['open_errors'])} errors)" if r["open_errors"] else "")]
    return [
        f"== {name}: a burst of {pages}",
        f"server CPU per new page: {1e3 * r['cpu_alone']:.0f} ms opened alone; "
        f"{1e3 * r['cpu_per_page']:.0f} ms in the burst (its total / {pages}, until the last page "
        f"is in or has timed out)",
        figures(f"burst of {pages}: time-to-document", b.times)
        + (f" ({r['prepared']['taken']} prepared pages taken, {r['prepared']['json_reused']} of them "
           f"with their JSON taken ahead; {r['prepared']['missed']} built in the request)"
           if r.get("prepared") else ""),
        f"errors / time-outs: {len(b.errors)}" + "".join(f"\n    {e}" for e in b.errors[:5]),
        figures("/liveness during the burst", r["liveness"])
        + (f" ({len(r['liveness_failures'])} failed)" if r["liveness_failures"] else ""),
        figures("open sessions' change-to-data at rest", r["change_at_rest"]),
        figures("open sessions' change-to-data during the burst", r["change"])
        + (f" ({len(r['open_errors'])} errors)" if r["open_errors"] else ""),
        f"first visit ({r['files']} files): {r['bytes_plain'] / 1e6:.2f} MB plain, "
        f"{r['bytes_gzip'] / 1e6:.2f} MB with gzip; document JSON {r['doc_bytes'] / 1e3:.0f} kB",
    ]


def meets_target(r: dict, pages: int) -> bool:
    """Issue 8's target for a burst result ``r`` (see the module docstring)."""
    b = r["burst"]
    return (not b.errors and len(b.times) == pages and percentile(b.times, 95) <= TARGET_P95_S
            and bool(r["liveness"]) and max(r["liveness"]) <= TARGET_LIVENESS_S
            and (not r["change"] or percentile(r["change"], 95) <= TARGET_CHANGE_S))


def _sizes(text: str) -> list[int]:
    sizes = [int(x) for x in text.split(",") if x.strip()]
    if sizes == [0]:
        return []  # no burst (with --patches: the patch table only)
    if not sizes or not all(1 <= n <= 200 for n in sizes):
        raise argparse.ArgumentTypeError("pages: sizes 1..200, comma-separated (0: none)")
    return sizes


def _patches(text: str) -> list[str]:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from app.server.internals.base import CHECKED_AGAINST

    names = list(COST_PATCHES) if text == "all" else [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in CHECKED_AGAINST]
    if unknown:
        raise argparse.ArgumentTypeError(f"not a patch of app.server.internals: {', '.join(unknown)}")
    return names


def _p95(xs) -> float:
    return percentile(xs, 95) if xs else float("nan")


#: The figures of a patch's with/without: (label, value of a result, unit scale, unit, whether
#: it counts in the verdict). The changes under way during a burst are a handful: shown, not
#: counted.
FIGURES = (("page CPU alone", lambda r: r["cpu_alone"], 1e3, "ms", True),
           ("open p95", lambda r: _p95(r["burst"].times) if r["burst"] else float("nan"), 1.0, "s", True),
           ("change p95 at rest", lambda r: _p95(r["change_at_rest"]), 1e3, "ms", True),
           ("change p95 in the burst", lambda r: _p95(r["change"]), 1e3, "ms", False))


def _figures(base: dict) -> tuple:
    """The :data:`FIGURES` that ``base`` has (no burst: no burst figures)."""
    return tuple(f for f in FIGURES if f[1](base) == f[1](base))  # (not NaN)


def _not_applied(patch: str) -> str:
    """"not applied on ..." for a patch not verified on the installed versions (its server and
    the checkout's run the same code: its row is one more control), else ""."""
    from importlib.metadata import version

    from app.server.internals import CHECKED_AGAINST, verified

    if patch == CONTROL or verified(patch):
        return ""
    return "not applied on " + ", ".join(f"{lib} {version(lib)}" for lib in CHECKED_AGAINST[patch])


def _gains(base: dict, r: dict) -> list[float]:
    """The relative gain of each counted figure of ``base`` over ``r`` (positive: base is less)."""
    out = []
    for _label, get, _scale, _unit, counted in _figures(base):
        w, wo = get(base), get(r)
        if counted and wo == wo and w == w and wo > 0:  # (not NaN)
            out.append((wo - w) / wo)
    return out


def patch_rows(base: dict, without: dict[str, dict]) -> list[list[str]]:
    """A row per patch: each figure with / without it, what it buys (the largest relative gain
    of the counted figures) and whether that is worth keeping: at least :data:`WORTH`, and more
    than the control row (:data:`CONTROL`, when measured) differs from the same server by chance
    on any counted figure."""
    control = without.get(CONTROL)
    noise = max((abs(g) for g in _gains(base, control)), default=0.0) if control is not None else 0.0
    bar = max(WORTH, noise)
    rows = []
    for name, r in without.items():
        cells, gains = [name], _gains(base, r)
        for _label, get, scale, unit, _counted in _figures(base):
            w, wo = get(base), get(r)
            digits = 2 if unit == "s" else 0
            cells.append(f"{w * scale:.{digits}f} / {wo * scale:.{digits}f} {unit}")
        errors = (len(r["burst"].errors) if r["burst"] else 0) + len(r["open_errors"])
        best = max(gains) if gains else float("nan")
        verdict = ("the noise of this run" if name == CONTROL else _not_applied(name) or
                   ("keep" if best >= bar else f"drop (< {100 * bar:.0f} %)"))
        cells += [f"{100 * best:.0f} %", verdict, f"{errors}" if errors else "0"]
        rows.append(cells)
    return rows


def patch_table(base: dict, without: dict[str, dict], pages: int) -> list[str]:
    labels = [label + (f" ({pages})" if "open" in label or "burst" in label else "")
              + ("" if counted else " (not counted)") for label, *_, counted in _figures(base)]
    head = ["patch (with / without)", *labels, "buys", "verdict", "errors without"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in patch_rows(base, without)]
    return lines


async def _pairs_measure(servers: dict[str, ServerProcess], pairs: int, timeout: float) -> dict[str, dict]:
    """Interleaved: ``pairs`` rounds of one page on every server in turn (its server CPU), then
    ``2 * pairs`` rounds of one slider change on every server in turn (change-to-data), the
    order rotated each round, so the machine's drift is shared by all. Per server: the median
    page CPU and the change-to-data p50/p95."""
    names = list(servers)
    for s in servers.values():  # warm-up: imports, caches, the first run's kernels
        for _ in range(2):
            async with BokehClient(s.url, timeout=120) as c:
                await c.pull()
    cpu: dict[str, list[float]] = {n: [] for n in names}
    for k in range(pairs):
        for n in names[k % len(names):] + names[:k % len(names)]:
            s = servers[n]
            cpu0 = server_cpu_seconds(s.proc.pid)
            async with BokehClient(s.url, timeout=120) as c:
                await c.pull()
            cpu[n].append(server_cpu_seconds(s.proc.pid) - cpu0)
    clients = {n: await BokehClient(s.url, timeout=120).connect() for n, s in servers.items()}
    for c in clients.values():
        await c.pull()
    change: dict[str, list[float]] = {n: [] for n in names}
    rng = random.Random(5)
    for k in range(2 * pairs):
        name = sorted(MOVES)[k % len(MOVES)]
        lo, hi = MOVES[name]
        value = 10.0 ** round(rng.uniform(lo, hi), 3)
        for n in names[k % len(names):] + names[:k % len(names)]:
            await asyncio.sleep(0.3)
            change[n].append(await clients[n].change_and_wait_data(name, value, timeout=timeout))
    for c in clients.values():
        await c.close()
    return {n: {"cpu": statistics.median(cpu[n]), "change_p50": percentile(change[n], 50),
                "change_p95": percentile(change[n], 95)} for n in names}


def pairs_table(patches: list[str], pairs: int, args: list[str], repo, timeout: float) -> list[str]:
    """Serve this checkout with every patch, again (the control) and once per patch switched
    off, all at once and pages built in their request (``--prepared-pages 0``); measure them
    interleaved (:func:`_pairs_measure`) and return the table."""
    import contextlib

    names = ["every patch", CONTROL, *patches]
    with contextlib.ExitStack() as stack:
        servers = {}
        for n in names:
            env = {"INSCORE_INTERNALS_OFF": n} if n in patches else None
            servers[n] = stack.enter_context(ServerProcess(*args, "--num-procs", "1", "--prepared-pages", "0",
                                                           repo=repo, env=env, startup_timeout=300,
                                                           prepared=None))
        got = run(_pairs_measure(servers, pairs, timeout), timeout=600 + 60 * pairs * len(names))
    base = got["every patch"]
    figs = (("page CPU (median)", "cpu", 1e3, "ms"), ("change p50", "change_p50", 1e3, "ms"),
            ("change p95", "change_p95", 1e3, "ms"))

    def gains(r):
        return [(r[k] - base[k]) / r[k] for _l, k, _s, _u in figs[:2] if r[k] > 0]  # (p95: shown)

    noise = max(abs(g) for g in gains(got[CONTROL]))
    bar = max(WORTH, noise)
    head = ["patch (with / without)", *(f[0] for f in figs[:2]), "change p95 (not counted)", "buys",
            "verdict"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for n in names[1:]:
        r = got[n]
        best = max(gains(r))
        verdict = ("the noise of this run" if n == CONTROL else _not_applied(n) or "keep" if best >= bar
                   else _not_applied(n) or f"drop (< {100 * bar:.0f} %)")
        cells = [n, *(f"{base[k] * sc:.0f} / {r[k] * sc:.0f} {u}" for _l, k, sc, u in figs),
                 f"{100 * best:.0f} %", verdict]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def write_results(lines: list[str], path: Path = RESULTS) -> None:
    """Replace this benchmark's section of ``path`` (:func:`benchmarks.results.write_section`:
    the other sections are kept; the file is made if missing)."""
    from benchmarks.results import write_section

    write_section(SECTION.removeprefix("## "), lines, path)


def _serve(args: list[str], repo, env: dict | None, sizes: list[int], a) -> tuple[list[dict], str, float]:
    with ServerProcess(*args, repo=repo, env=env, startup_timeout=240, prepared=None) as s:
        t0 = time.perf_counter()
        pool = "prepared_pages" not in (env or {}).get("INSCORE_INTERNALS_OFF", "")
        results = run(_measure(s, sizes, a.open, a.timeout, pool=pool), timeout=600 + 300 * len(sizes))
        log = s.log()
    return results, log, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    """Measure each checkout (and each patch switched off) and print the figures."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repo", action="append", default=None, metavar="DIR",
                   help="a checkout to serve (repeat for before/after; default: this one)")
    p.add_argument("--pages", type=_sizes, default=[30], metavar="N[,N...]",
                   help="pages opened at the same instant, one burst per size (default 30)")
    p.add_argument("--open", type=int, default=3, help="sessions already open, moving sliders (default 3)")
    p.add_argument("--timeout", type=float, default=30.0, help="a page's time limit, s (default 30)")
    p.add_argument("--args", default="", help="extra flags for the serve command of every checkout")
    p.add_argument("--both", action="store_true",
                   help="serve each checkout twice: pages built in their request (--prepared-pages 0), "
                        "then with its default prepared pages (before/after of app.server.pool)")
    p.add_argument("--patch-pages", type=int, default=None, metavar="N",
                   help="the burst of each patch's server (default: the first --pages; 0: none, the page "
                        "alone and the changes at rest only)")
    p.add_argument("--patches", type=_patches, default=[], metavar="NAMES|all",
                   help="also serve this checkout once per patch, with it switched off "
                        "(INSCORE_INTERNALS_OFF)")
    p.add_argument("--pair-patches", type=_patches, default=[], metavar="NAMES|all",
                   help="also measure these patches interleaved: one server each with it switched off, "
                        "the checkout twice, all at once, pages built in their request")
    p.add_argument("--pairs", type=int, default=12, metavar="N",
                   help="rounds of the interleaved measure (default 12: 12 pages and 24 changes a server)")
    p.add_argument("--write-results", action="store_true",
                   help=f"rewrite this benchmark's section of {RESULTS}")
    p.add_argument("--check", action="store_true", help="exit 1 if the last checkout misses the target")
    a = p.parse_args(argv)
    if not (0 <= a.open <= 20 and 1 <= a.timeout <= 300):
        p.error("open 0..20, timeout 1..300")
    runs = [(repo, extra) for repo in (a.repo or [None])
            for extra in ((["--prepared-pages", "0"], []) if a.both else ([],))]
    speed = speed_line()
    print(speed, flush=True)  # (machine.py: compare figures of the same hour)
    t_all = time.perf_counter()
    lines: list[str] = []
    last = base = None
    for repo, extra in runs if a.pages else ():
        name = (str(Path(repo).resolve()) if repo else "this checkout") + "".join(f" {x}" for x in extra)
        results, log, took = _serve([*a.args.split(), *extra], repo, None, a.pages, a)
        workers = log.count("inscore dashboard: worker")
        for r in results:
            block = _report(f"{name} ({workers or 1} server process{'es' if workers > 1 else ''}; "
                            f"{took:.0f} s)", r, r["pages"])
            print("\n".join(block), flush=True)
            lines += block
        last = results[-1]
        base = results[0]
    without: dict[str, dict] = {}
    patch_pages = (a.pages[0] if a.pages else 0) if a.patch_pages is None else a.patch_pages
    if patch_pages and base is not None and base["pages"] != patch_pages:
        base = None  # (the checkout's own figures are those of its first burst: same size needed)
    if a.patches and base is None:
        sizes = [patch_pages] if patch_pages else []
        results, _log, _took = _serve(a.args.split(), runs[-1][0], None, sizes, a)
        base = results[0]
        print("\n".join(_report(f"this checkout, every patch, for the table ({_took:.0f} s)", base,
                                 base["pages"])), flush=True)
    for patch in [CONTROL, *a.patches] if a.patches else ():
        env = None if patch == CONTROL else {"INSCORE_INTERNALS_OFF": patch}
        results, log, took = _serve(a.args.split(), runs[-1][0], env, [patch_pages] if patch_pages else [], a)
        without[patch] = r = results[0]
        what = "again, every patch (the control)" if patch == CONTROL else f"without patch {patch}"
        block = _report(f"this checkout {what} ({took:.0f} s)", r, r["pages"])
        print("\n".join(block), flush=True)
    table = patch_table(base, without, patch_pages) if without and base is not None else []
    if len(runs) > 1 or table:
        print("\n" + "\n".join(lines))
    if table:
        print("\n" + "\n".join(table))
    pair_table = (pairs_table(a.pair_patches, a.pairs, a.args.split(), runs[-1][0], a.timeout)
                  if a.pair_patches else [])
    if pair_table:
        print("\n" + "\n".join(pair_table))
    end = speed_line()
    print(end)
    if a.write_results:
        import platform
        from importlib.metadata import version

        head = [f"{datetime.date.today().isoformat()}; Python {platform.python_version()}, bokeh "
                f"{version('bokeh')}, panel {version('panel')}; {speed.removeprefix('machine: ')} at the "
                f"start, {end.removeprefix('machine: ').split('; ')[-1]} at the end (a shared machine: "
                f"compare only within this run); {time.perf_counter() - t_all:.0f} s in all. `python "
                f"benchmarks/page_cost.py --pages {','.join(map(str, a.pages)) or 0}"
                + (f" --patches {','.join(a.patches)}" if a.patches else "")
                + (f" --patch-pages {a.patch_pages}" if a.patch_pages is not None else "")
                + (f" --args '{a.args}'" if a.args else "") + " --write-results`: the "
                "server's default settings"
                + (" and those flags" if a.args else "") + f", {a.open} sessions moving sliders "
                "throughout (paused while the pages are prepared again between bursts)."]
        if lines:
            head += ["", "```", *lines, "```"]
        if table:
            head += ["", "Each patch switched off alone (`INSCORE_INTERNALS_OFF`, one server each)"
                     + (f", a burst of {patch_pages}" if patch_pages else ", no burst") + "; "
                     "\"buys\": the largest relative gain of its counted figures; a patch is kept "
                     "when it buys 10 % or more and more than the control row (the same server "
                     "again) differs by chance.", "", *table]
        if pair_table:
            head += ["", f"Interleaved, pages built in their request (`--pair-patches "
                     f"{','.join(a.pair_patches)} --pairs {a.pairs}`): the checkout with every patch, "
                     "again (the control) and once per patch switched off, all served at once with "
                     "`--num-procs 1 --prepared-pages 0`; round after round one page on each in turn "
                     f"({a.pairs} each, its server CPU), then one slider change on each in turn "
                     f"({2 * a.pairs} each), so the machine's drift is shared. \"buys\": the larger "
                     "relative gain of page CPU and change p50; kept at 10 % or more and more than the "
                     "control differs.", "", *pair_table]
        write_results(head)
        print(f"wrote {RESULTS}")
    if a.check and last is not None and not meets_target(last, last["pages"]):
        print("target missed: p95 <= 5 s, 0 errors, /liveness <= 1 s, change-to-data p95 <= 500 ms")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
