#!/usr/bin/env bash
# A self-signed certificate for trying deploy/nginx.conf (browsers warn about it: for a class,
# use a real one, e.g. Let's Encrypt's; docs/deploy.md, "TLS").
#   bash deploy/self-signed-cert.sh [HOST] [DIR]    # default: localhost, deploy/certs
# Writes DIR/fullchain.pem and DIR/privkey.pem (an ECDSA P-256 key, valid 30 days, for HOST,
# localhost and 127.0.0.1), the names nginx.conf reads.
set -euo pipefail
host="${1:-localhost}"
dir="${2:-$(dirname "$0")/certs}"
if ! [[ "$host" =~ ^[A-Za-z0-9.-]+$ ]]; then
  echo "self-signed-cert.sh: '$host' is not a host name" >&2
  exit 2
fi
mkdir -p "$dir"
umask 077
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 30 \
  -subj "/CN=$host" -addext "subjectAltName=DNS:$host,DNS:localhost,IP:127.0.0.1" \
  -keyout "$dir/privkey.pem" -out "$dir/fullchain.pem" 2>/dev/null
chmod 644 "$dir/fullchain.pem"
echo "self-signed-cert.sh: wrote $dir/fullchain.pem and $dir/privkey.pem for $host" >&2
