#!/usr/bin/env bash
# Installs every dependency from Debian packages (as root on Debian 12) and builds into build/.
# Usage: scripts/setup.sh [extra cmake args...]   (BUILD_DIR=... to build elsewhere)
set -euo pipefail
cd "$(dirname "$0")/.."
PKGS=(build-essential cmake pkg-config libbullet-dev libeigen3-dev libtinyxml2-dev libcli11-dev
      catch2 libomp-dev libcairo2-dev libmujoco-dev
      pybind11-dev python3-dev python3-numpy python3-pytest python3-torch)
missing=()
for p in "${PKGS[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
BUILD_DIR=${BUILD_DIR:-build}
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release "$@" >/dev/null
cmake --build "$BUILD_DIR" -j"$(nproc)"
