#!/usr/bin/env bash
# Certificates of a mutual-TLS armplan deployment: one CA and, signed by it, the router's,
# the workers' and the clients' certificates and keys.
#
#   deploy/tls/make-certs.sh [--force] DIR [HOSTNAME...]
#
# Writes to DIR (created, mode 700):
#   ca.pem, ca.key           the CA (keep ca.key off the nodes: it signs new certificates)
#   router.pem, router.key   the router; subjectAltName = the HOSTNAMEs (DNS names or IP
#                            addresses; default: localhost and 127.0.0.1), the names the
#                            workers and clients connect to
#   worker.pem, worker.key   the workers (CN armplan-worker)
#   client.pem, client.key   the clients (CN armplan-client)
# Keys are EC P-256, mode 600. An existing CA in DIR is never overwritten unless --force is
# given (then every file is made anew, and certificates signed by the old CA stop working).
# Each node needs ca.pem and its own .pem and .key (e.g. under /etc/armplan/tls/).
set -euo pipefail

CA_DAYS=3650
LEAF_DAYS=825

usage() {
  echo "usage: $0 [--force] DIR [HOSTNAME...]" >&2
  exit 2
}

force=no
if [ "${1:-}" = "--force" ]; then
  force=yes
  shift
fi
case "${1:-}" in
  "" | -*) usage ;;
esac
dir=$1
shift
if [ "$#" -eq 0 ]; then
  set -- localhost 127.0.0.1
fi

if [ -e "$dir/ca.key" ] || [ -e "$dir/ca.pem" ]; then
  if [ "$force" != yes ]; then
    echo "$0: $dir already holds a CA (ca.key or ca.pem); pass --force to replace it" >&2
    exit 1
  fi
fi

umask 077
mkdir -p "$dir"
chmod 700 "$dir"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# The subjectAltName of the router: IP for addresses, DNS for names.
san=""
for host in "$@"; do
  case "$host" in
    *:*) kind=IP ;;
    *[!0-9.]*) kind=DNS ;;
    *) kind=IP ;;
  esac
  san="${san:+$san,}$kind:$host"
done

new_key() {
  openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null
  chmod 600 "$1"
}

# sign NAME CN EXTENSIONS: NAME.key and NAME.pem, signed by the CA.
sign() {
  new_key "$dir/$1.key"
  printf '%s\n' "$3" >"$work/$1.ext"
  openssl req -new -key "$dir/$1.key" -subj "/CN=$2" -out "$work/$1.csr"
  openssl x509 -req -in "$work/$1.csr" -CA "$dir/ca.pem" -CAkey "$dir/ca.key" \
    -set_serial "0x$(openssl rand -hex 16)" -days "$LEAF_DAYS" -sha256 \
    -extfile "$work/$1.ext" -out "$dir/$1.pem" 2>/dev/null
  chmod 644 "$dir/$1.pem"
}

new_key "$dir/ca.key"
openssl req -x509 -new -key "$dir/ca.key" -subj "/CN=armplan CA" -days "$CA_DAYS" -sha256 \
  -addext "basicConstraints=critical,CA:TRUE" \
  -addext "keyUsage=critical,keyCertSign,cRLSign" \
  -out "$dir/ca.pem"
chmod 644 "$dir/ca.pem"

leaf="basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature
subjectKeyIdentifier=hash
authorityKeyIdentifier=keyid"
sign router armplan-router "$leaf
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=$san"
sign worker armplan-worker "$leaf
extendedKeyUsage=clientAuth"
sign client armplan-client "$leaf
extendedKeyUsage=clientAuth"

echo "CA and certificates of router ($san), armplan-worker and armplan-client in $dir"
