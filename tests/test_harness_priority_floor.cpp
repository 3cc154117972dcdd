// align.priority_floor (docs/decisions.md D89) in a run: 0 is the default
// configuration (the same hash, so every golden row stands); a floor keeps
// every dataset row's priority at or above it through the run, some rows on
// it; and such a run resumes bit-exactly.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "align/aligner.h"
#include "harness/agents/agents_maorl.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

using testing::make_config;
using testing::make_engine;
using testing::run_hashes;

RunConfig short_gradalign(double floor_share) {
  RunConfig config = make_config("v1", "gradalign", 2, 2);
  config.sngp.epochs = 10;  // the model's quality is not under test, so a small, short fit
  config.sngp.features = 128;
  config.sngp.hidden = 32;
  config.env.max_steps = 300;
  config.align.priority_floor = floor_share;
  return config;
}

TEST(PriorityFloor, ZeroIsTheDefaultConfiguration) {
  RunConfig defaults = short_gradalign(0.0);
  defaults.align.priority_floor = AlignSettings{}.priority_floor;
  EXPECT_EQ(run_config_hash(short_gradalign(0.0)), run_config_hash(defaults));
  EXPECT_NE(run_config_hash(short_gradalign(0.5)), run_config_hash(defaults));
}

TEST(PriorityFloor, EveryRowKeepsItsFloorThroughTheRun) {
  const double share = 0.5;
  auto engine = make_engine(short_gradalign(share));
  Aligner* aligner = maorl_aligner(*engine);
  ASSERT_NE(aligner, nullptr);
  int64_t checked = 0;
  double lowest_share = 1e300;
  while (!engine_finished(*engine)) {
    engine_step(*engine, nullptr);
    if (aligner->state.align_steps[0] == 0 || engine->run.global_step[0] % 50 != 0) continue;
    const int64_t active = aligner_active_rows(*aligner);
    const double floor_value = share * aligner_capacity_sum(*aligner) / (double)active;  // no repeated rows on v1
    for (int64_t i = 0; i < active; ++i) lowest_share = std::min(lowest_share, aligner->state.priorities[i] / floor_value);
    ASSERT_EQ(aligner->state.support_size[0], active);
    ++checked;
  }
  EXPECT_GT(checked, 5);
  EXPECT_GE(lowest_share, 1.0 - 1e-9);
  // The floor binds: some rows sit on it (the aligner would put less there).
  EXPECT_LE(lowest_share, 1.0 + 1e-9);
}

TEST(PriorityFloor, AFlooredRunResumesBitExactly) {
  const RunConfig config = short_gradalign(0.5);
  const std::vector<uint64_t> reference = run_hashes(config);
  const std::string dir = testing::temp_dir("priority_floor");
  for (int64_t cut : {150, 301}) {
    EXPECT_EQ(testing::hashes_resumed_at(config, cut, dir + "/cut.snap"), reference) << "resumed at step " << cut;
  }
}

}  // namespace
}  // namespace maorl
