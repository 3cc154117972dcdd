#include <gtest/gtest.h>

#include <vector>

#include "alloc/heap_counter/heap_counter.h"
#include "heap_check.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

using testing::make_config;
using testing::make_engine;
using testing::run_hashes;

class Determinism : public ::testing::TestWithParam<const char*> {};

TEST_P(Determinism, SameSeedSameHashesDifferentSeedDifferent) {
  const RunConfig a = make_config("v0", GetParam(), 3, 3);
  const std::vector<uint64_t> first = run_hashes(a);
  const std::vector<uint64_t> second = run_hashes(a);
  EXPECT_EQ(first, second);
  const RunConfig b = make_config("v0", GetParam(), 4, 3);
  const std::vector<uint64_t> other = run_hashes(b);
  EXPECT_NE(first.back(), other.back());
}

// A snapshot at step t, restored into a fresh engine, continues bit-exactly:
// tested at pseudo-random steps, mid-episode, and right after a target sync.
TEST_P(Determinism, ResumeAtArbitraryStepsIsBitExact) {
  RunConfig config = make_config("v0", GetParam(), 11, 4);
  const std::vector<uint64_t> reference = run_hashes(config);
  const std::string dir = testing::temp_dir("resume");
  std::vector<int64_t> cut_steps = {1, 2, 999, 1000, 1001, 1765, 2345};
  Rng rng = Rng::from_seed(99);
  for (int i = 0; i < 4; ++i) cut_steps.push_back(1 + (int64_t)rng.uniform_u64(3000));
  for (int64_t cut : cut_steps) {
    const std::vector<uint64_t> hashes = testing::hashes_resumed_at(config, cut, dir + "/cut.snap");
    if (hashes.empty()) continue;  // the run ended before the cut
    EXPECT_EQ(hashes, reference) << "diverged after resuming at step " << cut;
  }
}

// The step loop, evaluation included, performs no heap allocation.
TEST_P(Determinism, StepLoopDoesNotAllocate) {
  auto engine = make_engine(make_config("v0", GetParam(), 5, 3));
  EpisodeMetrics m{};
  for (int i = 0; i < 200; ++i) engine_step(*engine, &m);  // warm up past learning_starts
  HeapCounterScope scope;
  int episodes = 0;
  while (!engine_finished(*engine)) episodes += engine_step(*engine, &m) ? 1 : 0;
  EXPECT_NO_HEAP_ALLOCATIONS(scope);
  EXPECT_GE(episodes, 1);
}

INSTANTIATE_TEST_SUITE_P(Agents, Determinism, ::testing::Values("online", "offline", "cql", "bcq"));

TEST(Engine, TargetSyncHappensEveryThousandGradientSteps) {
  auto engine = make_engine(make_config("v0", "offline", 1, 2));
  // The offline agent takes one gradient step per environment step from step 1.
  while (engine->dqn.gradient_steps[0] < 999) engine_step(*engine, nullptr);
  const int64_t params = engine->dqn.online_count;
  EXPECT_NE(std::memcmp(engine->dqn.online, engine->dqn.target, (size_t)params * sizeof(float)), 0);
  engine_step(*engine, nullptr);
  ASSERT_EQ(engine->dqn.gradient_steps[0], 1000);
  EXPECT_EQ(std::memcmp(engine->dqn.online, engine->dqn.target, (size_t)params * sizeof(float)), 0);
}

}  // namespace
}  // namespace maorl
