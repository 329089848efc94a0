#!/usr/bin/env bash
# Installs the Debian packages the test suite uses as independent tools, when they are missing:
# systemd-nspawn (the service under a real systemd), shellcheck (install.sh), exiftool (frame
# metadata read back), openssl (TLS certificates), iproute2 (network-namespace partitions),
# chromium and its chromedriver (the live view in a real browser).
# Needs root and apt-get; elsewhere it says what is missing and the tests that need it skip.
set -euo pipefail

declare -A needs=(
    [systemd-nspawn]=systemd-container
    [shellcheck]=shellcheck
    [exiftool]=libimage-exiftool-perl
    [openssl]=openssl
    [ip]=iproute2
    [chromium]=chromium
    [chromedriver]=chromium-driver
)
missing=()
for tool in "${!needs[@]}"; do
    command -v "$tool" >/dev/null 2>&1 || missing+=("${needs[$tool]}")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null 2>&1; then
    echo "tests: not installed (tests that need them will skip): ${missing[*]}" >&2
    exit 0
fi
echo "tests: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq >/dev/null
apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
