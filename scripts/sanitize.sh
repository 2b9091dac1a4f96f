#!/usr/bin/env bash
# Sanitizer stage (CI): builds palpa with clang++ (Debian's clang-14),
# AddressSanitizer + UndefinedBehaviorSanitizer and libFuzzer instrumentation
# in build-asan/ (optimised, line tables only, no benchmarks), runs EVERY
# ctest test under the sanitizers (the fuzz.* replay tests included), then
# runs each libFuzzer harness (fuzz/) for PALPA_FUZZ_SECONDS, two at a time.
# Any sanitizer report fails the run (-fno-sanitize-recover=all); any crash,
# leak, timeout or out-of-memory of a fuzzer fails it too, and the input is
# kept in build-asan/fuzz-run/<harness>/artifacts/ to be added to
# fuzz/regressions/<harness>/.
#
#   scripts/sanitize.sh                build, all tests, fuzzing (CI)
#   scripts/sanitize.sh --fuzz-only    build only the fuzzers, fuzz (no tests)
#   scripts/sanitize.sh --merge-corpus add to fuzz/corpus/<harness>/ the inputs
#       of the last fuzzing run (build-asan/fuzz-run/) that reach new
#       features (libFuzzer -merge=1), to be committed: each CI run then
#       starts where the last one merged ended, so 30 s per harness go on
#       from there instead of rediscovering the same inputs
#
# Environment:
#   PALPA_ASAN_DIR      build folder (default: build-asan)
#   PALPA_FUZZ_SECONDS  seconds per fuzzer at most (default 30; 0 skips fuzzing)
#   PALPA_FUZZ_PLATEAU_SECONDS  a fuzzer that found no new input for this long
#                       is stopped before (default 8)
#   PALPA_FUZZ_PARALLEL fuzzers run at once (default 2: the CI machine has 2 cores)
#   CI=true             warnings become errors (as in scripts/setup.sh)
set -euo pipefail
mode="${1:-all}"
[[ "$mode" == all || "$mode" == --fuzz-only || "$mode" == --merge-corpus ]] ||
  { echo "usage: scripts/sanitize.sh [--fuzz-only|--merge-corpus]" >&2; exit 2; }
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
if [[ "$mode" == --merge-corpus ]]; then
  build="${PALPA_ASAN_DIR:-build-asan}"
  [[ -f "$build/fuzzers.txt" ]] || { echo "sanitize: no fuzzing run in $build (run scripts/sanitize.sh first)" >&2; exit 1; }
  mapfile -t fuzzers <"$build/fuzzers.txt"
  for name in "${fuzzers[@]}"; do
    run="$build/fuzz-run/$name/corpus"
    [[ -d "$run" ]] || continue
    before="$(find "fuzz/corpus/$name" -type f | wc -l)"
    "$build/fuzz/$name" -merge=1 -max_len=16384 "fuzz/corpus/$name" "$run" >"$build/fuzz-run/$name/merge.log" 2>&1 ||
      { echo "sanitize: merging $name failed, see $build/fuzz-run/$name/merge.log" >&2; exit 1; }
    echo "sanitize: $name: $before -> $(find "fuzz/corpus/$name" -type f | wc -l) corpus files"
  done
  exit 0
fi
PALPA_BUILD_DIR=build "$root/scripts/setup.sh" >/dev/null # packages (and the normal build)
build="${PALPA_ASAN_DIR:-build-asan}"
seconds="${PALPA_FUZZ_SECONDS:-30}"
plateau="${PALPA_FUZZ_PLATEAU_SECONDS:-8}"
parallel="${PALPA_FUZZ_PARALLEL:-2}"
werror=OFF
[[ "${CI:-}" == "true" ]] && werror=ON
cxx="$(command -v clang++-14 || command -v clang++ || true)"
[[ -n "$cxx" ]] || { echo "sanitize: clang++ not found (scripts/debian-packages.txt lists clang-14)" >&2; exit 1; }

t_start=$SECONDS
# -gline-tables-only: the sanitizers' stack traces need file:line only, and
# full debug info of the Eigen-heavy code doubles the build and link time.
cmake -S . -B "$build" -G Ninja -DCMAKE_CXX_COMPILER="$cxx" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O2 -gline-tables-only -DNDEBUG" \
  -DPALPA_SANITIZE=address,undefined -DPALPA_FUZZ=ON -DPALPA_BUILD_BENCH=OFF -DPALPA_WEB_TESTS=OFF \
  -DPALPA_WERROR="$werror" >/dev/null
if [[ "$mode" == --fuzz-only ]]; then
  cmake --build "$build" --parallel "$(nproc)" --target palpa_fuzzers
