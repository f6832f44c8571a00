"""Shared fixtures and helpers of the test suite."""

from __future__ import annotations

import fcntl
import os
import shutil
import sys
import tempfile
import warnings
from pathlib import Path

import pytest

import inscore

#: The repository, on the path after the installed packages: the load tests import the
#: benchmarks' load harness as ``benchmarks.load`` (``tests/`` itself is on the path for
#: :mod:`support`).
_REPO = str(Path(__file__).resolve().parents[1])
if _REPO not in sys.path:
    sys.path.append(_REPO)


@pytest.fixture(autouse=True)
def _engine_warnings_are_errors():
    """An unexpected InscoreWarning fails the test (tests that expect one use pytest.warns)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", inscore.InscoreWarning)
        yield


#: Test modules that start servers (beside the ``test_deploy_*`` ones): marked ``deploy``.
DEPLOY_MODULES = frozenset({"test_pool"})


@pytest.hookimpl(tryfirst=True)  # before -m selects by these markers
def pytest_collection_modifyitems(config, items):
    """One pytest-xdist group per test module, and one for all browser tests: a module's tests
    share its server (a module-scoped fixture), and the browser tests share one dashboard and
    chromium per worker, so splitting them would start those again on the other worker.
    xdist's own order of the groups (most tests first) is kept: running the longest first does
    not finish sooner on two cores, where the heavy groups then overlap and slow each other
    down. Every test under ``tests/browser/`` is marked ``browser``, and every test of a module
    that starts servers (``test_deploy_*``, :data:`DEPLOY_MODULES`) ``deploy``."""
    for item in items:
        path = Path(str(item.path))
        in_browser = "browser" in path.parent.parts
        group = "browser" if in_browser else path.stem
        item.add_marker(pytest.mark.xdist_group(group))
        if in_browser:
            item.add_marker(pytest.mark.browser)
        if path.stem.startswith("test_deploy_") or path.stem in DEPLOY_MODULES:
            item.add_marker(pytest.mark.deploy)


def pytest_configure(config):
    """The controller (or a run without xdist) makes the directory of the ``alone`` locks; the
    workers it starts inherit it."""
    if not hasattr(config, "workerinput") and "INSCORE_TEST_LOCKS" not in os.environ:
        config._inscore_locks = tempfile.mkdtemp(prefix="inscore-test-locks-")
        os.environ["INSCORE_TEST_LOCKS"] = config._inscore_locks


def pytest_unconfigure(config):
    """Nothing is left in the temporary directory."""
    d = getattr(config, "_inscore_locks", None)
    if d is not None:
        shutil.rmtree(d, ignore_errors=True)
        os.environ.pop("INSCORE_TEST_LOCKS", None)


#: An ``alone`` test starts once the machine's CPU is this idle over a 1 s window (a fraction of
#: all cores), or after ``QUIET_WAIT_S``.
QUIET_BUSY = 0.25
QUIET_WAIT_S = 60.0


def _wait_for_a_quiet_machine(item) -> None:
    """Wait (bounded) until no other process keeps the cores busy: with the lock held no other
    test runs, but servers that tests have left idle may still build their prepared pages
    (about half a core-second a page), which a timing ratio would count. The wait is recorded
    as the test's user property ``quiet_wait_s``; giving up after ``QUIET_WAIT_S`` is printed."""
    import time

    import psutil

    t0 = time.monotonic()
    while psutil.cpu_percent(interval=1.0) >= 100 * QUIET_BUSY:
        if time.monotonic() - t0 > QUIET_WAIT_S:
            print(f"\n{item.name}: the machine was still busy after {QUIET_WAIT_S:.0f} s; running anyway")
            return
    item.user_properties.append(("quiet_wait_s", round(time.monotonic() - t0, 1)))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """A test marked ``alone`` has the machine to itself: under pytest-xdist every other test
    holds a shared lock for its whole protocol (its module's server start and stop included),
    and an ``alone`` test takes it exclusively, so the other worker waits between two of its
    tests. Writer-preferring: an ``alone`` test first closes the gate that other tests pass
    through, so a busy worker cannot starve it. Without xdist the locks are uncontended."""
    alone = item.get_closest_marker("alone") is not None
    d = Path(os.environ["INSCORE_TEST_LOCKS"])
    with open(d / "gate", "a+") as gate, open(d / "lock", "a+") as lock:
        if alone:
            fcntl.flock(gate, fcntl.LOCK_EX)
            fcntl.flock(lock, fcntl.LOCK_EX)
            _wait_for_a_quiet_machine(item)
        else:
            fcntl.flock(gate, fcntl.LOCK_SH)
            fcntl.flock(lock, fcntl.LOCK_SH)
            fcntl.flock(gate, fcntl.LOCK_UN)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
            if alone:
                fcntl.flock(gate, fcntl.LOCK_UN)
