#!/usr/bin/env bash
# Make the certificates of a pft deployment with mutual TLS: one CA, the router's server
# certificate, and a client certificate per role and robot. The router's access control
# (deploy/secure/router.json5, made by `pft acl`) reads the client certificate's common name,
# ROLE.ROBOT (e.g. executor.athlete): the role, bound to one robot's keys pft/ROBOT/...
#
# Usage: deploy/secure/make-certs.sh [--force] [--ca-dir DIR] [--robot NAME]... [--no-router]
#                                    [--days N] OUT_DIR [EXTRA_SAN ...]
#   (options may come anywhere)
#   OUT_DIR       where the certificates go; created (mode 0700) if missing.
#   EXTRA_SAN     extra subjectAltName entries of the router certificate, e.g.
#                 DNS:router.pft.lan or IP:10.213.0.1 (localhost and 127.0.0.1 always are).
#   --robot NAME  a robot to make the role certificates of (repeat; default: athlete).
#   --no-router   do not make the router's certificate (e.g. adding a robot later).
#   --ca-dir DIR  where the CA's key and certificate live (default OUT_DIR/ca). An existing CA
#                 there is used, never replaced; to start a new CA, remove DIR yourself (every
#                 certificate it signed then stops being accepted).
#   --force       overwrite existing keys and certificates of OUT_DIR (without it, nothing is
#                 written when any of them exists).
#   --days N      validity of the new certificates (default 30, or $PFT_CERT_DAYS).
#
# Writes:
#   CA_DIR/ca.key, CA_DIR/ca.pem        the CA (keep CA_DIR off the hosts; it signs).
#   OUT_DIR/router/{ca,router}.pem, router.key
#                                       the router: a server certificate (serverAuth only).
#   OUT_DIR/ROBOT/{ca,learner,executor,robot,operator}.pem and ROLE.key
#                                       one client certificate per role (clientAuth only), CN
#                                       ROLE.ROBOT; copy ca.pem, ROLE.pem and ROLE.key of
#                                       ROBOT/ to /etc/pft/certs/ of the role's host.
# Every key is a PKCS#8 EC P-256 key, created empty with mode 0600 before any key material is
# written into it (a rewritten key never keeps an older, looser mode); certificates are 0644.
set -euo pipefail

prog="make-certs.sh"
die() { echo "$prog: $*" >&2; exit 1; }

force=0
router=1
ca_dir=""
days="${PFT_CERT_DAYS:-30}"
robots=()
positional=()
while (($#)); do
    case "$1" in
        --force) force=1; shift ;;
        --no-router) router=0; shift ;;
        --robot) (($# >= 2)) || die "--robot needs a NAME"; robots+=("$2"); shift 2 ;;
        --robot=*) robots+=("${1#--robot=}"); shift ;;
        --ca-dir) (($# >= 2)) || die "--ca-dir needs a DIR"; ca_dir="$2"; shift 2 ;;
        --ca-dir=*) ca_dir="${1#--ca-dir=}"; shift ;;
        --days) (($# >= 2)) || die "--days needs a number"; days="$2"; shift 2 ;;
        --days=*) days="${1#--days=}"; shift ;;
        -h|--help) sed -n '2,31p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        --) shift; positional+=("$@"); break ;;
        -*) die "unknown option $1 (see --help)" ;;
        *) positional+=("$1"); shift ;;
    esac
