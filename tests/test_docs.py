"""The README and the documentation say what is true: the README's runnable blocks run, every
path the architecture page names exists, one version is shown everywhere, and no process
history (session numbers, commit hashes, dated timings) is written into them.

The documentation itself is built by ``.ci/run`` (``sphinx-build -W``), not here: a build takes
about 20 s, more than a test of the suite should.
"""

from __future__ import annotations

import importlib.metadata
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import inscore

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
#: The documentation's own pages (not the build, not the included benchmark results).
PAGES = sorted(p for p in DOCS.rglob("*.md") if "_build" not in p.parts)

#: A runnable block: ``<!-- runnable -->`` on the line before a ```bash or ```python fence.
RUNNABLE = re.compile(r"<!-- runnable -->\n```(bash|python)\n(.*?)```", re.S)


def runnable_blocks() -> list[tuple[str, str]]:
    return RUNNABLE.findall(README.read_text())


def test_the_readme_is_for_users_and_short():
    text = README.read_text()
    assert len(text.splitlines()) <= 260
    assert text.splitlines()[0] == "# inscore"
    head = "\n".join(text.splitlines()[:20])
    assert "![" in head and "docs/_static/dashboard.png" in head, "the screenshot belongs at the top"
    assert (ROOT / "docs" / "_static" / "dashboard.png").stat().st_size > 10_000
    assert len(runnable_blocks()) >= 2


@pytest.mark.parametrize("kind,block", runnable_blocks(), ids=lambda v: v if v in ("bash", "python") else "")
def test_the_readme_runnable_blocks_run(kind, block, tmp_path):
    """Each block marked runnable runs, in an empty directory where ``.venv`` is this
    environment (so ``.venv/bin/inscore`` is the command the README means), and exits 0."""
    (tmp_path / ".venv").symlink_to(Path(sys.prefix))
    if kind == "bash":
        cmd = ["bash", "-euo", "pipefail", "-c", block]
    else:
        cmd = [sys.executable, "-c", block]
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"{kind} block failed:\n{block}\n--- stdout\n{r.stdout}\n--- stderr\n{r.stderr}"


#: Words a path in backticks starts with that make it a path of the repository.
TOP = ("inscore/", "app/", "tests/", "benchmarks/", "docs/", "scripts/", "deploy/", "notebooks/",
       "constraints/", ".ci/")


def named_paths(text: str) -> set[str]:
    out = set()
    for token in re.findall(r"`([^`\s]+)`", text):
        if token.startswith(TOP) or token in ("Dockerfile", "pyproject.toml"):
            out.add(token.rstrip(","))
    return out


def test_every_path_the_architecture_names_exists():
    paths = named_paths((DOCS / "architecture.md").read_text())
    assert len(paths) > 40
    missing = sorted(p for p in paths if not (ROOT / p).exists())
    assert not missing, f"docs/architecture.md names paths that do not exist: {missing}"


def test_named_paths_reads_backticked_paths_only():
    assert named_paths("`app/page/state.py` and `m/s` and `inscore.Scenario` and `Dockerfile`") == {
        "app/page/state.py", "Dockerfile"}


#: Process history that belongs in git, not in the README or the docs.
HISTORY = [
    (re.compile(r"\bsession \d+", re.I), "a session number"),
    (re.compile(r"`[0-9a-f]{7,40}`"), "a commit hash"),
    (re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b"), "a date"),
    (re.compile(r"tried and dropped|tried and not kept", re.I), "'tried and dropped'"),
]


@pytest.mark.parametrize("path", [README, *PAGES], ids=lambda p: str(p.relative_to(ROOT)))
def test_no_process_history_in_the_readme_or_docs(path):
    text = path.read_text()
    found = [(what, m.group(0)) for rx, what in HISTORY for m in rx.finditer(text)]
    assert not found, f"{path.relative_to(ROOT)}: {found}"


def test_one_version_everywhere():
    want = f"inscore {inscore.__version__}"
    assert importlib.metadata.version("inscore") == inscore.__version__
    inscore_cmd = Path(sys.executable).with_name("inscore")
    for cmd in ([str(inscore_cmd), "--version"], [sys.executable, "-m", "inscore", "--version"]):
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
        assert r.returncode == 0 and r.stdout.strip() == want, (cmd, r.stdout, r.stderr)


def test_python_m_inscore_is_the_inscore_command():
    r = subprocess.run([sys.executable, "-m", "inscore", "run", "--duration", "2", "--runs", "0"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "runs" in r.stderr  # the command's own validation message


def test_the_package_is_typed_and_licensed():
    assert (ROOT / "inscore" / "py.typed").exists()
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    files = importlib.metadata.files("inscore") or []
    meta = importlib.metadata.metadata("inscore")
    assert meta["Name"] == "inscore" and "MIT" in (meta.get("License") or "")
    assert files  # installed (editable or not)
