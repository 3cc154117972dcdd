// align.every (docs/decisions.md D87): the priorities are realigned on every
// k-th step of the run only, while the rollout rows still enter at every
// step; k = 1 is the report's every step (the default, same configuration
// hash); a run with k > 1 resumes bit-exactly from a step between two
// realignments.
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

RunConfig short_gradalign(int32_t every) {
  RunConfig config = make_config("v1", "gradalign", 2, 2);
  config.sngp.epochs = 10;  // the model's quality is not under test
  config.env.max_steps = 300;
  config.align.every = every;
  return config;
}

TEST(AlignEvery, RealignsOnEveryKthStepOnly) {
  for (int32_t every : {1, 4}) {
    auto engine = make_engine(short_gradalign(every));
    const Aligner* aligner = maorl_aligner(*engine);
    ASSERT_NE(aligner, nullptr);
    int64_t realigned = 0;
    for (int step = 0; step < 400; ++step) {
      const int64_t before = aligner->state.align_steps[0];
      engine_step(*engine, nullptr);
      const int64_t global_step = engine->run.global_step[0];
      const bool stepped = aligner->state.align_steps[0] != before;
      realigned += stepped ? 1 : 0;
      // A realignment only on the k-th steps (once the ring holds a row).
      if (stepped) {
        EXPECT_EQ(global_step % every, 0) << "every " << every << " step " << global_step;
      }
      if (!stepped && every == 1 && aligner->state.ring_size[0] > 0) {
        ADD_FAILURE() << "step " << global_step << " skipped";
      }
      // Rows enter the rollout window at every step, whatever k is: every
      // step but the current episode's last n_step - 1 has begun its row
      // (measured: 399 rows after 400 steps of one episode, both k).
      EXPECT_GE(aligner->state.rollout_rows_seen[0], global_step - (engine->config.dataset.n_step - 1))
          << "every " << every << " step " << global_step;
    }
    const double expected = every == 1 ? 399.0 : 100.0;  // the first step has no rollout row yet
    EXPECT_NEAR((double)realigned, expected, 2.0) << "every " << every;
  }
}

TEST(AlignEvery, OneIsTheDefaultRunAndFourResumesBitExactly) {
  RunConfig every_one = short_gradalign(1);
  RunConfig defaults = short_gradalign(1);
  defaults.align.every = AlignSettings{}.every;
  EXPECT_EQ(run_config_hash(every_one), run_config_hash(defaults));
  const RunConfig config = short_gradalign(4);
  EXPECT_NE(run_config_hash(config), run_config_hash(every_one));
  const std::vector<uint64_t> reference = testing::run_hashes(config);
  const std::string dir = testing::temp_dir("align_every");
  // 301 and 302 lie between two realignments (300 and 304).
  for (int64_t cut : {301, 302}) {
    EXPECT_EQ(testing::hashes_resumed_at(config, cut, dir + "/cut.snap"), reference) << "resumed at step " << cut;
  }
}

}  // namespace
}  // namespace maorl