else
  cmake --build "$build" --parallel "$(nproc)"
fi
t_build=$((SECONDS - t_start))

# Left to the Release build: the long closed-loop runs (SessionRun.*, a 16 s
# run and the determinism check, 10 min under ASan; SessionModulus.*, a 14 s
# run with the modulus stage, whose code runs here in ModulusStage.*).
# The same session
# code runs here in the ten fault-injection sessions (FaultInjection.*), the
# threaded session and the CLI tests. The web console's tests (JavaScript,
# and a real-time browser test that an ASan build cannot pace) are also the
# Release build's; the console server's own tests run here.
# The three stations in network namespaces (ThreeStations.*, three processes
# paced in real time with the RF synthesis) are the Release build's too, and
# so are the `palpa sim --realtime --ros2` runs that a Fast DDS peer watches
# (SimRos2.*: they assert what arrives in real time; under ASan+UBSan the
# paced world's RF synthesis took 0.56-0.90 s per frame, 7-11 frames in 6 s,
# and the peer's wrench stream lagged the run, so its last half showed no
# oscillation while the run's own telemetry did). The ros2 observer's code
# runs here in the ros2 transport tests. So is the RF watchdog on a paced
# world station (RunDevices.AScannerFalling...: it needs elastograms younger
# than the 0.2 s watchdog while frames flow, which RF synthesised at 0.6-0.9 s
# per frame never gives); the watchdog's code runs here in ControlLoop.* and
# FaultInjection.RfDropout*. Likewise the paced `palpa sim --igtl` run that
# a 3D Slicer-like client watches (SimIgtl.*: 4 s paced, at least 3 B-mode
# and 3 strain images; a CI-like run got none, on a loaded machine) and the
# modulus stage on a paced world station (RunDevices.ModulusStage...: its
# pairs' force increments come from frames 0.6-0.9 s apart, and its maps
# were 5000 kPa everywhere); the OpenIGTLink server's code runs here in the
# igtl transport tests, the modulus stage's in ModulusStage.* and Modulus.*.
asan_exclude='^SessionRun\.|^SessionModulus\.|^ThreeStations\.|^SimRos2\.|^SimIgtl\.|^RunDevices\.AScannerFalling|^RunDevices\.ModulusStage'
t_start=$SECONDS
if [[ "$mode" == all ]]; then
  (
    cd "$build"
    ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
      ctest --output-on-failure --parallel "$(nproc)" -E "$asan_exclude" -LE fastdds
    # The tests whose independent peer is Fast DDS (Debian libfastrtps 2.9; label
    # fastdds, set by palpa_add_test for every test that links the peer):
    # its own participant teardown deletes a StatisticsWriterImpl (88 bytes)
    # through RTPSWriter's sized delete (56 bytes), all inside
    # libfastrtps.so.2.9 (DomainParticipantImpl::delete_contained_entities ->
    # ~StatelessWriter -> ~RTPSWriter). That one check is off for them; every
    # other check, leaks included, stays on. One at a time: each is a
    # real-time run (the product's SCHED_FIFO control thread against a peer's
    # 1 kHz threads), and two of them side by side under ASan on two cores
    # missed control periods (RunDevices.Ros2Arm... went to SafeStop
    # `overrun` beside another run in 2 of 2 runs, and passed alone, 2 of 2).
    ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:new_delete_type_mismatch=0 UBSAN_OPTIONS=print_stacktrace=1 \
      ctest --output-on-failure --parallel 1 -E "$asan_exclude" -L fastdds
  )
fi
t_tests=$((SECONDS - t_start))

