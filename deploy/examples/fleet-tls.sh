#!/usr/bin/env bash
# Make a fleet CA (once) and a certificate per drone for zenoh-tls.json5.
#   fleet-tls.sh DIR DRONE_NAME [EXTRA_SAN...]    e.g. fleet-tls.sh tls drone-2.plant-a.lan
# DIR/fleet-ca.{pem,key} are created if absent (keep fleet-ca.key offline); the drone's
# files land in DIR/DRONE_NAME/{drone.pem,drone.key,fleet-ca.pem}: copy that folder to the
# drone's /etc/pvswarm/tls/. EXTRA_SAN: more subjectAltNames, e.g. IP:10.42.0.12.
set -euo pipefail

(($# >= 2)) || { sed -n '2,6p' "$0" >&2; exit 64; }
dir=$1 name=$2
shift 2
san="DNS:$name"
for extra in "$@"; do san+=",$extra"; done

mkdir -p "$dir/$name"
umask 077
if [[ ! -f $dir/fleet-ca.pem ]]; then
    openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 3650 \
        -subj "/CN=pvswarm fleet CA" -keyout "$dir/fleet-ca.key" -out "$dir/fleet-ca.pem" \
        2>/dev/null
fi
openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -subj "/CN=$name" \
    -keyout "$dir/$name/drone.key" -out "$dir/$name/drone.csr" 2>/dev/null
openssl x509 -req -in "$dir/$name/drone.csr" -CA "$dir/fleet-ca.pem" \
    -CAkey "$dir/fleet-ca.key" -CAcreateserial -days 825 -out "$dir/$name/drone.pem" \
    -extfile <(printf 'subjectAltName=%s\nbasicConstraints=CA:FALSE\nkeyUsage=digitalSignature\nextendedKeyUsage=serverAuth,clientAuth\n' "$san") \
    2>/dev/null
rm -f "$dir/$name/drone.csr"
cp "$dir/fleet-ca.pem" "$dir/$name/fleet-ca.pem"
chmod 0644 "$dir/$name/drone.pem" "$dir/$name/fleet-ca.pem"
printf '%s\n' "$dir/$name"
