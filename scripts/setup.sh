#!/usr/bin/env bash
# Idempotent, non-interactive set-up: installs the Debian packages listed in
# scripts/debian-packages.txt that are missing, the web console's npm
# packages (web/package-lock.json) and builds it (web/dist), then configures
# and builds palpa in ./build (Release, Ninja). Safe to run again: it installs nothing
# that is present and rebuilds only what changed.
#
# Environment:
#   PALPA_BUILD_DIR   build folder (default: build)
#   PALPA_BUILD_TYPE  CMake build type (default: Release)
#   CI=true           warnings become errors (PALPA_WERROR=ON)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

mapfile -t wanted < <(grep -vE '^\s*(#|$)' scripts/debian-packages.txt)
missing=()
for p in "${wanted[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if ((${#missing[@]})); then
  echo "setup: installing ${#missing[@]} Debian package(s): ${missing[*]}"
  sudo=()
  if [[ $(id -u) -ne 0 ]]; then
    command -v sudo >/dev/null || { echo "setup: need root (or sudo) to install: ${missing[*]}" >&2; exit 1; }
    sudo=(sudo)
  fi
  export DEBIAN_FRONTEND=noninteractive
  "${sudo[@]}" apt-get update -q
  "${sudo[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

# The web console (web/): npm packages from the committed lock file (again
# only when it changed), then its build into web/dist, which `palpa sim --ui`
# serves.
if [[ -f web/package-lock.json ]]; then
  command -v npm >/dev/null || { echo "setup: npm (Node.js >= 20.19) is needed to build the web console" >&2; exit 1; }
  stamp=web/node_modules/.palpa-package-lock.json
  if ! cmp -s web/package-lock.json "$stamp"; then
    echo "setup: installing the web console's npm packages (npm ci)"
    (cd web && npm ci --no-audit --no-fund --loglevel=error)
    cp web/package-lock.json "$stamp"
  fi
  (cd web && npm run --silent build >/dev/null)
fi

build_dir="${PALPA_BUILD_DIR:-build}"
werror=OFF
[[ "${CI:-}" == "true" ]] && werror=ON
cmake -S . -B "$build_dir" -G Ninja \
  -DCMAKE_BUILD_TYPE="${PALPA_BUILD_TYPE:-Release}" \
  -DCMAKE_EXPORT_COMPILE_COMMANDS=ON \
  -DPALPA_WERROR="$werror" >/dev/null
cmake --build "$build_dir" --parallel "$(nproc)"