done
((${#positional[@]} >= 1)) || die "missing OUT_DIR (see --help)"
out="${positional[0]}"
extra_sans=("${positional[@]:1}")
((${#robots[@]})) || robots=(athlete)
[[ -n "$ca_dir" ]] || ca_dir="$out/ca"
[[ "$days" =~ ^[1-9][0-9]*$ ]] || die "--days: expected a positive whole number, got '$days'"
for san in "${extra_sans[@]}"; do
    [[ "$san" =~ ^(DNS|IP):[^,]+$ ]] || die "EXTRA_SAN '$san': expected DNS:NAME or IP:ADDRESS"
done
declare -A seen=()
for robot in "${robots[@]}"; do
    [[ "$robot" =~ ^[A-Za-z0-9_-]+$ ]] || die "--robot '$robot': use letters, digits, '_' or '-'"
    [[ "$robot" != router && "$robot" != ca ]] || die "--robot '$robot': reserved (a folder of OUT_DIR)"
    [[ -z "${seen[$robot]:-}" ]] || die "--robot '$robot' given twice"
    seen[$robot]=1
done
command -v openssl >/dev/null || die "openssl is not installed"
roles=(learner executor robot operator)

# Everything this run would write, checked before anything is written.
targets=()
((router)) && targets+=("$out/router/router.key" "$out/router/router.pem")
for robot in "${robots[@]}"; do
    for role in "${roles[@]}"; do targets+=("$out/$robot/$role.key" "$out/$robot/$role.pem"); done
done
if ((!force)); then
    existing=()
    for path in "${targets[@]}"; do [[ -e "$path" ]] && existing+=("$path"); done
    if ((${#existing[@]})); then
        die "refusing to overwrite ${existing[*]} (use --force to replace them)"
    fi
fi
new_ca=1
if [[ -e "$ca_dir/ca.key" || -e "$ca_dir/ca.pem" ]]; then
    [[ -f "$ca_dir/ca.key" && -f "$ca_dir/ca.pem" ]] \
        || die "$ca_dir holds only one of ca.key and ca.pem; restore the other or remove both"
    new_ca=0
fi

umask 077
tmpfiles=()
cleanup() { ((${#tmpfiles[@]})) && rm -f "${tmpfiles[@]}"; return 0; }
trap cleanup EXIT

scratch() {  # scratch DIR: REPLY = a new empty file of mode 0600 in DIR (removed on exit)
    REPLY="$(mktemp "$1/.make-certs.XXXXXX")"
    chmod 0600 "$REPLY"
    tmpfiles+=("$REPLY")
}

newkey() {  # newkey PATH: a new key, 0600 from its first byte, moved into place
    scratch "$(dirname "$1")"
    openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$REPLY" 2>/dev/null
    mv -f "$REPLY" "$1"
}

install -d -m 0700 "$out" "$ca_dir"
if ((new_ca)); then
    newkey "$ca_dir/ca.key"
    scratch "$ca_dir"
    cert="$REPLY"
    openssl req -x509 -new -key "$ca_dir/ca.key" -sha256 -days "$days" -subj "/O=pft/CN=pft CA" \
        -addext "basicConstraints=critical,CA:TRUE,pathlen:0" \
        -addext "keyUsage=critical,keyCertSign,cRLSign" \
        -out "$cert"
    chmod 0644 "$cert"
    mv -f "$cert" "$ca_dir/ca.pem"
    echo "$prog: made a new CA in $ca_dir (keep it off the hosts)"
else
    echo "$prog: using the CA of $ca_dir"
fi

sign() {  # sign DIR NAME CN USAGE [SAN]: DIR/NAME.key and DIR/NAME.pem signed by the CA
    local dir="$1" name="$2" cn="$3" usage="$4" san="${5:-}" ext csr cert
    install -d -m 0700 "$dir"
    scratch "$dir"
    ext="$REPLY"
    {
        echo "basicConstraints=critical,CA:FALSE"
        echo "keyUsage=critical,digitalSignature"
        echo "extendedKeyUsage=critical,$usage"
        [[ -z "$san" ]] || echo "subjectAltName=$san"
    } >"$ext"
    newkey "$dir/$name.key"
    scratch "$dir"
    csr="$REPLY"
    openssl req -new -key "$dir/$name.key" -subj "/O=pft/CN=$cn" -out "$csr"
    scratch "$dir"
    cert="$REPLY"
    openssl x509 -req -in "$csr" -CA "$ca_dir/ca.pem" -CAkey "$ca_dir/ca.key" -set_serial \
        "0x$(openssl rand -hex 16)" -days "$days" -sha256 -extfile "$ext" -out "$cert" 2>/dev/null
    chmod 0644 "$cert"
    mv -f "$cert" "$dir/$name.pem"
    install -m 0644 "$ca_dir/ca.pem" "$dir/ca.pem"
}

made=()
if ((router)); then
    router_san="DNS:localhost,DNS:router,IP:127.0.0.1"
    for extra in "${extra_sans[@]}"; do router_san="$router_san,$extra"; done
    sign "$out/router" router router serverAuth "$router_san"
    made+=("router/")
fi
for robot in "${robots[@]}"; do
    for role in "${roles[@]}"; do
        sign "$out/$robot" "$role" "$role.$robot" clientAuth
    done
    made+=("$robot/")
done
echo "$prog: wrote ${made[*]} in $out (CNs ROLE.ROBOT; keys 0600)"
