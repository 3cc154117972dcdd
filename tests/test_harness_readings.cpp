// The open readings of the report as configuration keys (docs/decisions.md,
// "Open readings"): each changes what its key says and nothing else, resumes
// bit-exactly, and a full OOD store stops a run instead of aborting it.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <string>

#include "align/aligner.h"
#include "harness/agents/agents_maorl.h"
#include "harness/agents/learned_model.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

RunConfig reading_config(const char* agent, const char* rollout_mdp, int32_t episodes) {
  RunConfig config = testing::make_config("v0", agent, 5, episodes);
  config.sngp.epochs = 10;  // a poor model HALTs often, which is what these tests need
  std::snprintf(config.align.rollout_mdp, sizeof(config.align.rollout_mdp), "%s", rollout_mdp);
  std::snprintf(config.nsa.rollout_mdp, sizeof(config.nsa.rollout_mdp), "%s", rollout_mdp);
  return config;
}

int64_t halts_total(Engine& e) { return maorl_halts_total(e); }

TEST(Readings, HaltInPlaceNeverEndsAnEpisodeAndKeepsThePose) {
  for (const char* mdp : {"learned", "true"}) {
    RunConfig config = reading_config("gradalign", mdp, 3);
    config.sngp.halt_ends_episode = false;
    auto engine = testing::make_engine(config);
    int64_t halts_seen = 0;
    EpisodeMetrics m{};
    while (!engine_finished(*engine)) {
      float before[3];
      std::memcpy(before, engine->run.obs, sizeof(before));
      const int64_t halts = halts_total(*engine);
      const bool ended = engine_step(*engine, &m);
      ASSERT_TRUE(engine->fault.is_ok()) << engine->fault.message();
      if (halts_total(*engine) > halts) {
        ++halts_seen;
        if (!ended) {
          // Algorithm 2, line 8: the OOD action is not executed.
          EXPECT_EQ(0, std::memcmp(before, engine->run.obs, sizeof(before))) << mdp;
          if (std::strcmp(mdp, "true") == 0) {
            EXPECT_EQ(engine->train_env.x[0], (int32_t)before[0] + 10);
            EXPECT_EQ(engine->train_env.y[0], (int32_t)before[1] + 10);
          }
        }
      }
      if (ended) {
        EXPECT_NE(m.train_reason, TerminalReason::Halt) << mdp << " episode " << m.episode;
      }
    }
    EXPECT_GT(halts_seen, 0) << mdp << ": the test needs HALTs to mean anything";
  }
}

// The report's terminal HALT (§4.1), one key away from the default (D76).
// With halt_ends_episode every HALT ends its episode with reason Halt on the
// step that made it (no step of that episode follows it), an episode holds at
// most that one HALT, and no episode ends as Halt without one.
TEST(Readings, HaltEndsTheEpisodeWhenSet) {
  for (const char* mdp : {"learned", "true"}) {
    RunConfig config = reading_config("gradalign", mdp, 10);
    config.sngp.halt_ends_episode = true;
    auto engine = testing::make_engine(config);
    EpisodeMetrics m{};
    int64_t halts_seen = 0, halt_endings = 0;
    bool new_episode = true;
    while (!engine_finished(*engine)) {
      const int64_t halts = halts_total(*engine);
      const bool ended = engine_step(*engine, &m);
      ASSERT_TRUE(engine->fault.is_ok()) << engine->fault.message();
      if (new_episode) {
        EXPECT_EQ(engine->run.episode_steps[0], 1) << mdp << ": the step after an episode's end is a new episode's first";
      }
      const int64_t new_halts = halts_total(*engine) - halts;
      ASSERT_LE(new_halts, 1) << mdp;
      if (new_halts == 1) {
        ++halts_seen;
        ASSERT_TRUE(ended) << mdp << ": a HALT at global step " << engine->run.global_step[0] << " did not end its episode";
        EXPECT_EQ(m.train_reason, TerminalReason::Halt) << mdp << " episode " << m.episode;
      }
      if (ended) {
        EXPECT_EQ(m.train_reason == TerminalReason::Halt, new_halts == 1) << mdp << " episode " << m.episode;
        EXPECT_EQ(m.diagnostics.halts, new_halts) << mdp << " episode " << m.episode;
        halt_endings += m.train_reason == TerminalReason::Halt ? 1 : 0;
      }
      new_episode = ended;
    }
    EXPECT_EQ(halt_endings, halts_seen) << mdp;
    EXPECT_GT(halts_seen, 2) << mdp << ": the test needs HALTs to mean anything";
  }
}

