#!/usr/bin/env bash
# Builds ./build-asan with AddressSanitizer + UndefinedBehaviorSanitizer
# (-DMAORL_SANITIZE=ON, the default compiler) and runs the whole test suite
# there. Extra arguments go to ctest, e.g. `scripts/sanitize.sh -R harness`.
#
# Release optimisation is kept so the golden state hashes (pinned for the
# Release flags) still apply; the sanitizers do not change floating-point
# results. The heap counter (alloc/heap_counter) is disabled under ASan, so
# the zero-allocation tests skip there; they run in the normal build.
set -euo pipefail
cd "$(dirname "$0")/.."
jobs="${MAORL_JOBS:-2}"
# gcc 12 with -fsanitize=address at -O3 reports a false "null destination
# pointer" -Wformat-truncation in env/dataset.cpp (format_float_exact); the
# sanitizer instrumentation confuses its range analysis. It stays a warning
# here; the normal build keeps it an error. The Python module is not built:
# an ASan-instrumented extension cannot be imported by an uninstrumented
# python3 (the ASan runtime must come first).
cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=Release -DMAORL_SANITIZE=ON -DMAORL_BUILD_BENCHMARKS=OFF -DMAORL_PYTHON=OFF \
  -DCMAKE_CXX_FLAGS="-Wno-error=format-truncation" >/dev/null
# MAORL_SANITIZE_TARGETS="maorl test_core_config ..." builds only those
# programs (the CI's subset, .ci/run); a test whose program is not built is
# then not registered, so the ctest selection must stay within them.
if [ -n "${MAORL_SANITIZE_TARGETS:-}" ]; then
  # shellcheck disable=SC2086 # the list is split into targets on purpose
  cmake --build build-asan -j"$jobs" --target $MAORL_SANITIZE_TARGETS
else
  cmake --build build-asan -j"$jobs"
fi
# Any report fails the test that produced it.
export ASAN_OPTIONS="${ASAN_OPTIONS:-abort_on_error=1:detect_leaks=1:check_initialization_order=1}"
# libhdf5 leaks on some damaged files inside the library (tests/fuzz/lsan_hdf5.supp).
export LSAN_OPTIONS="${LSAN_OPTIONS:-suppressions=$(pwd)/tests/fuzz/lsan_hdf5.supp}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
start="$(date +%s)"
status=0
ctest --test-dir build-asan --output-on-failure -j"$jobs" "$@" || status=$?
echo "sanitize.sh: ctest under ASan+UBSan took $(( $(date +%s) - start )) s (exit $status)"
exit "$status"