# ------------------------------------------------------------------ fuzzing
# Each fuzzer works on a copy of its committed corpus (fuzz/corpus/<name>/)
# in build-asan/fuzz-run/<name>/corpus/, and also reads the committed
# regressions; neither committed folder is written.
fuzz_one() {
  local name="$1" run="$build/fuzz-run/$1"
  rm -rf "$run"
  mkdir -p "$run/corpus" "$run/artifacts"
  cp -R "fuzz/corpus/$name/." "$run/corpus/" 2>/dev/null || true
  local args=(-max_total_time="$seconds" -print_final_stats=1 -artifact_prefix="$run/artifacts/"
    -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=1024 -max_len=16384)
  [[ -f "fuzz/dict/$name.dict" ]] && args+=(-dict="fuzz/dict/$name.dict")
  local dirs=("$run/corpus")
  [[ -d "fuzz/regressions/$name" ]] && dirs+=("fuzz/regressions/$name")
  local rc=0
  UBSAN_OPTIONS=print_stacktrace=1 "$build/fuzz/$name" "${args[@]}" "${dirs[@]}" >"$run/log" 2>&1 &
  local pid=$! news=-1 still=0 now
  # Coverage saturates: a harness that found no new input (libFuzzer's "NEW"
  # lines) for `plateau` seconds is stopped early (SIGINT: it prints its
  # final statistics and exits 72, taken as a pass below; a crash found
  # before that is still its artifact).
  # In stop 22's fresh-clone run (session 12) three of the six found
  # nothing new after their first seconds (fuzz_igtl_message 0 new inputs in
  # 11.9 M executions, fuzz_rdt_record 0 in 23.3 M, fuzz_fault_spec 1 in
  # 1.4 M), while the console, MetaImage and scenario harnesses still found
  # some in their last seconds.
  while kill -0 "$pid" 2>/dev/null; do
    sleep 1
    now="$(grep -cE '^#[0-9]+[[:space:]]+NEW ' "$run/log" || true)"
    # (counted from the end of the corpus's first pass, libFuzzer's "INITED")
    if [[ "$now" == "$news" ]] && grep -q 'INITED' "$run/log"; then
      still=$((still + 1))
    else
      still=0 news="$now"
    fi
    if ((still >= plateau)); then
      touch "$run/plateau"
      kill -INT "$pid" 2>/dev/null || true
      break
    fi
  done
  wait "$pid" || rc=$?
  echo "$rc" >"$run/rc"
}

t_start=$SECONDS
failed=()
if ((seconds > 0)); then
  mapfile -t fuzzers <"$build/fuzzers.txt"
  echo "sanitize: fuzzing ${#fuzzers[@]} harness(es) for ${seconds} s each, ${parallel} at a time"
  running=0
  for name in "${fuzzers[@]}"; do
    if ((running >= parallel)); then
      wait -n
      running=$((running - 1))
    fi
    fuzz_one "$name" &
    running=$((running + 1))
  done
  wait
  printf '%-18s %12s %9s %8s %8s %8s  %s\n' harness executions exec/s cov ft corpus result
  for name in "${fuzzers[@]}"; do
    run="$build/fuzz-run/$name"
    rc="$(cat "$run/rc" 2>/dev/null || echo 1)"
    # libFuzzer's last status line: "#N DONE cov: C ft: F corp: U/SIZE ..."
    last="$(grep -E '^#[0-9]+' "$run/log" | tail -1 || true)"
    execs="$(sed -n 's/^stat::number_of_executed_units: *//p' "$run/log" | tail -1)"
    rate="$(sed -n 's/^stat::average_exec_per_sec: *//p' "$run/log" | tail -1)"
    cov="$(sed -nE 's/.* cov: ([0-9]+).*/\1/p' <<<"$last")"
    ft="$(sed -nE 's/.* ft: ([0-9]+).*/\1/p' <<<"$last")"
    corpus="$(find "$run/corpus" -type f | wc -l)"
    result=ok
    # 72: libFuzzer's exit code when interrupted (-interrupted_exitcode), here
    # only by the plateau stop above.
    if [[ -f "$run/plateau" && "$rc" == 72 ]]; then
      rc=0
      result="ok (no new input for ${plateau} s: stopped)"
    fi
    if [[ "$rc" != 0 ]] || compgen -G "$run/artifacts/*" >/dev/null; then
      result="FAILED (exit $rc)"
      failed+=("$name")
    fi
    printf '%-18s %12s %9s %8s %8s %8s  %s\n' "$name" "${execs:-?}" "${rate:-?}" "${cov:-?}" "${ft:-?}" \
      "$corpus" "$result"
  done
  for name in "${failed[@]}"; do
    run="$build/fuzz-run/$name"
    echo >&2
    echo "sanitize: fuzzer $name FAILED; its log ($run/log) ends with:" >&2
    grep -vE '^#[0-9]+|^INFO:|^stat::' "$run/log" | tail -40 >&2
    for a in "$run"/artifacts/*; do
      [[ -e "$a" ]] || continue
      echo "sanitize: the failing input is kept at $a" >&2
      echo "  reproduce: $build/fuzz/$name $a" >&2
      echo "  fix the bug, then add the input as a regression test (fuzz.$name replays it):" >&2
      echo "    cp $a fuzz/regressions/$name/ && git add fuzz/regressions/$name/" >&2
    done
  done
fi
t_fuzz=$((SECONDS - t_start))
echo "sanitize: build ${t_build} s, tests ${t_tests} s, fuzzing ${t_fuzz} s"
((${#failed[@]} == 0)) || { echo "sanitize: ${#failed[@]} fuzzer(s) failed: ${failed[*]}" >&2; exit 1; }
