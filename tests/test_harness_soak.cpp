// Determinism soak (docs/decisions.md D37, D39, issue 8): across agents, snapshot the running
// engine at many pseudo-random steps, restore each snapshot into a fresh
// engine, advance both by the same number of steps and require identical
// state hashes every time. The original keeps running, so the cuts land
// mid-episode, right after target syncs, after OOD inserts, and so on.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <ostream>
#include <string>

#include "harness_test_util.h"

namespace maorl {
namespace {

struct SoakCase {
  const char* name;
  const char* agent;
  const char* set_table;
  const char* set_key;
  const char* set_value;
  int cuts;
};

int soak(const SoakCase& c, const std::string& dir) {
  RunConfig config = testing::make_config("v0", c.agent, 21, 1000);
  config.sngp.epochs = 10;  // the model's quality is not under test here, its state is
  if (c.set_table != nullptr) {
    RunConfigBindings b;
    bind_run_config(&config, &b);
    MAORL_ASSERT(config_set_from_string(b.items, b.count, c.set_table, c.set_key, c.set_value).is_ok());
  }
  auto engine = testing::make_engine(config);
  Rng rng = Rng::from_seed(2024);
  int checked = 0;
  for (int cut = 0; cut < c.cuts; ++cut) {
    const int64_t advance = 1 + (int64_t)rng.uniform_u64(400);
    for (int64_t i = 0; i < advance && !engine_finished(*engine); ++i) engine_step(*engine, nullptr);
    if (engine_finished(*engine)) break;  // a cut after the end would check nothing
    const std::string path = dir + "/" + c.name + ".snap";
    EXPECT_TRUE(engine_write_snapshot(*engine, path.c_str()).is_ok());
    RunConfig restored_config;
    EXPECT_TRUE(snapshot_read_config(path.c_str(), &restored_config).is_ok());
    std::unique_ptr<Engine> twin(new Engine());
    EXPECT_TRUE(engine_init(restored_config, false, twin.get()).is_ok());
    const Status status = engine_restore_snapshot(*twin, path.c_str());
    EXPECT_TRUE(status.is_ok()) << status.message();
    EXPECT_EQ(engine_state_hash(*twin), engine_state_hash(*engine));
    const int64_t window = 1 + (int64_t)rng.uniform_u64(150);
    for (int64_t i = 0; i < window; ++i) {
      engine_step(*engine, nullptr);
      engine_step(*twin, nullptr);
    }
    EXPECT_EQ(engine_state_hash(*twin), engine_state_hash(*engine))
        << c.name << ": diverged within " << window << " steps of the cut at step " << engine->run.global_step[0] - window;
    ++checked;
  }
  return checked;
}

// One test per agent case, so that CTest runs them side by side (the soak
// is the longest test under the sanitizers): 105 cuts in all.
const SoakCase kSoakCases[] = {
    {"online", "online", nullptr, nullptr, nullptr, 25},
    {"offline", "offline", nullptr, nullptr, nullptr, 25},
    {"nsa_true", "nsa", nullptr, nullptr, nullptr, 20},
    {"gradalign_true", "gradalign", "align", "rollout_mdp", "true", 15},
    {"gradalign_learned", "gradalign", nullptr, nullptr, nullptr, 10},
    {"mborl", "mborl", nullptr, nullptr, nullptr, 10},
};

// gtest names and prints each case by its name (the struct's bytes hold addresses).
void PrintTo(const SoakCase& c, std::ostream* os) { *os << c.name; }

class Soak : public ::testing::TestWithParam<SoakCase> {};

TEST_P(Soak, SnapshotResumeIsBitExactAtManyRandomStepsAcrossAgents) {
  const SoakCase& c = GetParam();
  const std::string dir = testing::temp_dir("soak");
  const auto start = std::chrono::steady_clock::now();
  const int checked = soak(c, dir);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("soak %s: %d snapshot/resume cuts checked in %.1f s\n", c.name, checked, seconds);
  // Every cut lands inside the run (1,000 episodes are far more than the cuts need).
  EXPECT_EQ(checked, c.cuts);
  const std::string command = "rm -rf " + dir;
  EXPECT_EQ(std::system(command.c_str()), 0);
}

INSTANTIATE_TEST_SUITE_P(Agents, Soak, ::testing::ValuesIn(kSoakCases),
                         [](const ::testing::TestParamInfo<SoakCase>& row) { return std::string(row.param.name); });

}  // namespace
}  // namespace maorl
