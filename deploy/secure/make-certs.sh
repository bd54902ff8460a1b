#!/usr/bin/env bash
# Make the certificates of a TEST deployment of pft with mutual TLS: one CA, one certificate
# per identity. The access control of deploy/secure/router.json5 matches identities by the
# certificate's common name (CN), so the CN is the role: router, learner, executor, robot,
# operator (the harness that puts environments and pushes).
#
# Usage: deploy/secure/make-certs.sh [OUT_DIR] [EXTRA_SAN ...]
#   OUT_DIR    where to write (default deploy/secure/certs); created if missing.
#   EXTRA_SAN  extra subjectAltName entries of the router certificate, e.g. DNS:router.pft.lan
#              or IP:10.213.0.1 (localhost and 127.0.0.1 are always included).
#
# Writes OUT_DIR/ca.pem (the CA certificate every process trusts), OUT_DIR/ca.key, and for each
# identity NAME: OUT_DIR/NAME.pem (certificate) and OUT_DIR/NAME.key (PKCS#8 EC P-256 key,
# mode 0600). Keys are made on this machine; for production, make each key on its own host and
# have the CA sign a request, and keep ca.key offline.
set -euo pipefail

out="${1:-$(dirname "$0")/certs}"
shift || true
days="${PFT_CERT_DAYS:-30}"
command -v openssl >/dev/null || { echo "make-certs.sh: openssl is not installed" >&2; exit 1; }
mkdir -p "$out"
umask 077

key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }

key "$out/ca.key"
openssl req -x509 -new -key "$out/ca.key" -sha256 -days "$days" -subj "/O=pft test/CN=pft test CA" \
    -addext "basicConstraints=critical,CA:TRUE" \
    -addext "keyUsage=critical,keyCertSign,cRLSign" \
    -out "$out/ca.pem"

sign() {  # sign NAME SAN
    local name="$1" san="$2" ext
    ext="$(mktemp)"
    cat >"$ext" <<EXT
basicConstraints=critical,CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=$san
EXT
    key "$out/$name.key"
    openssl req -new -key "$out/$name.key" -subj "/O=pft test/CN=$name" -out "$out/$name.csr"
    openssl x509 -req -in "$out/$name.csr" -CA "$out/ca.pem" -CAkey "$out/ca.key" \
        -CAcreateserial -days "$days" -sha256 -extfile "$ext" -out "$out/$name.pem" 2>/dev/null
    rm -f "$out/$name.csr" "$ext"
}

router_san="DNS:localhost,DNS:router,IP:127.0.0.1"
for extra in "$@"; do router_san="$router_san,$extra"; done
sign router "$router_san"
for name in learner executor robot operator; do
    sign "$name" "DNS:$name"
done
rm -f "$out/ca.srl"
chmod 0644 "$out"/*.pem
echo "make-certs.sh: wrote CA and certificates for router learner executor robot operator to $out"
