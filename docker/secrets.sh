#!/usr/bin/env bash
# Make the compose stack's secrets in DIR (mode 700), each a file compose mounts under
# /run/secrets: the API token, a CA and the service's TLS certificate and key (for the names
# `service`, `localhost` and 127.0.0.1), the Zenoh router's user:password dictionary, and one
# Zenoh client configuration with credentials per identity (service, world, drone-0..N-1),
# the MAVLink 2 signing key of the autopilots and the key the world seals its clock with.
# Files that exist are kept, so running it again changes nothing; remove DIR for new ones.
#
#   docker/secrets.sh DIR [DRONES]        # DRONES=5
set -euo pipefail
dir=${1:?usage: docker/secrets.sh DIR [DRONES]}
drones=${2:-5}
case $drones in ''|*[!0-9]*) echo "secrets.sh: error: DRONES must be a number, got '$drones'" >&2; exit 2;; esac
command -v openssl >/dev/null || { echo "secrets.sh: error: openssl is missing" >&2; exit 2; }
umask 077
mkdir -p "$dir/zenoh"
chmod 700 "$dir"
random() { openssl rand -base64 33 | tr '+/' '-_'; }

[ -s "$dir/api_token" ] || random >"$dir/api_token"
for key in mavlink_key world_key; do
    [ -s "$dir/$key" ] || openssl rand -hex 32 >"$dir/$key"
done
if [ ! -s "$dir/tls_cert.pem" ]; then
    openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days 30 -subj "/CN=wildfire demo CA" \
        -keyout "$dir/ca_key.pem" -out "$dir/ca.pem" 2>/dev/null
    openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -subj "/CN=service" \
        -keyout "$dir/tls_key.pem" -out "$dir/tls.csr" 2>/dev/null
    printf 'subjectAltName=DNS:service,DNS:localhost,IP:127.0.0.1\nextendedKeyUsage=serverAuth\n' >"$dir/tls.ext"
    openssl x509 -req -in "$dir/tls.csr" -CA "$dir/ca.pem" -CAkey "$dir/ca_key.pem" -CAcreateserial -days 30 \
        -extfile "$dir/tls.ext" -out "$dir/tls_cert.pem" 2>/dev/null
    rm -f "$dir/tls.csr" "$dir/tls.ext" "$dir/ca.srl"
fi
users="service world"
for ((i = 0; i < drones; i++)); do users="$users drone-$i"; done
for user in $users; do
    if [ ! -s "$dir/zenoh/$user.json5" ]; then
        password=$(random)
        printf '%s:%s\n' "$user" "$password" >>"$dir/zenoh_users"
        printf '{transport: {auth: {usrpwd: {user: "%s", password: "%s"}}}}\n' "$user" "$password" \
            >"$dir/zenoh/$user.json5"
    fi
done
# The containers' user (uid 1000) reads them through the bind mounts; nobody else on this host can.
chmod 644 "$dir/api_token" "$dir/mavlink_key" "$dir/world_key" "$dir/ca.pem" "$dir/tls_cert.pem" "$dir/tls_key.pem" "$dir/zenoh_users" "$dir"/zenoh/*.json5
chmod 755 "$dir/zenoh"
echo "secrets in $dir"
