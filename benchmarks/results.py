"""``benchmarks/RESULTS.md``: one section per benchmark, each rewritten by its own script.

Every benchmark script takes ``--write-results``; with it, the script's section of
``RESULTS.md`` (from its ``## `` heading to the next) is replaced by the machine, the date and
the figures of this run, and the other sections are kept. A script either hands its own
lines to :func:`write_section`, or runs its ``main`` through :func:`main_writing_results`,
which records what ``main`` prints (the figures a reader sees on the terminal) and writes it
as the section's table.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import io
import os
import platform
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

__all__ = ["RESULTS", "machine_lines", "main_writing_results", "write_section"]

RESULTS = Path(__file__).resolve().parent / "RESULTS.md"
HEAD = ("# Benchmark results\n\nOne section per benchmark, each rewritten by its script's "
        "`--write-results`: the machine, the date and the figures of its last run.\n")


def machine_lines() -> list[str]:
    """The date and the machine of a run: cores, Python, the load and the speed of this hour
    (:func:`machine.speed_line`), so two figures are compared only when their lines agree."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from machine import speed_line

    return [f"- date: {datetime.date.today().isoformat()}",
            f"- machine: {platform.node() or 'this machine'}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}; {speed_line().removeprefix('machine: ')}"]


def write_section(section: str, lines: Sequence[str], path: Path = RESULTS) -> None:
    """Rewrite ``section`` (the text of its ``## `` heading) of ``path`` with ``lines``, keeping
    the other sections in their order; a new section goes last; the file is made if missing."""
    text = path.read_text() if path.exists() else HEAD
    head, _, rest = text.partition("\n## ")
    sections = [] if not rest else [s if s.startswith("## ") else "## " + s
                                    for s in ("## " + rest).split("\n## ")]
    body = "\n".join([f"## {section}", "", *lines]) + "\n"
    for i, s in enumerate(sections):
        if s.splitlines()[0] == f"## {section}":
            sections[i] = body
            break
    else:
        sections.append(body)
    path.write_text(head.rstrip("\n") + "\n\n" + "\n".join(s.rstrip("\n") + "\n" for s in sections))


class _Tee(io.TextIOBase):
    def __init__(self, *streams):
        self.streams = streams

    def write(self, s: str) -> int:
        for st in self.streams:
            st.write(s)
        return len(s)

    def flush(self) -> None:
        for st in self.streams:
            st.flush()


def main_writing_results(main: Callable[[list[str]], int | None], section: str,
                         argv: list[str] | None = None, path: Path = RESULTS) -> int:
    """Run ``main(argv)`` (``--write-results`` taken out of ``argv`` first); with
    ``--write-results``, write what it printed to stdout as ``section``'s table of ``path``,
    under :func:`machine_lines`. Returns ``main``'s exit code (0 for ``None``)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--write-results", action="store_true")
    ns, rest = pre.parse_known_args(argv)
    if "-h" in rest or "--help" in rest:
        print(f"--write-results: rewrite the section '{section}' of {path}", file=sys.stderr)
    if not ns.write_results:
        return main(rest) or 0
    out = io.StringIO()
    with contextlib.redirect_stdout(_Tee(sys.stdout, out)):
        code = main(rest) or 0
    command = " ".join(["python", f"benchmarks/{Path(sys.argv[0]).name}", *rest])
    write_section(section, [*machine_lines(), f"- command: `{command}`" + ("" if code == 0 else
                                                                           f" (exit code {code})"),
                            "", "```text", out.getvalue().rstrip("\n"), "```"], path)
    print(f"wrote the section '{section}' of {path}")
    return code
