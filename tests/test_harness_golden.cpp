// Golden state hashes: short runs whose final state hash is pinned in
// tests/golden/state_hashes.txt. A change of any bit of the engine state
// (arithmetic, RNG use, order of operations) fails this test; a golden value
// may only change in a commit that says why. Hashes depend on the
// instruction-set level the build targets (MAORL_ISA), so every row names
// its level and a build checks the rows of its own; see docs/architecture.md.
#include <gtest/gtest.h>

#include <cinttypes>
#include <cstdio>
#include <memory>
#include <ostream>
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

// One test per pinned row of this build's level, so the rows run in parallel
// and each stays well inside the per-test time limit under the sanitizers
// (the gradalign rows take minutes there).
std::vector<Golden> goldens_for_this_build() {
  std::vector<Golden> goldens;
  for (const Golden& g : read_goldens()) {
    if (g.isa == build_isa_name()) goldens.push_back(g);
  }
  return goldens;
}

// gtest names each case by this (not by the row's bytes, which hold addresses).
void PrintTo(const Golden& g, std::ostream* os) { *os << g.isa << " " << g.env << " " << g.agent << " seed " << g.seed; }

class GoldenRow : public ::testing::TestWithParam<Golden> {};

TEST_P(GoldenRow, StateHashMatchesPinnedValue) {
  const Golden& g = GetParam();
  auto engine = testing::make_engine(testing::make_config(g.env.c_str(), g.agent.c_str(), g.seed, g.episodes));
  while (!engine_finished(*engine)) engine_step(*engine, nullptr);
  const uint64_t hash = engine_state_hash(*engine);
  char actual[32];
  std::snprintf(actual, sizeof(actual), "0x%016" PRIx64, hash);
  EXPECT_EQ(hash, g.hash) << g.env << " " << g.agent << " seed " << g.seed << " episodes " << g.episodes
                          << ": actual " << actual;
}

INSTANTIATE_TEST_SUITE_P(Pinned, GoldenRow, ::testing::ValuesIn(goldens_for_this_build()),
                         [](const ::testing::TestParamInfo<Golden>& row) {
                           return row.param.env + "_" + row.param.agent + "_seed" + std::to_string(row.param.seed);
                         });
// A build level without pinned rows instantiates nothing; that is reported
// by FileHoldsRowsForBothPinnedLevels, not as an error here.
GTEST_ALLOW_UNINSTANTIATED_PARAMETERIZED_TEST(GoldenRow);

TEST(Golden, ThisBuildsLevelHasPinnedRows) {
  if (goldens_for_this_build().empty()) GTEST_SKIP() << "no golden hashes are pinned for " << build_isa_name();
  EXPECT_GE(goldens_for_this_build().size(), 10u);
}

// A snapshot written before the cql and bcq keys existed (main at d1c73be,
// tests/golden/legacy/README.md) must still be read and resumed to the state
// hash the old binary printed: keys added later stay out of the config hash
// at their defaults (ConfigHashRule::UnlessDefault, docs/decisions.md D69).
TEST(Golden, SnapshotsFromBeforeTheNewestKeysResumeToTheSameHash) {
  const std::string path = std::string(MAORL_SOURCE_DIR) + "/tests/golden/legacy/d1c73be-v4-v1-online-step600.snap";
  RunConfig config;
  const Status read = snapshot_read_config(path.c_str(), &config);
  ASSERT_TRUE(read.is_ok()) << read.message();
  EXPECT_STREQ(config.run.agent, "online");
  EXPECT_EQ(config.dqn.replay_capacity, 500);
  if (std::string(build_isa_name()) != "x86-64-v4") {
    GTEST_SKIP() << "the fixture's state hash is pinned for x86-64-v4, this build is " << build_isa_name();
  }
  std::unique_ptr<Engine> engine(new Engine());
  ASSERT_TRUE(engine_init(config, false, engine.get()).is_ok());
  const Status restored = engine_restore_snapshot(*engine, path.c_str());
  ASSERT_TRUE(restored.is_ok()) << restored.message();
  EXPECT_EQ(engine->run.global_step[0], 600);
  while (!engine_finished(*engine)) engine_step(*engine, nullptr);
  EXPECT_EQ(engine_state_hash(*engine), 0x6a1331c2693fe5b2ull);
}

// The identity rule itself: a key added later counts only away from its
// default, and an original key always counts.
TEST(Golden, KeysAddedLaterEnterTheConfigHashOnlyAwayFromTheirDefault) {
  const RunConfig base = testing::make_config("v1", "online", 0, 3);
  RunConfig alpha = base;
  alpha.cql.alpha = 2.0;
  EXPECT_NE(run_config_hash(alpha), run_config_hash(base));
  RunConfig back = alpha;
  back.cql.alpha = RunConfig().cql.alpha;
  EXPECT_EQ(run_config_hash(back), run_config_hash(base));
  RunConfig bcq = base;
  bcq.bcq.threshold = 0.5;
  EXPECT_NE(run_config_hash(bcq), run_config_hash(base));
  RunConfig seed = base;
  seed.run.seed = 1;
  EXPECT_NE(run_config_hash(seed), run_config_hash(base));
  RunConfig path = base;
  std::snprintf(path.dataset.path, sizeof(path.dataset.path), "%s", "/somewhere/else.csv");
  EXPECT_EQ(run_config_hash(path), run_config_hash(base));
}

}  // namespace
}  // namespace maorl