// The first OOD row and its linear term b_z right after the HALT that made it.
bool first_ood_credit(bool initial_credit, int64_t* credit) {
  RunConfig config = reading_config("gradalign", "learned", 50);
  config.align.ood_initial_credit = initial_credit;
  auto engine = testing::make_engine(config);
  Aligner* a = maorl_aligner(*engine);
  while (!engine_finished(*engine)) {
    engine_step(*engine, nullptr);
    if (a->state.ood_count[0] > 0) {
      *credit = a->state.linear_term_fixed[a->dataset_count];
      return true;
    }
  }
  return false;
}

TEST(Readings, OodInitialCreditGivesTheNewRowItsHaltsWeight) {
  int64_t without = -1, with = -1;
  ASSERT_TRUE(first_ood_credit(false, &without));
  ASSERT_TRUE(first_ood_credit(true, &with));
  EXPECT_EQ(without, 0);  // Algorithm 5's row starts with nothing from its own HALT
  EXPECT_GT(with, 0);
}

TEST(Readings, UnknownStateRuleCanBeSwitchedOff) {
  for (bool rule : {true, false}) {
    RunConfig config = reading_config("gradalign", "learned", 1);
    config.sngp.halt_unknown_states = rule;
    auto engine = testing::make_engine(config);
    LearnedModel& model = *maorl_learned_model(*engine);
    int64_t variance_halts = 0, halts = 0;
    for (int32_t y = 1; y < kGridSize - 1; ++y) {
      for (int32_t x = 1; x < kGridSize - 1; ++x) {
        for (int32_t dir = 0; dir < kNumDirections; ++dir) {
          for (int32_t action = 0; action < kNumActions; ++action) {
            float state[3];
            state_vector(x, y, dir, state);
            const ModelStep step = learned_model_step(model, state, action);
            const bool by_variance = step.normalised_variance > config.sngp.halt_threshold;
            variance_halts += by_variance ? 1 : 0;
            halts += step.halt ? 1 : 0;
            if (!rule) {
              ASSERT_EQ(step.halt, by_variance) << x << "," << y << "," << dir << "," << action;
            }
            if (by_variance) {
              ASSERT_TRUE(step.halt);
            }
          }
        }
      }
    }
    // The ten-epoch model predicts many states no dataset row starts from.
    if (rule) {
      EXPECT_GT(halts, variance_halts);
    }
  }
}

TEST(Readings, EveryReadingResumesBitExactly) {
  struct Case {
    const char* agent;
    const char* mdp;
    const char* sets;
  } cases[] = {
      {"gradalign", "learned", "halt_in_place credit solve match"},
      {"gradalign", "learned", "pgd unknown_off"},
      {"gradalign", "true", "halt_in_place"},
      {"nsa", "true", "halt_in_place"},
  };
  const std::string dir = testing::temp_dir("readings");
  for (const Case& c : cases) {
    RunConfig config = reading_config(c.agent, c.mdp, 4);
    const std::string sets = c.sets;
    config.sngp.halt_ends_episode = sets.find("halt_in_place") == std::string::npos;
    config.align.ood_initial_credit = sets.find("credit") != std::string::npos;
    config.sngp.halt_unknown_states = sets.find("unknown_off") == std::string::npos;
    if (sets.find("solve") != std::string::npos) {
      std::snprintf(config.align.optimizer, sizeof(config.align.optimizer), "solve");
      config.align.tolerance = 1e-3;
      config.align.solve_iterations_max = 20;
    }
    if (sets.find("pgd") != std::string::npos) std::snprintf(config.align.optimizer, sizeof(config.align.optimizer), "pgd");
    if (sets.find("match") != std::string::npos) std::snprintf(config.align.rollout_mass, sizeof(config.align.rollout_mass), "match");
    auto straight = testing::make_engine(config);
    for (int i = 0; i < 500; ++i) engine_step(*straight, nullptr);
    const std::string path = dir + "/" + c.agent + "_" + c.mdp + ".snap";
    ASSERT_TRUE(engine_write_snapshot(*straight, path.c_str()).is_ok());
    while (!engine_finished(*straight)) engine_step(*straight, nullptr);

    std::unique_ptr<Engine> resumed(new Engine());
    ASSERT_TRUE(engine_init(config, false, resumed.get()).is_ok());
    const Status restored = engine_restore_snapshot(*resumed, path.c_str());
    ASSERT_TRUE(restored.is_ok()) << restored.message();
    while (!engine_finished(*resumed)) engine_step(*resumed, nullptr);
    EXPECT_EQ(engine_state_hash(*straight), engine_state_hash(*resumed)) << c.agent << " " << c.mdp << " " << c.sets;
    EXPECT_TRUE(straight->fault.is_ok()) << straight->fault.message();
  }
}

