// Golden state hashes: short runs whose final state hash is pinned in
// tests/golden/state_hashes.txt. A change of any bit of the engine state
// (arithmetic, RNG use, order of operations) fails this test; a golden value
// may only change in a commit that says why. Hashes depend on the
// instruction-set level the build targets (MAORL_ISA), so every row names
// its level and a build checks the rows of its own; see docs/architecture.md.
#include <gtest/gtest.h>

#include <cinttypes>
#include <cstdio>
#include <string>
#include <vector>

#include "core/determinism.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

struct Golden {
  std::string isa, env, agent;
  int64_t seed;
  int32_t episodes;
  uint64_t hash;
};

std::vector<Golden> read_goldens() {
  std::vector<Golden> goldens;
  const std::string path = std::string(MAORL_SOURCE_DIR) + "/tests/golden/state_hashes.txt";
  FILE* f = std::fopen(path.c_str(), "r");
  if (f == nullptr) return goldens;
  char line[512];
  while (std::fgets(line, sizeof(line), f) != nullptr) {
    if (line[0] == '#' || line[0] == '\n') continue;
    char isa[64], env[128], agent[64];
    long long seed;
    int episodes;
    unsigned long long hash;
    if (std::sscanf(line, "%63s %127s %63s %lld %d %llx", isa, env, agent, &seed, &episodes, &hash) == 6) {
      goldens.push_back(Golden{isa, env, agent, seed, episodes, hash});
    }
  }
  std::fclose(f);
  return goldens;
}

TEST(Golden, FileHoldsRowsForBothPinnedLevels) {
  const std::vector<Golden> goldens = read_goldens();
  ASSERT_GE(goldens.size(), 8u) << "tests/golden/state_hashes.txt missing or incomplete";
  for (const char* isa : {"x86-64-v3", "x86-64-v4"}) {
    int rows = 0;
    for (const Golden& g : goldens) rows += g.isa == isa ? 1 : 0;
    EXPECT_GE(rows, 4) << isa;
  }
}

TEST(Golden, StateHashesMatchPinnedValues) {
  std::vector<Golden> goldens;
  for (const Golden& g : read_goldens()) {
    if (g.isa == build_isa_name()) goldens.push_back(g);
  }
  if (goldens.empty()) GTEST_SKIP() << "no golden hashes are pinned for " << build_isa_name();
  for (const Golden& g : goldens) {
    auto engine = testing::make_engine(testing::make_config(g.env.c_str(), g.agent.c_str(), g.seed, g.episodes));
    while (!engine_finished(*engine)) engine_step(*engine, nullptr);
    const uint64_t hash = engine_state_hash(*engine);
    char actual[32];
    std::snprintf(actual, sizeof(actual), "0x%016" PRIx64, hash);
    EXPECT_EQ(hash, g.hash) << g.env << " " << g.agent << " seed " << g.seed << " episodes " << g.episodes
                            << ": actual " << actual;
  }
}

}  // namespace
}  // namespace maorl
