#!/usr/bin/env bash
# Build the Docker image, run it, wait until Docker calls it healthy, open the page, print what
# it cost, then stop and remove the container.
#   bash scripts/docker-smoke.sh      needs a Docker daemon that answers `docker info`
# When no image of the Dockerfile's FROM name exists (no registry reachable), it is made from
# Debian's packages with debootstrap (root): the release whose python3 is the FROM's Python
# (bookworm: 3.11, trixie: 3.13), with python3-venv and this machine's CA bundle (so pip
# trusts what this machine trusts), imported under the FROM name and kept for the next run.
# Prints the build time, the image's size and its size over the base, the time to healthy,
# the server's uid and the page's size; exits 1 with a sentence if any step fails.
set -euo pipefail
cd "$(dirname "$0")/.."
tag="${IMAGE:-inscore:smoke}"
from="$(awk 'toupper($1) == "FROM" { print $2; exit }' Dockerfile)"
say() { echo "docker-smoke: $*"; }
fail() { echo "docker-smoke: $*" >&2; exit 1; }
mb() { awk -v b="$1" 'BEGIN { printf "%.0f MB", b / 1e6 }'; }
docker info >/dev/null 2>&1 || fail "no Docker daemon answers 'docker info'"

make_base() {
  local suite root mirror
  case "$from" in
    python:3.11-slim) suite=bookworm ;;
    python:3.13-slim) suite=trixie ;;
    *) fail "no Debian release has the Python of $from as its python3: pull or build $from first" ;;
  esac
  command -v debootstrap >/dev/null 2>&1 || fail "$from is not here and debootstrap is missing (apt-get install debootstrap)"
  # This machine's Debian mirror (its apt sources), unless DEBIAN_MIRROR says another.
  mirror="${DEBIAN_MIRROR:-$(awk '/^URIs:/ { print $2; exit }' /etc/apt/sources.list.d/debian.sources 2>/dev/null || true)}"
  if [ -z "$mirror" ]; then mirror="$(awk '$1 == "deb" { print $2; exit }' /etc/apt/sources.list 2>/dev/null || true)"; fi
  [ -n "$mirror" ] || fail "no Debian mirror in this machine's apt sources: set DEBIAN_MIRROR="
  root="$(mktemp -d)"
  say "making $from from Debian $suite with debootstrap"
  debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates,passwd \
    "$suite" "$root" "$mirror" >"$root.log" 2>&1 || { tail -20 "$root.log" >&2; fail "debootstrap $suite failed"; }
  cp /etc/ssl/certs/ca-certificates.crt "$root/etc/ssl/certs/ca-certificates.crt"
  chroot "$root" apt-get clean
  rm -rf "$root"/var/lib/apt/lists/* "$root"/var/cache/apt/*.bin
  tar -C "$root" -c . | docker import \
    -c 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' -c 'ENV LANG=C.UTF-8' \
    -c 'CMD ["python3"]' - "$from" >/dev/null
  rm -rf "$root" "$root.log"
}

docker image inspect "$from" >/dev/null 2>&1 || make_base
t0=$(date +%s)
docker build -q -t "$tag" . >/dev/null || fail "docker build failed"
build_s=$(( $(date +%s) - t0 ))
size=$(docker image inspect -f '{{.Size}}' "$tag")
base=$(docker image inspect -f '{{.Size}}' "$from")
say "built $tag in ${build_s} s: $(mb "$size"), $(mb $((size - base))) over its base $from ($(mb "$base"))"

port="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
# The image's own HEALTHCHECK command, probed every 2 s instead of 30 s so the smoke is short.
cid="$(docker run -d --health-interval 2s -p "127.0.0.1:$port:5006" \
  -e INSCORE_ALLOW_WEBSOCKET_ORIGIN="localhost:$port" "$tag")"
trap 'docker rm -f "$cid" >/dev/null 2>&1 || true' EXIT
t0=$(date +%s)
health=starting
while [ "$health" = starting ] && [ $(( $(date +%s) - t0 )) -lt 240 ]; do
  sleep 1
  health="$(docker inspect -f '{{.State.Health.Status}}' "$cid")"
done
healthy_s=$(( $(date +%s) - t0 ))
if [ "$health" != healthy ]; then docker logs --tail 30 "$cid" >&2 || true; fail "the container is $health after ${healthy_s} s"; fi
uid="$(docker exec "$cid" awk '/^Uid:/ { print $2 }' /proc/1/status)"
page="$(python3 -c 'import sys, urllib.request as u
b = u.urlopen(sys.argv[1], timeout=60).read()
print(len(b) if b"\"token\"" in b else 0)' "http://localhost:$port/")" || page=0
[ "$page" -gt 0 ] || { docker logs --tail 30 "$cid" >&2 || true; fail "the page has no session token"; }
say "healthy after ${healthy_s} s; the server runs as uid $uid; the page ($page bytes) carries a session token"
# What the image's environment holds, largest first (site-packages, MB).
docker exec "$cid" sh -c 'cd /app/.venv/lib/python3*/site-packages && du -sm -- * | sort -rn | head -12' \
  | awk '{ printf "%s %s MB; ", $2, $1 } END { print "" }' | sed 's/^/docker-smoke: largest in site-packages: /'
t0=$(date +%s)
docker stop -t 30 "$cid" >/dev/null
code="$(docker inspect -f '{{.State.ExitCode}}' "$cid")"
docker rm "$cid" >/dev/null
trap - EXIT
say "stopped in $(( $(date +%s) - t0 )) s with exit code $code, and removed"
[ "$code" = 0 ] || fail "the server exited with $code on docker stop"
