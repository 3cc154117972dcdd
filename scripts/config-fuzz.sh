#!/usr/bin/env bash
# The long configuration-space fuzz campaign (issue 16, docs/reliability.md
# "Config-space fuzzing"): every key's edge values for all five agents, plus
# random pairs and random full configurations, each a `maorl` child process.
# The ctest entry ConfigFuzz.EveryConfigurationRunsOrIsRefusedWithOneLine is
# the same fuzzer with fewer cases.
#
#   scripts/config-fuzz.sh [seed]      default seed 16
#   MAORL_CONFIG_FUZZ_PAIRS=N MAORL_CONFIG_FUZZ_RANDOM=N MAORL_CONFIG_FUZZ_JOBS=J
#                                      override the case counts (600, 300) and jobs (2)
set -euo pipefail
cd "$(dirname "$0")/.."
seed="${1:-16}"
cmake --build build --target maorl test_harness_configfuzz -j2 >/dev/null
MAORL_CONFIG_FUZZ_MODE=campaign MAORL_CONFIG_FUZZ_SEED="$seed" \
  build/tests/test_harness_configfuzz --gtest_filter='ConfigFuzz.EveryConfigurationRunsOrIsRefusedWithOneLine'
