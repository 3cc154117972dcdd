#!/usr/bin/env bash
# Alternates Google Benchmark binaries (say, the build before a change and
# the build after it) for ROUNDS rounds and prints, per benchmark and binary,
# the minimum and the median CPU time over all repetitions of all rounds.
# This machine is noisy (docs/performance.md, "How stable these are"):
# alternating binaries spreads the noise over both, and the minimum is the
# steadier figure for telling two versions of deterministic code apart.
#   usage: scripts/bench-ab.sh FILTER ROUNDS BINARY [BINARY ...]
#   e.g.   scripts/bench-ab.sh 'Train|Mlp' 5 /tmp/bench_before build/tests/bench_models_dqn
set -euo pipefail
if [[ $# -lt 3 ]]; then
  echo "usage: scripts/bench-ab.sh FILTER ROUNDS BINARY [BINARY ...]" >&2
  exit 2
fi
filter="$1"
rounds="$2"
shift 2
for binary in "$@"; do
  [[ -x "$binary" ]] || { echo "bench-ab.sh: $binary is not an executable" >&2; exit 2; }
done
samples="$(mktemp)"
trap 'rm -f "$samples"' EXIT
for ((round = 1; round <= rounds; ++round)); do
  for binary in "$@"; do
    "$binary" --benchmark_filter="$filter" --benchmark_repetitions=7 --benchmark_min_time=0.1 \
      --benchmark_enable_random_interleaving=true --benchmark_format=csv 2>/dev/null |
      awk -F, -v who="$binary" '/^"BM_/ && !/_(mean|median|stddev|cv)"/ {gsub("\"", "", $1); print who, $1, $4, $5}' \
        >>"$samples"
  done
done
python3 - "$samples" <<'PY'
import collections, statistics, sys
times = collections.defaultdict(list)
units = {}
for line in open(sys.argv[1]):
    binary, name, cpu, unit = line.split()
    times[(name, binary)].append(float(cpu))
    units[name] = unit
for (name, binary), values in sorted(times.items()):
    print(f"{name:26s} {binary:40s} min {min(values):10.1f}  median {statistics.median(values):10.1f} {units[name]}  n={len(values)}")
PY