// Whether two engines of configurations that differ in one reading are still
// the same run: the same weights, rollout pose and aligner priorities (their
// config hashes differ, so the state hash cannot say).
bool same_run_so_far(Engine& a, Engine& b) {
  const size_t weights = (size_t)a.dqn.online_count * sizeof(float);
  if (std::memcmp(a.dqn.online, b.dqn.online, weights) != 0) return false;
  if (std::memcmp(a.run.obs, b.run.obs, sizeof(a.run.obs[0]) * 3) != 0) return false;
  const Aligner& pa = *maorl_aligner(a);
  const Aligner& pb = *maorl_aligner(b);
  const size_t rows = (size_t)aligner_active_rows(pa);
  return rows == (size_t)aligner_active_rows(pb) &&
         std::memcmp(pa.state.priorities, pb.state.priorities, rows * sizeof(double)) == 0;
}

// Each reading reaches the arithmetic it names and nothing before it: the run
// with the key flipped is the same run up to the first place the key is read,
// and there it does what the key says.
TEST(Readings, ReadingsChangeTheRun) {
  const RunConfig base = reading_config("gradalign", "learned", 20);
  // The aligner's keys act the same whatever MDP the rollout runs in; the
  // true one needs no model fit, which keeps their four engines cheap.
  const RunConfig aligner_base = reading_config("gradalign", "true", 20);
  ASSERT_FALSE(base.sngp.halt_ends_episode);
  ASSERT_STREQ(base.align.optimizer, "pgd");
  ASSERT_STREQ(base.align.rollout_mass, "ones");
  EpisodeMetrics ma{}, mb{};
  {
    // halt_ends_episode: the same run until the first HALT; there the default
    // stays where it was and goes on, the flipped one ends the episode.
    RunConfig flipped = base;
    flipped.sngp.halt_ends_episode = true;
    auto a = testing::make_engine(base);
    auto b = testing::make_engine(flipped);
    bool halted = false;
    for (int i = 0; i < 3000 && !halted; ++i) {
      ASSERT_TRUE(same_run_so_far(*a, *b)) << "halt_ends_episode changed the run before any HALT, step " << i;
      float before[3];
      std::memcpy(before, a->run.obs, sizeof(before));
      const int64_t halts = halts_total(*a);
      const bool ended_a = engine_step(*a, &ma);
      const bool ended_b = engine_step(*b, &mb);
      if (halts_total(*a) == halts) continue;
      halted = true;
      ASSERT_EQ(halts_total(*b), halts + 1);
      EXPECT_EQ(0, std::memcmp(before, a->run.obs, sizeof(before))) << "in place: the pose is kept";
      if (ended_a) {
        EXPECT_EQ(ma.train_reason, TerminalReason::Truncated);
      }
      ASSERT_TRUE(ended_b);
      EXPECT_EQ(mb.train_reason, TerminalReason::Halt);
    }
    EXPECT_TRUE(halted) << "the test needs a HALT within 3000 steps";
  }
  {
    // optimizer: the same run until the aligner's first step; from there on
    // pgd never moves Adam's state and adam moves it once per iteration, and
    // the priorities differ after that first step.
    RunConfig flipped = aligner_base;
    std::snprintf(flipped.align.optimizer, sizeof(flipped.align.optimizer), "adam");
    auto a = testing::make_engine(aligner_base);
    auto b = testing::make_engine(flipped);
    const Aligner& pa = *maorl_aligner(*a);
    const Aligner& pb = *maorl_aligner(*b);
    while (pb.state.align_steps[0] == 0) {
      ASSERT_TRUE(same_run_so_far(*a, *b)) << "optimizer changed the run before the first align step";
      engine_step(*a, &ma);
      engine_step(*b, &mb);
    }
    ASSERT_EQ(pa.state.align_steps[0], 1);
    EXPECT_FALSE(same_run_so_far(*a, *b)) << "pgd and adam gave the same priorities";
    for (int i = 0; i < 300; ++i) {
      engine_step(*a, &ma);
      engine_step(*b, &mb);
    }
    const int64_t rows = aligner_active_rows(pa);
    EXPECT_EQ(pa.state.adam_step[0], 0);
    for (int64_t i = 0; i < rows; ++i) ASSERT_EQ(pa.state.adam_first_moment[i], 0.0) << "pgd touched Adam's moment " << i;
    EXPECT_GT(pb.state.iterations_total[0], 300);
    EXPECT_EQ(pb.state.adam_step[0], pb.state.iterations_total[0]);
  }
  {
    // rollout_mass: the same run until the aligner's first step; ones leaves
    // p_pi alone (scale exactly 1), match scales it to carry the mass C.
    RunConfig flipped = aligner_base;
    std::snprintf(flipped.align.rollout_mass, sizeof(flipped.align.rollout_mass), "match");
    auto a = testing::make_engine(aligner_base);
    auto b = testing::make_engine(flipped);
    const Aligner& pa = *maorl_aligner(*a);
    const Aligner& pb = *maorl_aligner(*b);
    while (pb.state.align_steps[0] == 0) {
      ASSERT_TRUE(same_run_so_far(*a, *b)) << "rollout_mass changed the run before the first align step";
      engine_step(*a, &ma);
      engine_step(*b, &mb);
    }
    EXPECT_FALSE(same_run_so_far(*a, *b)) << "ones and match gave the same priorities";
    for (int i = 0; i < 300; ++i) {
      engine_step(*a, &ma);
      engine_step(*b, &mb);
      ASSERT_EQ(aligner_rollout_mass_scale(pa), 1.0);
      const double carried = aligner_rollout_mass_scale(pb) * aligner_rollout_weight_sum(pb);
      ASSERT_NEAR(carried, aligner_capacity_sum(pb), 1e-9 * aligner_capacity_sum(pb)) << "step " << i;
    }
    EXPECT_NE(aligner_rollout_weight_sum(pb), aligner_capacity_sum(pb)) << "match must have had something to scale";
  }
}

