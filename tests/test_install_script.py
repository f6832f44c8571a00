"""scripts/install.sh refuses a Python it does not support in one sentence, and the pins it installs
from (constraints/py3.X.txt, one per supported Python, written by scripts/lock.sh) pin bokeh and
panel within pyproject.toml's ranges, which span exactly what the files hold. Under a second."""

from __future__ import annotations

import re
import subprocess
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ("install.sh", "lock.sh", "smoke.sh", "docker-smoke.sh", "pythons.sh")


def supported() -> list[str]:
    """The "3.X" of every Python scripts/pythons.sh lists."""
    m = re.search(r'^SUPPORTED="([^"]+)"', (ROOT / "scripts" / "pythons.sh").read_text(), re.M)
    return m.group(1).split()


def fake_python(path: Path, version: str) -> Path:
    """An executable that answers any command with ``version``, as install.sh asks a Python for its own."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"#!/bin/sh\necho {version}\n")
    path.chmod(0o755)
    return path


def install(tmp_path: Path, python: str, venv: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(ROOT / "scripts" / "install.sh")], env={
        "PATH": "/usr/bin:/bin", "PYTHON": python, "VENV": str(venv)},
        capture_output=True, text=True, timeout=30, cwd=tmp_path)


def test_an_unsupported_python_is_refused_in_one_sentence(tmp_path):
    venv = tmp_path / "venv"
    r = install(tmp_path, str(fake_python(tmp_path / "python3.10", "3.10")), venv)
    assert r.returncode == 1 and r.stdout == ""
    assert r.stderr.startswith("install.sh: inscore needs Python 3.11, 3.12 or 3.13, but ")
    assert "is Python 3.10; set PYTHON= to one of those." in r.stderr
    assert r.stderr.count("\n") == 1 and not venv.exists()


def test_a_python_that_does_not_run_is_refused(tmp_path):
    r = install(tmp_path, str(tmp_path / "no-such-python"), tmp_path / "venv")
    assert r.returncode == 1
    assert "no-such-python is not a Python that runs; set PYTHON= to one of those." in r.stderr


def test_an_environment_of_another_python_is_not_mixed(tmp_path):
    venv = tmp_path / "venv"
    fake_python(venv / "bin" / "python", "3.12")
    r = install(tmp_path, str(fake_python(tmp_path / "python3.11", "3.11")), venv)
    assert r.returncode == 1
    assert "venv is Python 3.12, not the 3.11 asked for; remove it or set VENV=" in r.stderr


def test_the_scripts_parse():
    for name in SCRIPTS:
        r = subprocess.run(["bash", "-n", str(ROOT / "scripts" / name)], capture_output=True, text=True)
        assert r.returncode == 0, (name, r.stderr)


def pins(version: str) -> dict[str, Version]:
    text = (ROOT / "constraints" / f"py{version}.txt").read_text()
    out = {}
    for line in text.splitlines():
        if "==" in line and not line.startswith("#"):
            name, v = line.split("==")
            out[name.strip().lower()] = Version(v.strip())
    return out


def test_one_constraints_file_per_supported_python_and_requires_python_spans_them():
    files = sorted(p.stem.removeprefix("py") for p in (ROOT / "constraints").glob("py3.*.txt"))
    versions = supported()
    assert files == sorted(versions)
    spec = Requirement("python" + tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
                       ["requires-python"]).specifier
    assert all(Version(v) in spec for v in versions)
    newest = max(Version(v) for v in versions)
    oldest = min(Version(v) for v in versions)
    assert Version(f"{newest.major}.{newest.minor + 1}") not in spec
    assert Version(f"{oldest.major}.{oldest.minor - 1}.99") not in spec
    assert not (ROOT / "constraints.txt").exists()


@pytest.mark.parametrize("lib", ["bokeh", "panel"])
def test_each_constraints_file_pins_it_within_the_range_the_files_span(lib):
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    req = next(Requirement(d) for d in deps if Requirement(d).name == lib)
    pinned = [pins(v)[lib] for v in supported()]  # (a KeyError: a file without the pin)
    assert all(p in req.specifier for p in pinned), (req, pinned)
    lower = [s for s in req.specifier if s.operator == ">="]
    upper = [s for s in req.specifier if s.operator == "<"]
    assert len(lower) == 1 and len(upper) == 1, req
    assert Version(lower[0].version) == min(pinned), (req, pinned)
    top = max(pinned)
    assert Version(upper[0].version) == Version(f"{top.major}.{top.minor + 1}"), (req, pinned)


def test_the_smoke_runs_test_files_that_exist():
    """Every test file scripts/smoke.sh names is in tests/: a renamed file fails here, not in CI's smoke."""
    text = (ROOT / "scripts" / "smoke.sh").read_text()
    names = re.findall(r"tests/test_\w+\.py", text)
    assert len(names) >= 10
    missing = [n for n in names if not (ROOT / n).is_file()]
    assert not missing, f"scripts/smoke.sh names test files that are not there: {missing}"
