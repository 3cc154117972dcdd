// GridWorld dynamics and episodes (docs/decisions.md D2-D4, Appendix C): transitions checked
// by hand, reward modes, truncation versus termination, the start-direction
// stream, and a step loop without heap traffic.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "alloc/heap_counter/heap_counter.h"
#include "heap_check.h"
#include "env/gridworld.h"

namespace maorl {
namespace {

GridWorldConfig make_config(const char* layout_name) {
  GridWorldConfig cfg;
  EXPECT_TRUE(builtin_layout(layout_name, &cfg.layout).is_ok());
  cfg.reward = default_reward_config(layout_name);
  return cfg;
}

void expect_transition(const CellTransition& t, int x, int y, int dir, double reward, bool terminal,
                       TerminalReason reason) {
  EXPECT_EQ(t.x, x);
  EXPECT_EQ(t.y, y);
  EXPECT_EQ(t.dir, dir);
  EXPECT_DOUBLE_EQ(t.reward, reward);
  EXPECT_EQ(t.terminal, terminal);
  EXPECT_EQ(t.reason, reason);
}

TEST(GridWorld, DefaultRewards) {
  const RewardConfig v0 = default_reward_config("v0");
  EXPECT_FALSE(v0.large_mode);
  EXPECT_EQ(v0.step_penalty, -0.005);
  EXPECT_EQ(v0.wall_penalty, 0.0);
  const RewardConfig v1 = default_reward_config("v1");
  EXPECT_EQ(v1.step_penalty, 0.0);
  EXPECT_EQ(default_reward_config("my_map").step_penalty, 0.0);
  const RewardConfig large = default_reward_config("v0", true);
  EXPECT_TRUE(large.large_mode);
  EXPECT_EQ(large.step_penalty, 0.0);
}

TEST(GridWorld, RotationsTurnInPlace) {
  const GridWorldConfig cfg = make_config("v0");
  // Left from east faces north, right from east faces south, and around.
  expect_transition(gridworld_transition(cfg, 7, 2, 0, 0), 7, 2, 3, -0.005, false, TerminalReason::None);
  expect_transition(gridworld_transition(cfg, 7, 2, 0, 1), 7, 2, 1, -0.005, false, TerminalReason::None);
  expect_transition(gridworld_transition(cfg, 7, 2, 3, 1), 7, 2, 0, -0.005, false, TerminalReason::None);
  expect_transition(gridworld_transition(cfg, 7, 2, 2, 0), 7, 2, 1, -0.005, false, TerminalReason::None);
}

TEST(GridWorld, ForwardMovesOneCellInEachDirection) {
  const GridWorldConfig cfg = make_config("v0");
  expect_transition(gridworld_transition(cfg, 7, 2, 0, 2), 8, 2, 0, -0.005, false, TerminalReason::None);
  expect_transition(gridworld_transition(cfg, 7, 2, 1, 2), 7, 3, 1, -0.005, false, TerminalReason::None);
  expect_transition(gridworld_transition(cfg, 7, 2, 2, 2), 6, 2, 2, -0.005, false, TerminalReason::None);
  expect_transition(gridworld_transition(cfg, 7, 2, 3, 2), 7, 1, 3, -0.005, false, TerminalReason::None);
}

TEST(GridWorld, WallBumpStaysWithOptionalPenalty) {
  GridWorldConfig cfg = make_config("v0");
  expect_transition(gridworld_transition(cfg, 1, 1, 2, 2), 1, 1, 2, -0.005, false, TerminalReason::None);
  expect_transition(gridworld_transition(cfg, 1, 1, 3, 2), 1, 1, 3, -0.005, false, TerminalReason::None);
  expect_transition(gridworld_transition(cfg, 19, 19, 0, 2), 19, 19, 0, -0.005, false, TerminalReason::None);
  cfg.reward.wall_penalty = -0.1;  // the fork's bump cost, as an option
  expect_transition(gridworld_transition(cfg, 19, 19, 1, 2), 19, 19, 1, -0.105, false, TerminalReason::None);
  // Only a bump pays it: moving and turning do not.
  expect_transition(gridworld_transition(cfg, 19, 19, 2, 2), 18, 19, 2, -0.005, false, TerminalReason::None);
  expect_transition(gridworld_transition(cfg, 19, 19, 1, 0), 19, 19, 0, -0.005, false, TerminalReason::None);
}

TEST(GridWorld, LavaAndGoalAreTerminalArrivals) {
  const GridWorldConfig v0 = make_config("v0");
  // The step penalty applies on the terminal step as well.
  expect_transition(gridworld_transition(v0, 5, 8, 1, 2), 5, 9, 1, -1.764 - 0.005, true, TerminalReason::Lava);
  expect_transition(gridworld_transition(v0, 10, 10, 2, 2), 9, 10, 2, -1.764 - 0.005, true, TerminalReason::Lava);
  expect_transition(gridworld_transition(v0, 3, 16, 1, 2), 3, 17, 1, 3.528 - 0.005, true, TerminalReason::Goal);
  expect_transition(gridworld_transition(v0, 4, 17, 2, 2), 3, 17, 2, 3.528 - 0.005, true, TerminalReason::Goal);
  // Turning next to lava is harmless.
  expect_transition(gridworld_transition(v0, 5, 8, 1, 0), 5, 8, 0, -0.005, false, TerminalReason::None);
  const GridWorldConfig v1 = make_config("v1");
  expect_transition(gridworld_transition(v1, 15, 15, 0, 2), 16, 15, 0, 3.528, true, TerminalReason::Goal);
  expect_transition(gridworld_transition(v1, 2, 1, 2, 2), 1, 1, 2, -1.764, true, TerminalReason::Lava);
  expect_transition(gridworld_transition(v1, 7, 3, 0, 2), 8, 3, 0, 0.0, false, TerminalReason::None);
}

TEST(GridWorld, LargeRewardMode) {
  GridWorldConfig cfg = make_config("v0");
  cfg.reward = default_reward_config("v0", true);
  expect_transition(gridworld_transition(cfg, 7, 2, 0, 0), 7, 2, 3, -0.12, false, TerminalReason::None);
  expect_transition(gridworld_transition(cfg, 7, 2, 0, 2), 8, 2, 0, -0.12, false, TerminalReason::None);
  expect_transition(gridworld_transition(cfg, 1, 1, 2, 2), 1, 1, 2, -0.12, false, TerminalReason::None);
  expect_transition(gridworld_transition(cfg, 5, 8, 1, 2), 5, 9, 1, -21.168, true, TerminalReason::Lava);
  expect_transition(gridworld_transition(cfg, 3, 16, 1, 2), 3, 17, 1, 21.168, true, TerminalReason::Goal);
  cfg.reward.step_penalty = -0.005;  // an explicit step penalty adds on top
  expect_transition(gridworld_transition(cfg, 3, 16, 1, 2), 3, 17, 1, 21.168 - 0.005, true, TerminalReason::Goal);
}

TEST(GridWorld, StateVector) {
  float s[kStateDim];
  state_vector(7, 2, 0, s);
  EXPECT_EQ(s[0], -3.0f);
  EXPECT_EQ(s[1], -8.0f);
  EXPECT_EQ(s[2], -1.0f);
  state_vector(19, 20, 3, s);
  EXPECT_EQ(s[0], 9.0f);
  EXPECT_EQ(s[1], 10.0f);
  EXPECT_EQ(s[2], 2.0f);
}

TEST(GridWorld, ManhattanDistanceToGoal) {
  const GridWorldConfig cfg = make_config("v0");
  EXPECT_EQ(manhattan_distance_to_goal(cfg.layout, 3, 17), 0);
  EXPECT_EQ(manhattan_distance_to_goal(cfg.layout, 7, 2), 4 + 15);
  EXPECT_EQ(manhattan_distance_to_goal(cfg.layout, 1, 19), 2 + 2);
}

struct Env {
  GridWorldConfig cfg;
  Arena arena;
  GridWorldState state;
  explicit Env(const char* layout_name, uint64_t seed = 7, const char* stream = "env") : cfg(make_config(layout_name)) {
    EXPECT_TRUE(arena.init("gridworld test", GridWorldState::plan_bytes(cfg)).is_ok());
    EXPECT_TRUE(state.allocate(arena, cfg).is_ok());
    gridworld_seed(state, seed, stream);
  }
};

TEST(GridWorld, StateTableHoldsTheWholeEnvironmentState) {
  Env env("v0");
  int fields = 0;
  int64_t elements = 0;
  env.state.visit([&](const char*, const auto*, int64_t count) {
    ++fields;
    elements += count;
  });
  EXPECT_EQ(fields, 6);
  EXPECT_EQ(elements, 4 + 1 + 4);
  EXPECT_EQ(*env.state.episode_index, -1);
}

TEST(GridWorld, ResetPlacesAgentAtStartWithUniformDirection) {
  Env env("v1");
  float obs[kStateDim];
  int histogram[4] = {0, 0, 0, 0};
  constexpr int kResets = 4000;
  for (int i = 0; i < kResets; ++i) {
    gridworld_reset(env.cfg, env.state, obs);
    EXPECT_EQ(*env.state.x, 7);
    EXPECT_EQ(*env.state.y, 3);
    EXPECT_EQ(*env.state.step_in_episode, 0);
    EXPECT_EQ(*env.state.episode_index, i);
    EXPECT_EQ(obs[0], -3.0f);
    EXPECT_EQ(obs[1], -7.0f);
    EXPECT_EQ(obs[2], (float)(*env.state.dir - 1));
    ++histogram[*env.state.dir];
  }
  // Each direction has probability 1/4: 1000 expected, standard deviation
  // about 27, so 850..1150 fails a correct generator with negligible odds.
  for (int count : histogram) {
    EXPECT_GT(count, 850);
    EXPECT_LT(count, 1150);
  }
}

TEST(GridWorld, StartDirectionsFollowTheNamedStream) {
  Env a("v0", 11, "train_env");
  Env b("v0", 11, "train_env");
  Env c("v0", 11, "eval_env");
  float obs[kStateDim];
  int differences = 0;
  for (int i = 0; i < 64; ++i) {
    gridworld_reset(a.cfg, a.state, obs);
    gridworld_reset(b.cfg, b.state, obs);
    gridworld_reset(c.cfg, c.state, obs);
    EXPECT_EQ(*a.state.dir, *b.state.dir);
    differences += *a.state.dir != *c.state.dir;
  }
  EXPECT_GT(differences, 16);  // independent streams agree about 1/4 of the time
  // The generator words in the state are the stream's: reseeding repeats it.
  uint64_t words[4];
  std::memcpy(words, a.state.rng, sizeof(words));
  gridworld_seed(b.state, 11, "train_env");
  for (int i = 0; i < 64; ++i) gridworld_reset(b.cfg, b.state, obs);
  EXPECT_EQ(std::memcmp(words, b.state.rng, sizeof(words)), 0);
}

TEST(GridWorld, StepAgreesWithTransitionAndCountsSteps) {
  Env env("v0");
  float obs[kStateDim];
  gridworld_reset(env.cfg, env.state, obs);
  *env.state.dir = 0;
  // East twice, turn right (south), forward: (7,2) -> (9,2) -> (9,3).
  const int32_t actions[] = {2, 2, 1, 2};
  const int expected_x[] = {8, 9, 9, 9};
  const int expected_y[] = {2, 2, 2, 3};
  const int expected_dir[] = {0, 0, 1, 1};
  for (int i = 0; i < 4; ++i) {
    const StepResult r = gridworld_step(env.cfg, env.state, actions[i]);
    EXPECT_EQ(*env.state.x, expected_x[i]);
    EXPECT_EQ(*env.state.y, expected_y[i]);
    EXPECT_EQ(*env.state.dir, expected_dir[i]);
    EXPECT_EQ(*env.state.step_in_episode, i + 1);
    EXPECT_EQ(r.obs[0], (float)(expected_x[i] - 10));
    EXPECT_EQ(r.obs[1], (float)(expected_y[i] - 10));
    EXPECT_EQ(r.obs[2], (float)(expected_dir[i] - 1));
    EXPECT_EQ(r.reward, -0.005f);
    EXPECT_FALSE(r.terminal);
    EXPECT_FALSE(r.truncated);
  }
  // Every floor pose and action: the step is the transition.
  for (int y = 0; y < kGridSize; ++y) {
    for (int x = 0; x < kGridSize; ++x) {
      if (env.cfg.layout.at(x, y) != Cell::Floor) continue;
      for (int dir = 0; dir < 4; ++dir) {
        for (int action = 0; action < 3; ++action) {
          *env.state.x = x;
          *env.state.y = y;
          *env.state.dir = dir;
          *env.state.step_in_episode = 0;
          const CellTransition t = gridworld_transition(env.cfg, x, y, dir, action);
          const StepResult r = gridworld_step(env.cfg, env.state, action);
          ASSERT_EQ(*env.state.x, t.x);
          ASSERT_EQ(*env.state.y, t.y);
          ASSERT_EQ(*env.state.dir, t.dir);
          ASSERT_EQ(r.reward, (float)t.reward);
          ASSERT_EQ(r.terminal, t.terminal);
          ASSERT_EQ(r.reason, t.reason);
        }
      }
    }
  }
}

TEST(GridWorld, EpisodeLimitTruncatesWithoutTerminating) {
  Env env("v0");
  float obs[kStateDim];
  gridworld_reset(env.cfg, env.state, obs);
  ASSERT_EQ(env.cfg.max_steps, 1764);
  // Turning in place never terminates, so only the limit can end it.
  for (int step = 1; step < 1764; ++step) {
    const StepResult r = gridworld_step(env.cfg, env.state, step % 2);
    ASSERT_FALSE(r.truncated) << step;
    ASSERT_FALSE(r.terminal) << step;
    ASSERT_EQ(r.reason, TerminalReason::None);
  }
  const StepResult last = gridworld_step(env.cfg, env.state, 0);
  EXPECT_TRUE(last.truncated);
  EXPECT_FALSE(last.terminal);
  EXPECT_EQ(last.reason, TerminalReason::Truncated);
  EXPECT_EQ(*env.state.step_in_episode, 1764);
}

TEST(GridWorld, TerminalOnTheLastAllowedStepStaysTerminal) {
  Env env("v0");
  env.cfg.max_steps = 3;
  float obs[kStateDim];
  gridworld_reset(env.cfg, env.state, obs);
  *env.state.x = 3;
  *env.state.y = 14;
  *env.state.dir = 1;
  EXPECT_FALSE(gridworld_step(env.cfg, env.state, 2).terminal);  // (3, 15)
  EXPECT_FALSE(gridworld_step(env.cfg, env.state, 2).terminal);  // (3, 16)
  const StepResult r = gridworld_step(env.cfg, env.state, 2);   // the goal, step 3 of 3
  EXPECT_TRUE(r.terminal);
  EXPECT_FALSE(r.truncated);
  EXPECT_EQ(r.reason, TerminalReason::Goal);
  EXPECT_FLOAT_EQ(r.reward, (float)(3.528 - 0.005));
  // A new episode starts again from the start cell with a fresh count.
  gridworld_reset(env.cfg, env.state, obs);
  EXPECT_EQ(*env.state.x, 7);
  EXPECT_EQ(*env.state.step_in_episode, 0);
  EXPECT_EQ(*env.state.episode_index, 1);
}

TEST(GridWorld, RandomEpisodesStepWithoutHeapAllocation) {
  Env env("v1");
  float obs[kStateDim];
  gridworld_reset(env.cfg, env.state, obs);
  Rng policy = Rng::from_stream(3, "policy");
  int64_t episodes = 0;
  int64_t terminals = 0;
  HeapCounterScope scope;
  for (int i = 0; i < 200000; ++i) {
    const StepResult r = gridworld_step(env.cfg, env.state, policy.uniform_int(kNumActions));
    if (r.terminal || r.truncated) {
      terminals += r.terminal;
      ++episodes;
      gridworld_reset(env.cfg, env.state, obs);
    }
  }
  EXPECT_NO_HEAP_ALLOCATIONS(scope);
  EXPECT_GT(episodes, 10);
  EXPECT_GT(terminals, 0);
}

TEST(GridWorldDeathTest, SteppingFromLavaIsAProgrammerError) {
  Env env("v0");
  *env.state.x = 4;
  *env.state.y = 10;
  *env.state.dir = 0;
  EXPECT_DEATH(gridworld_step(env.cfg, env.state, 2), "internal assertion failed");
  *env.state.x = 7;
  *env.state.y = 2;
  EXPECT_DEATH(gridworld_step(env.cfg, env.state, 3), "internal assertion failed");
}

}  // namespace
}  // namespace maorl