TEST(Readings, AFullOodStoreStopsTheRunWithTheKeyToRaise) {
  RunConfig config = reading_config("gradalign", "learned", 30);
  config.align.ood_capacity = 1;
  auto engine = testing::make_engine(config);
  while (!engine_finished(*engine) && engine->fault.is_ok()) engine_step(*engine, nullptr);
  ASSERT_FALSE(engine->fault.is_ok()) << "30 episodes of a ten-epoch model should need a second OOD row";
  EXPECT_NE(std::strstr(engine->fault.message(), "align.ood_capacity"), nullptr) << engine->fault.message();
}

TEST(Readings, AFullOodStoreIsOneLineFromTheCli) {
  const std::string dir = testing::temp_dir("ood_full");
  const testing::CommandResult r = testing::run_maorl("run --env v1 --agent gradalign --episodes 30 --set sngp.epochs=10 "
                                                      "--set align.ood_capacity=0 --out " + dir + "/run");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("maorl: error: "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("align.ood_capacity"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("assertion"), std::string::npos) << r.output;
}

TEST(Readings, ReportPresetsLoadAndSayWhatTheReportSays) {
  for (const char* name : {"report", "report-v1"}) {
    const std::string path = std::string(MAORL_SOURCE_DIR) + "/configs/" + name + ".toml";
    const std::string text = testing::read_text(path);
    ASSERT_FALSE(text.empty()) << path;
    RunConfig config = testing::make_config(std::strcmp(name, "report") == 0 ? "v0" : "v1", "gradalign", 0, 1);
    const Status status = parse_run_config_toml(text.data(), text.size(), path.c_str(), &config);
    ASSERT_TRUE(status.is_ok()) << status.message();
    // Figures 5.5 and 5.4; Eq. 5.3 alone; §4.1's terminal HALT state.
    EXPECT_EQ(config.sngp.halt_threshold, std::strcmp(name, "report") == 0 ? 0.5 : 0.4) << name;
    EXPECT_FALSE(config.sngp.halt_unknown_states) << name;
    EXPECT_TRUE(config.sngp.halt_ends_episode) << name;
    EXPECT_TRUE(config.sngp.train_input_layer) << name;
    EXPECT_STREQ(config.align.optimizer, "adam") << name;
  }
}

}  // namespace
}  // namespace maorl
