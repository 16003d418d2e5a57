#!/usr/bin/env bash
# Installs the Debian packages mdt needs, only when something is missing.
# Quiet when everything is present. Idempotent. Needs root (or sudo) to install.
set -euo pipefail
pkgs=(cmake g++ make pkg-config zlib1g-dev libzstd-dev zstd liblzma-dev libtiff-dev libhtscodecs-dev libpng-dev libopenexr-dev
      libgtest-dev libgmock-dev libbenchmark-dev libosmesa6-dev libcli11-dev
      nlohmann-json3-dev python3)
if [ "${1:-}" = "--tables" ]; then pkgs+=(zfp gnuplot-nox gzip); fi
if [ "${1:-}" = "--fuzz" ]; then pkgs+=(clang libclang-rt-14-dev); fi
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
echo "install-deps: installing ${missing[*]}" >&2
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
