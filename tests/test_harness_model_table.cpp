// The frozen learned model as a table (docs/performance.md, "The learned
// model as a table"): every entry is the live query's result bit for bit, a
// run on the table ends where a run forced onto the live path ends, a
// restored engine rebuilds the same table and continues bit-exactly, and the
// whole-run profiler (maorl run --profile) leaves the state hash alone.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <ostream>
#include <string>
#include <vector>

#include "alloc/heap_counter/heap_counter.h"
#include "heap_check.h"
#include "harness/agents/agents_maorl.h"
#include "harness/cli/cmd_run.h"
#include "harness/agents/learned_model.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

RunConfig table_config(const char* env, const char* agent, int32_t episodes) {
  RunConfig config = testing::make_config(env, agent, 2, episodes);
  config.sngp.epochs = 30;  // enough for HALT and non-HALT entries on both layouts
  return config;
}

bool same_bits(const ModelStep& a, const ModelStep& b) {
  return std::memcmp(a.next_state, b.next_state, sizeof(a.next_state)) == 0 &&
         std::memcmp(&a.reward, &b.reward, sizeof(a.reward)) == 0 && a.halt == b.halt && a.terminal == b.terminal &&
         a.reason == b.reason && std::memcmp(&a.normalised_variance, &b.normalised_variance, sizeof(double)) == 0;
}

struct TableCase {
  const char* env;
  const char* agent;
};

void PrintTo(const TableCase& c, std::ostream* os) { *os << c.env << " " << c.agent; }

class ModelTable : public ::testing::TestWithParam<TableCase> {};

// All 21 x 21 x 4 x 3 lattice inputs (and the -0.0 twins of x = 0 and
// y = 0, which snapping produces and a HALT passes through), against the
// live path, bit for bit.
TEST_P(ModelTable, EveryEntryEqualsTheLiveQuery) {
  auto engine = testing::make_engine(table_config(GetParam().env, GetParam().agent, 1));
  LearnedModel& model = *maorl_learned_model(*engine);
  ASSERT_TRUE(model.table_ready);
  int halts = 0, moves = 0, terminals = 0, canonical = 0;
  for (int32_t i = 0; i < kModelTableEntries; ++i) {
    float state[3];
    int32_t action = -1;
    learned_model_table_input(i, state, &action);
    ASSERT_EQ(learned_model_table_index(state, action), i);
    const ModelStep live = learned_model_step_live(model, state, action);
    ASSERT_TRUE(same_bits(model.table[i], live)) << "entry " << i << " state (" << state[0] << ", " << state[1] << ", "
                                                 << state[2] << ") action " << action;
    ASSERT_TRUE(same_bits(learned_model_step(model, state, action), live)) << "entry " << i;
    const bool negative_zero = (state[0] == 0.0f && std::signbit(state[0])) || (state[1] == 0.0f && std::signbit(state[1]));
    canonical += negative_zero ? 0 : 1;
    halts += live.halt ? 1 : 0;
    terminals += live.terminal && !live.halt ? 1 : 0;
    moves += !live.terminal ? 1 : 0;
  }
  EXPECT_EQ(canonical, kGridSize * kGridSize * kNumDirections * kNumActions);
  EXPECT_GT(halts, 0);
  EXPECT_GT(moves, 0);
  if (std::strcmp(GetParam().agent, "mborl") == 0) {
    EXPECT_TRUE(model.has_reward_model);
  }
  (void)terminals;
  // Off the lattice (not an integer, or outside the grid) there is no entry.
  const float off[][3] = {{0.5f, 0.0f, 0.0f}, {11.0f, 0.0f, 0.0f}, {0.0f, 0.0f, 3.0f}, {0.0f, 0.0f, -0.0f}};
  for (const auto& s : off) EXPECT_EQ(learned_model_table_index(s, 0), -1);
}

// The same run on the table and forced onto the live path: identical
// metrics hashes at every episode end and the same final state hash.
TEST_P(ModelTable, RunOnTheTableEqualsRunOnTheLivePath) {
  const RunConfig config = table_config(GetParam().env, GetParam().agent, 4);
  auto table = testing::make_engine(config);
  auto live = testing::make_engine(config);
  maorl_learned_model(*live)->table_enabled = false;
  EpisodeMetrics m{};
  std::vector<uint64_t> a, b;
  while (!engine_finished(*table)) {
    if (engine_step(*table, &m)) a.push_back(m.state_hash);
  }
  while (!engine_finished(*live)) {
    if (engine_step(*live, &m)) b.push_back(m.state_hash);
  }
  EXPECT_EQ(a, b);
  EXPECT_EQ(engine_state_hash(*table), engine_state_hash(*live));
  const LearnedModel& t = *maorl_learned_model(*table);
  const LearnedModel& l = *maorl_learned_model(*live);
  EXPECT_GT(t.table_hits, 0);
  EXPECT_EQ(t.live_queries, 0) << "with snap_to_lattice every rollout state is a lattice state";
  EXPECT_EQ(l.table_hits, 0);
  EXPECT_GT(l.live_queries, 0);
}

INSTANTIATE_TEST_SUITE_P(Agents, ModelTable,
                         ::testing::Values(TableCase{"v0", "gradalign"}, TableCase{"v1", "gradalign"},
                                           TableCase{"v0", "mborl"}, TableCase{"v1", "mborl"}),
                         [](const ::testing::TestParamInfo<TableCase>& param_info) {
                           return std::string(param_info.param.env) + "_" + param_info.param.agent;
                         });

