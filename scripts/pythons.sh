# shellcheck shell=bash
# The Pythons inscore supports and how to find them; sourced by install.sh, lock.sh, smoke.sh.
SUPPORTED="3.13 3.12 3.11"   # newest first: install.sh's default is the first one found

# The "3.X" of a Python command, or nothing if it does not run (a pyenv shim of a version that
# is not selected exits non-zero).
minor_of() { "$1" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null || true; }

# Whether "3.X" is one of $SUPPORTED.
supported() { case " $SUPPORTED " in *" $1 "*) return 0 ;; *) return 1 ;; esac; }

# Print a working command for Python 3.X: python3.X on PATH, else the newest pyenv build of 3.X;
# return 1 when there is none.
find_python() {
  local v="$1" c
  if [ "$(minor_of "python$v")" = "$v" ]; then echo "python$v"; return 0; fi
  if command -v pyenv >/dev/null 2>&1; then
    for c in $(ls -d "$(pyenv root)/versions/$v".* 2>/dev/null | sort -V -r); do
      if [ "$(minor_of "$c/bin/python$v")" = "$v" ]; then echo "$c/bin/python$v"; return 0; fi
    done
  fi
  return 1
}
