#!/usr/bin/env bash
# ThreadSanitizer stage (CI): builds ONLY the runtime's multi-threaded tests
# (palpa_threads_tests: runtime::StageWorker, and a 1.5 s closed-loop session
# with its two imaging worker threads) with g++ -fsanitize=thread in
# build-tsan/ (RelWithDebInfo, no benchmarks) and runs them. The first race,
# lock-order inversion or other report fails the run (halt_on_error=1).
#
# Environment:
#   PALPA_TSAN_DIR  build folder (default: build-tsan)
#   CI=true         warnings become errors (as in scripts/setup.sh)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
PALPA_BUILD_DIR=build "$root/scripts/setup.sh" >/dev/null # packages (and the normal build)
build="${PALPA_TSAN_DIR:-build-tsan}"
werror=OFF
[[ "${CI:-}" == "true" ]] && werror=ON
targets=(palpa_threads_tests)
# The OpenIGTLink scanner and server (receiver and sender threads against
# libOpenIGTLink peers on loopback), when that backend is in the tree.
igtl_tests=(test_igtl_scanner test_igtl_server)
[[ -d src/palpa/transport/igtl ]] && targets+=("${igtl_tests[@]}")

t_start=$SECONDS
cmake -S . -B "$build" -G Ninja -DCMAKE_CXX_COMPILER=g++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DPALPA_SANITIZE=thread -DPALPA_BUILD_BENCH=OFF -DPALPA_WERROR="$werror" >/dev/null
cmake --build "$build" --parallel "$(nproc)" --target "${targets[@]}"
t_build=$((SECONDS - t_start))

# The test binary is run directly (all its tests, one process): ctest here
# would also list the tests of the targets this stage does not build.
t_start=$SECONDS
TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1${TSAN_OPTIONS:+:$TSAN_OPTIONS}" \
  "$build/tests/runtime/palpa_threads_tests" --gtest_brief=1
if [[ -d src/palpa/transport/igtl ]]; then
  for t in "${igtl_tests[@]}"; do
    TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1${TSAN_OPTIONS:+:$TSAN_OPTIONS}" \
      "$build/tests/transport/igtl/$t" --gtest_brief=1
  done
fi
t_tests=$((SECONDS - t_start))
echo "tsan: build ${t_build} s, tests ${t_tests} s"
