#!/usr/bin/env bash
# Write constraints/py3.X.txt, the pins scripts/install.sh installs from: for each Python, a
# clean `pip install -e .[test,sweep,docs]` in a throwaway environment (so pip picks the newest
# release of everything that Python gets within pyproject.toml's ranges), then `pip freeze`.
#   bash scripts/lock.sh             every supported Python (3.11, 3.12, 3.13)
#   bash scripts/lock.sh 3.12        only that one
# The files are this script's output: change pyproject.toml's ranges and run it again rather
# than editing them. Afterwards pyproject.toml's bokeh and panel ranges should span exactly the
# versions the files hold (tests/test_install_script.py checks it).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/pythons.sh
if [ "$#" -gt 0 ]; then versions=("$@"); else read -r -a versions <<<"$SUPPORTED"; fi
mkdir -p constraints
for v in "${versions[@]}"; do
  if ! supported "$v"; then echo "lock.sh: $v is not one of $SUPPORTED" >&2; exit 1; fi
  if ! py="$(find_python "$v")"; then echo "lock.sh: no Python $v found (on PATH or pyenv's)" >&2; exit 1; fi
  tmp="$(mktemp -d)"
  trap 'rm -rf "$tmp"' EXIT
  echo "lock.sh: Python $v ($py): installing .[test,sweep,docs] into a new environment" >&2
  "$py" -m venv "$tmp/venv"
  "$tmp/venv/bin/python" -m pip install --quiet --disable-pip-version-check -e ".[test,sweep,docs]"
  out="constraints/py$v.txt"
  {
    echo "# Written by scripts/lock.sh (do not edit): pip freeze of a clean install of"
    echo "# .[test,sweep,docs] on Python $("$tmp/venv/bin/python" -c 'import platform; print(platform.python_version())')."
    "$tmp/venv/bin/python" -m pip freeze --exclude-editable --disable-pip-version-check | grep -v '^-e '
  } >"$out.new"
  mv "$out.new" "$out"
  rm -rf "$tmp"
  trap - EXIT
  echo "lock.sh: wrote $out ($(grep -E '^(bokeh|panel)==' "$out" | tr '\n' ' '))" >&2
done
