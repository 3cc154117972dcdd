#!/usr/bin/env bash
# Builds the libFuzzer targets (tests/fuzz/) with clang, ASan and UBSan in
# ./build-fuzz and runs each for a fixed time, one after another.
#
#   scripts/fuzz.sh [seconds_per_target] [target ...]
#     seconds_per_target  default 600 (the issue-8 bar: 10 minutes each)
#     target              fuzz_snapshot fuzz_config fuzz_layout fuzz_dataset_csv
#                         fuzz_minari (default: all five)
#   MAORL_FUZZ_WORK=/tmp/maorl_fuzz   working corpus, logs and crash artifacts
#   MAORL_FUZZ_UPDATE_CORPUS=1        replace tests/corpus/<target>/ with the
#                                     minimised (-merge=1) corpus afterwards
#
# Each run starts from tests/corpus/<target>/ (the corpus the CI replays in
# tests/test_harness_corpus.cpp) plus what earlier runs found. The last
# libFuzzer lines (executions, cov, ft) go to $MAORL_FUZZ_WORK/summary.txt.
# Exits non-zero if any target found a crash, a hang or a sanitizer report.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-600}"
shift || true
targets=("$@")
if [ "${#targets[@]}" -eq 0 ]; then targets=(fuzz_snapshot fuzz_config fuzz_layout fuzz_dataset_csv fuzz_minari); fi
build=build-fuzz
work="${MAORL_FUZZ_WORK:-/tmp/maorl_fuzz}"
root="$(pwd)"

command -v clang++ >/dev/null || { echo "fuzz.sh: clang++ not found (apt-get install -y clang libclang-rt-14-dev)" >&2; exit 1; }
CC=clang CXX=clang++ cmake -S . -B "$build" -G Ninja -DMAORL_FUZZ=ON -DMAORL_SANITIZE=ON \
  -DMAORL_BUILD_BENCHMARKS=OFF -DMAORL_PYTHON=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build "$build" --target fuzz -j2

max_len_for() {
  case "$1" in
    fuzz_snapshot) echo 16384 ;;  # the online-agent seed snapshots are 8.7 kB
    fuzz_minari) echo 16384 ;;    # the smallest exports are 5-9 kB
    *) echo 8192 ;;
  esac
}

mkdir -p "$work"
failed=0
# libhdf5 leaks on some damaged files inside the library, on its error paths
# (tests/fuzz/lsan_hdf5.supp); every other leak still stops the fuzzer.
export LSAN_OPTIONS="${LSAN_OPTIONS:-suppressions=$root/tests/fuzz/lsan_hdf5.supp}"
for target in "${targets[@]}"; do
  dir="$work/$target"
  mkdir -p "$dir/corpus" "$dir/artifacts"
  cp -n "$root/tests/corpus/$target/"* "$dir/corpus/" 2>/dev/null || true
  echo "== $target: ${seconds}s, log $dir/fuzz-0.log"
  status=0
  # -jobs=1 runs one worker process whose output goes to fuzz-0.log.
  (cd "$dir" && "$root/$build/tests/fuzz/$target" corpus -jobs=1 -workers=1 -max_total_time="$seconds" \
     -max_len="$(max_len_for "$target")" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
     -artifact_prefix="$dir/artifacts/" >"$dir/driver.log" 2>&1) || status=$?
  final="$(grep -E '^#[0-9]+' "$dir/fuzz-0.log" | tail -1 || true)"
  runs="$(grep -E 'stat::number_of_executed_units' "$dir/fuzz-0.log" | tail -1 | awk '{print $2}' || true)"
  crashes="$(ls "$dir/artifacts" | wc -l)"
  echo "$target seconds=$seconds status=$status executions=${runs:-?} artifacts=$crashes last: $final" | tee -a "$work/summary.txt"
  if [ "$status" -ne 0 ] || [ "$crashes" -ne 0 ]; then failed=1; fi

  # Minimise what was found into a fresh directory.
  rm -rf "$dir/min" && mkdir -p "$dir/min"
  "$root/$build/tests/fuzz/$target" -merge=1 -max_len="$(max_len_for "$target")" "$dir/min" "$dir/corpus" \
    >"$dir/merge.log" 2>&1 || true
  echo "$target minimised corpus: $(ls "$dir/min" | wc -l) files, $(du -sk "$dir/min" | cut -f1) kB"
  if [ "${MAORL_FUZZ_UPDATE_CORPUS:-0}" = "1" ]; then
    rm -rf "$root/tests/corpus/$target" && mkdir -p "$root/tests/corpus/$target"
    cp "$dir/min/"* "$root/tests/corpus/$target/"
  fi
done
exit "$failed"
