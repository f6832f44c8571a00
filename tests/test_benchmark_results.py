"""``benchmarks/results.py``: a benchmark's ``--write-results`` replaces its own section of
``RESULTS.md`` and keeps the others, and every benchmark script takes the flag."""

from __future__ import annotations

from pathlib import Path

from benchmarks import results

ROOT = Path(__file__).resolve().parents[1]
#: The scripts that are benchmarks (the others are the harness and helpers they import).
HELPERS = {"__init__", "load", "machine", "results"}


def test_a_section_is_replaced_and_the_others_kept(tmp_path):
    path = tmp_path / "RESULTS.md"
    results.write_section("A (a.py)", ["- one"], path)
    results.write_section("B (b.py)", ["- two"], path)
    results.write_section("A (a.py)", ["- three"], path)
    text = path.read_text()
    assert text.startswith("# Benchmark results\n")
    assert text.index("## A (a.py)") < text.index("## B (b.py)")
    assert "- three" in text and "- one" not in text and "- two" in text
    assert text.count("## A (a.py)") == 1


def test_main_writing_results_records_what_main_prints(tmp_path, capsys):
    path = tmp_path / "RESULTS.md"
    seen = []

    def main(argv):
        seen.append(argv)
        print("| figure | 42 |")
        return 0

    assert results.main_writing_results(main, "X (x.py)", ["--quick"], path) == 0
    assert not path.exists() and seen == [["--quick"]]
    assert results.main_writing_results(main, "X (x.py)", ["--quick", "--write-results"], path) == 0
    assert seen[-1] == ["--quick"]
    text = path.read_text()
    assert "## X (x.py)" in text and "| figure | 42 |" in text and "- date: " in text
    assert "--quick" in text and "load average" in text
    assert "| figure | 42 |" in capsys.readouterr().out  # still printed to the terminal


def test_every_benchmark_script_takes_write_results():
    scripts = sorted(p for p in (ROOT / "benchmarks").glob("*.py") if p.stem not in HELPERS)
    assert len(scripts) >= 10
    missing = [p.name for p in scripts if "--write-results" not in p.read_text()
               and "main_writing_results" not in p.read_text()]
    assert not missing, missing
