#!/usr/bin/env bash
# Injects each fault of the README's table into a short paper scenario
# (palpation from 0 s, teleoperation from 3 s, haptic feedback from 5 s) and
# prints, from each run's report.md, the supervisor's reaction, its delay in
# control ticks after the fault's start, and the peak true contact force.
#   scripts/fault-table.sh [BUILD_DIR]   (default build/)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
palpa="${1:-$root/build}/palpa"
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
base=(--scenario "$root/scenarios/paper.yaml" --no-figures
  --set operator.teleoperation_button_s=3.0
  --set 'operator.handler_segments=[{start_s: 3.5, end_s: 4.5, translation_m: [0.002, 0, 0], rotation_tu_rad: [0, 0, 0]}]'
  --set operator.haptic_button_s=5.0 --set operator.haptic_path.start_s=5.8
  --set operator.haptic_path.repetitions=1 --set 'snapshots=[]')
# name  duration  reset  fault
runs=(
  "force_spike 5 4.0 force_spike:2.8:0.02:30"
  "force_nan 5 4.0 force_nan:2.8:0.02"
  "force_dropout 5 4.0 force_dropout:2.8:0.05"
  "force_bias_drift 12 11.0 force_bias_drift:2.8:8:2"
  "robot_lag 5 4.0 robot_lag:2.8:0.5:0.02"
  "control_stall 5 4.0 control_stall:2.8:0.05:0.05"
  "haptic_dropout 6 5.0 haptic_dropout:4.0:0.3"
  "haptic_delay 6 5.0 haptic_delay:4.0:0.3:0.15"
  "rf_dropout 8 7.5 rf_dropout:6.5:0.3"
  "rf_corrupt 8 7.5 rf_corrupt:6.5:0.3"
)
for r in "${runs[@]}"; do
  read -r name dur reset fault <<<"$r"
  "$palpa" sim "${base[@]}" --set "session.duration_s=$dur" --set "operator.resets_s=[$reset]" \
    --fault "$fault" --out "$out/$name" >/dev/null
  grep -h '^- injected' "$out/$name/report.md" | sed 's/^- //'
done
