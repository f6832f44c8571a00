#!/usr/bin/env bash
# Set up ./.venv with inscore and its pinned dependencies (constraints/py3.X.txt, one file per
# Python minor version, written by scripts/lock.sh).
#   bash scripts/install.sh          the engine and the dashboard
#   bash scripts/install.sh --test   also the test and documentation tools, Debian's chromium and
#                                    axe-core (browser tests) and Debian's nginx (the reverse-proxy test)
#   PYTHON=python3.12 bash scripts/install.sh   that Python (3.11, 3.12 or 3.13); by default the
#                                    existing .venv's, else the newest found (on PATH, or pyenv's)
#   VENV=.venv313 bash scripts/install.sh       another environment directory than .venv
#   INSCORE_SLIM=1 bash scripts/install.sh      (the Dockerfile) also drop the libraries' own test suites
# The Dockerfile runs this same script; CI runs it through the README's commands.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/pythons.sh
extras=""
if [ "${1:-}" = "--test" ]; then extras="[test,sweep,docs]"; fi
venv="${VENV:-.venv}"

py="${PYTHON:-}"
if [ -z "$py" ] && [ -x "$venv/bin/python" ] && supported "$(minor_of "$venv/bin/python")"; then
  py="$venv/bin/python"   # keep the environment's Python: pip installs into it as it is
fi
if [ -z "$py" ]; then
  for v in $SUPPORTED; do
    if py="$(find_python "$v")"; then break; fi
    py=""
  done
  if [ -z "$py" ]; then py=python3; fi   # refused just below, naming what it is
fi
ver="$(minor_of "$py")"
if [ -z "$ver" ] && [[ "$py" =~ ^python(3\.[0-9]+)$ ]] && alt="$(find_python "${BASH_REMATCH[1]}")"; then
  py="$alt" && ver="$(minor_of "$py")"   # PYTHON=python3.13 where that is only a pyenv shim
fi
if ! supported "$ver"; then
  echo "install.sh: inscore needs Python 3.11, 3.12 or 3.13, but $py is ${ver:+Python }${ver:-not a Python that runs}; set PYTHON= to one of those." >&2
  exit 1
fi
constraints="constraints/py$ver.txt"
if [ -x "$venv/bin/python" ] && [ "$(minor_of "$venv/bin/python")" != "$ver" ]; then
  echo "install.sh: $venv is Python $(minor_of "$venv/bin/python"), not the $ver asked for; remove it or set VENV= to another directory." >&2
  exit 1
fi
if [ ! -x "$venv/bin/python" ]; then
  "$py" -m venv "$venv"
fi
vpy="$venv/bin/python"
pip=("$vpy" -m pip install --quiet --disable-pip-version-check -c "$constraints")
# What this environment was last installed with (the pins, pyproject.toml and the extras; then
# the checkout the editable install points at): the same pins again skip pip, and only inscore
# itself is installed again from another checkout. Remove the file to make pip check everything.
stamp="$venv/.inscore-installed"
want="$(cat "$constraints" pyproject.toml | sha256sum | cut -c1-32) ${extras:-runtime}"
if [ "$(head -1 "$stamp" 2>/dev/null)" = "$want" ]; then
  if [ "$(sed -n 2p "$stamp")" = "$PWD" ]; then
    echo "install.sh: $venv already holds these pins (${extras:-runtime}); pip skipped" >&2
  else
    "${pip[@]}" --no-deps -e .
  fi
elif [ -n "$extras" ]; then
  rm -f "$stamp"
  "${pip[@]}" -e ".${extras}"
else
  rm -f "$stamp"
  # The runtime: inscore's own dependencies only (allantools, the Allan deviation's reference,
  # is a test extra), so the dashboard and the Docker image carry no test or documentation tools.
  "${pip[@]}" -e .
  if [ "${INSCORE_SLIM:-0}" = 1 ]; then
    # (the Docker image) Drop the test suites the libraries ship inside their packages
    # (pandas/tests, numba/tests, scipy's, numpy's...: ~100 MB), which nothing imports to run.
    site="$("$vpy" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
    find "$site" -mindepth 2 -type d -name tests -prune -exec rm -rf {} +
  fi
fi
printf '%s\n%s\n' "$want" "$PWD" >"$stamp"

if [ -n "$extras" ] && [ ! -x /usr/bin/chromium ]; then
  echo "install.sh: installing Debian's chromium for the browser tests" >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq && apt-get install -y -qq chromium >/dev/null
fi
if [ -n "$extras" ] && [ ! -x /usr/sbin/nginx ]; then
  # Debian's nginx for tests/test_deploy_nginx.py (deploy/nginx.conf in front of two servers);
  # the test runs it as the current user with a prefix of its own, never as the system service.
  echo "install.sh: installing Debian's nginx for the reverse-proxy test" >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq && apt-get install -y -qq nginx >/dev/null
fi
if [ -n "$extras" ] && [ ! -f .venv/node/node_modules/axe-core/axe.min.js ]; then
  # axe-core (the accessibility engine) for tests/browser/test_a11y.py: read from disk and
  # injected into the page, so the browser tests fetch nothing from the network. It is the
  # same for every Python, so it lives in .venv/node whichever VENV this installs.
  if ! command -v npm >/dev/null 2>&1; then
    echo "install.sh: installing Debian's npm for axe-core" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq && apt-get install -y -qq npm >/dev/null
  fi
  npm install --silent --no-save --no-audit --no-fund --prefix .venv/node axe-core@4.10.3
fi
if [ -n "$extras" ] && [ ! -f .venv/node/node_modules/mathjax/es5/tex-chtml.js ]; then
  # MathJax for the documentation's equations (docs/conf.py copies it into the build), so a
  # page of docs/_build read offline fetches nothing either.
  npm install --silent --no-save --no-audit --no-fund --prefix .venv/node mathjax@3.2.2 axe-core@4.10.3
fi
echo "install.sh: $venv is Python $ver with $constraints${extras:+ and the test tools}" >&2
# Compile the numba kernels once, so the first request does not pay for it.
"$vpy" -c "import inscore; inscore.warm_up()"