// A restored engine rebuilds the table from the restored SNGP state (the
// table is not in the snapshot) and continues bit-exactly, on the table.
TEST(ModelTableResume, RestoreRebuildsTheTableAndContinuesBitExactly) {
  const RunConfig config = table_config("v0", "gradalign", 3);
  auto reference = testing::make_engine(config);
  EpisodeMetrics m{};
  const int64_t cut = 700;
  while ((int64_t)reference->run.global_step[0] < cut) engine_step(*reference, &m);
  const std::string path = testing::temp_dir("table") + "/cut.snap";
  ASSERT_TRUE(engine_write_snapshot(*reference, path.c_str()).is_ok());
  std::vector<uint64_t> expected;
  while (!engine_finished(*reference)) {
    if (engine_step(*reference, &m)) expected.push_back(m.state_hash);
  }
  expected.push_back(engine_state_hash(*reference));

  RunConfig restored_config;
  ASSERT_TRUE(snapshot_read_config(path.c_str(), &restored_config).is_ok());
  std::unique_ptr<Engine> resumed(new Engine());
  ASSERT_TRUE(engine_init(restored_config, false, resumed.get()).is_ok());
  EXPECT_FALSE(maorl_learned_model(*resumed)->table_ready) << "no table before the model is restored";
  const Status status = engine_restore_snapshot(*resumed, path.c_str());
  ASSERT_TRUE(status.is_ok()) << status.message();
  const LearnedModel& a = *maorl_learned_model(*reference);
  const LearnedModel& b = *maorl_learned_model(*resumed);
  ASSERT_TRUE(b.table_ready);
  for (int32_t i = 0; i < kModelTableEntries; ++i) ASSERT_TRUE(same_bits(a.table[i], b.table[i])) << "entry " << i;
  std::vector<uint64_t> got;
  while (!engine_finished(*resumed)) {
    if (engine_step(*resumed, &m)) got.push_back(m.state_hash);
  }
  got.push_back(engine_state_hash(*resumed));
  EXPECT_EQ(got, expected);
  EXPECT_GT(b.table_hits, 0);
}

// The table path performs no heap allocation per step (gradalign and mborl;
// MaorlAgents.StepLoopDoesNotAllocate covers the rest).
TEST(ModelTableAllocation, TableStepsDoNotAllocate) {
  for (const char* agent : {"gradalign", "mborl"}) {
    RunConfig config = table_config("v0", agent, 1000);
    config.sngp.epochs = 10;
    auto engine = testing::make_engine(config);
    EpisodeMetrics m{};
    for (int i = 0; i < 300; ++i) engine_step(*engine, &m);
    const int64_t hits_before = maorl_learned_model(*engine)->table_hits;
    HeapCounterScope scope;
    for (int i = 0; i < 2000; ++i) engine_step(*engine, &m);
    EXPECT_NO_HEAP_ALLOCATIONS(scope) << agent;
    EXPECT_EQ(maorl_learned_model(*engine)->table_hits - hits_before, 2000) << agent;
  }
}

// maorl run --profile times every phase of the run through hooks; the
// clock never reaches the engine, so the state hash is the same.
TEST(WholeRunProfile, ProfilingLeavesTheStateHashAlone) {
  RunConfig config = table_config("v0", "gradalign", 3);
  config.sngp.epochs = 10;
  config.run.snapshot_every = 500;
  const std::string root = testing::temp_dir("wholeprofile");
  RunControl quiet;
  quiet.progress = false;
  RunOutcome plain;
  ASSERT_TRUE(run_to_folder(config, root + "/plain", quiet, &plain).is_ok());
  RunProfile profile;
  RunControl profiled = quiet;
  profiled.profile = &profile;
  RunOutcome timed;
  ASSERT_TRUE(run_to_folder(config, root + "/profiled", profiled, &timed).is_ok());
  EXPECT_EQ(plain.state_hash, timed.state_hash);
  EXPECT_EQ(testing::metrics_without_wall_time(testing::read_text(root + "/plain/metrics.csv")),
            testing::metrics_without_wall_time(testing::read_text(root + "/profiled/metrics.csv")));
  EXPECT_GT(profile.steps, 0);
  EXPECT_EQ(profile.calls[(int)RunPhase::kRolloutStep], profile.steps);
  EXPECT_EQ(profile.calls[(int)RunPhase::kSngpFit], 1);
  EXPECT_EQ(profile.calls[(int)RunPhase::kEvaluation], 3);
  EXPECT_GE(profile.calls[(int)RunPhase::kSnapshots], 2);
  EXPECT_GT(profile.seconds[(int)RunPhase::kSngpFit], 0.0);
  EXPECT_GT(profile.align_calls[(int)AlignPhase::kGradientAdam], 0);
  const std::string text = format_run_profile(profile);
  for (const char* phase : {"SNGP fit", "K_YY build", "rollout model step", "DQN update", "gradient_adam", "snapshots",
                            "metrics I/O", "evaluation rollouts"}) {
    EXPECT_NE(text.find(phase), std::string::npos) << phase << "\n" << text;
  }
  // And through the binary: the profile table, then the usual last lines.
  const testing::CommandResult r = testing::run_maorl("run --env v0 --agent gradalign --episodes 2 --set sngp.epochs=5 --out " +
                                                      root + "/cli --profile");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("rollout model step"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("state_hash=0x"), std::string::npos);
}

}  // namespace
}  // namespace maorl
