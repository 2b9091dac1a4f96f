#!/usr/bin/env bash
# Sets up (scripts/setup.sh) and runs the main job: `palpa sim` on the
# paper's scenario (scenarios/paper.yaml), about 190 s simulated. The run
# folder is runs/sim-<date>-<time>/ (or the folder given as the first
# argument); its report.md is printed at the end. Extra arguments go to
# `palpa sim` (e.g. --duration 20).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
cd "$root"
args=()
if [[ $# -gt 0 && "$1" != -* ]]; then
  args+=(--out "$1")
  shift
fi
"$root/${PALPA_BUILD_DIR:-build}/palpa" sim "${args[@]}" "$@"
