#!/usr/bin/env bash
# The short check of inscore on one Python: the install with the test tools (that Python's
# constraints file), the engine's tests, then the dashboard served and driven in chromium
# (scripts/smoke_page.py: the page loads its data and one slider change reaches it).
#   bash scripts/smoke.sh python3.12     (or 3.12; any Python install.sh takes)
# The environment is kept between runs, one per Python, in ~/.cache/inscore-smoke/py3.X
# (SMOKE_VENV=DIR for another place; SMOKE_FRESH=1 for a new one in a temporary directory,
# removed afterwards), so a second run's install only finds the same pins and skips pip.
# Exit status: 0 all passed; 3 the install and the engine's tests passed but the page did not;
# 1 (or pytest's) an earlier step failed. CI runs this on the Pythons whose whole suite it
# does not run.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/pythons.sh
py="${1:?usage: scripts/smoke.sh PYTHON (e.g. python3.12)}"
if [[ "$py" =~ ^3\.[0-9]+$ ]]; then py="python$py"; fi
v="$(minor_of "$py")"
if [ -z "$v" ] && [[ "$py" =~ ^python(3\.[0-9]+)$ ]]; then v="${BASH_REMATCH[1]}"; fi
# The engine's tests: no server, no browser, no sweep cluster; without the three that take most
# of their time (~55 s: the smoother against a batch least squares, the datasheet ADEV's
# simulation), which the whole suite runs.
ENGINE_SKIP="not test_equals_batch_least_squares and not test_adev_reads_the_datasheet"
ENGINE_TESTS=(tests/test_allan.py tests/test_analysis.py tests/test_discretize.py tests/test_layout.py
              tests/test_fields.py tests/test_filters.py tests/test_io.py tests/test_kalman.py
              tests/test_metrics.py tests/test_scenario.py tests/test_sensors.py tests/test_simulate.py
              tests/test_smoother.py)
if [ "${SMOKE_FRESH:-0}" = 1 ]; then
  tmp="$(mktemp -d)"
  trap 'rm -rf "$tmp"' EXIT
  venv="$tmp/venv"
else
  venv="${SMOKE_VENV:-${XDG_CACHE_HOME:-$HOME/.cache}/inscore-smoke/py${v:-unknown}}"
  mkdir -p "$(dirname "$venv")"
fi
t0=$SECONDS
PYTHON="$py" VENV="$venv" bash scripts/install.sh --test
t_install=$((SECONDS - t0))
t0=$SECONDS
"$venv/bin/python" -m pytest -q -p no:cacheprovider -m "not slow" -k "$ENGINE_SKIP" "${ENGINE_TESTS[@]}"
t_tests=$((SECONDS - t0))
t0=$SECONDS
page=0
"$venv/bin/python" scripts/smoke_page.py || page=$?
t_page=$((SECONDS - t0))
name="$("$venv/bin/python" -c 'import platform; print("Python", platform.python_version())')"
times="install ${t_install} s, engine tests ${t_tests} s, page and slider ${t_page} s"
if [ "$page" != 0 ]; then
  echo "smoke.sh: $name: the install and the engine's tests passed, the page did not ($times)" >&2
  exit 3
fi
echo "smoke.sh: $name passed: $times"
