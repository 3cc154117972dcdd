// GridWorld v0/v1 (docs/decisions.md D1-D4, report §3.1 and Appendix C), with MiniGrid
// semantics as in the report author's fork of gym-minigrid.
//
// The constant description is GridWorldConfig (layout, rewards, episode
// limit); everything that changes while a run proceeds lives in the state
// table GridWorldState, so snapshots and the state hash see all of it. The
// dynamics are one pure function, gridworld_transition; the episode step,
// the offline dataset generator and the CLI all call it, so there is exactly
// one definition of what an action does.
//
// Directions: 0 east (+x), 1 south (+y), 2 west (-x), 3 north (-y).
// Actions: 0 rotate left, 1 rotate right, 2 forward.
// Rewards are documented in docs/environment.md.
#pragma once

#include <cstdint>

#include "core/rng.h"
#include "core/state_table.h"
#include "core/status.h"
#include "env/layout.h"

namespace maorl {

enum class TerminalReason : int32_t { None = 0, Goal = 1, Lava = 2, Truncated = 3, Halt = 4 };

inline constexpr int kNumActions = 3;
inline constexpr int kNumDirections = 4;
inline constexpr int kStateDim = 3;
inline constexpr int32_t kActionRotateLeft = 0;
inline constexpr int32_t kActionRotateRight = 1;
inline constexpr int32_t kActionForward = 2;
// docs/decisions.md D4: 4 * 21 * 21 steps, after which the episode is truncated.
inline constexpr int32_t kEpisodeStepsMax = 4 * kGridSize * kGridSize;

// Reward constants of Appendix C, Figure C.2 ("reward on arrival").
inline constexpr double kGoalRewardSmall = 3.528;
inline constexpr double kLavaRewardSmall = -1.764;
inline constexpr double kGoalRewardLarge = 21.168;
inline constexpr double kLavaRewardLarge = -21.168;
inline constexpr double kOtherRewardLarge = -0.12;  // floor and wall arrivals
// Appendix C: "a light penalty of -0.005 each step" on the v0 experiments.
inline constexpr double kStepPenaltyV0 = -0.005;

struct RewardConfig {
  bool large_mode = false;    // Appendix C's large reward mode
  double step_penalty = 0.0;  // added to every transition, the terminal one included
  double wall_penalty = 0.0;  // added when forward bumps into a wall (the fork used -0.1)
};

// docs/decisions.md D3 defaults: small mode, step penalty -0.005 on v0 and 0 on v1 (and
// on user maps), no wall penalty. The two-argument form gives the large-mode
// default, which has no step penalty because every step already costs -0.12.
RewardConfig default_reward_config(const char* layout_name);
RewardConfig default_reward_config(const char* layout_name, bool large_mode);

struct GridWorldConfig {
  Layout layout;
  RewardConfig reward;
  int32_t max_steps = kEpisodeStepsMax;
};

// The outcome of one action from one pose.
struct CellTransition {
  int32_t x, y, dir;
  double reward;
  bool terminal;  // the agent arrived on lava or on the goal
  TerminalReason reason;  // None, Goal or Lava
};

// One step of the true dynamics from pose (x, y, dir), which must be on a
// floor cell (lava and goal are absorbing: nothing starts from them).
CellTransition gridworld_transition(const GridWorldConfig& cfg, int32_t x, int32_t y, int32_t dir, int32_t action);

// The observation of docs/decisions.md D2: (x - 10, y - 10, dir - 1).
void state_vector(int32_t x, int32_t y, int32_t dir, float out[kStateDim]);

// The "distance to goal" diagnostic: Manhattan distance |x - gx| + |y - gy|,
// ignoring walls, lava and orientation (see docs/environment.md).
int32_t manhattan_distance_to_goal(const Layout& layout, int32_t x, int32_t y);

// The cell (y * kGridSize + x) of a state vector, rounding to the lattice;
// -1 when it lies off the grid (a learned model may predict such a state).
int32_t state_cell_index(const float state[kStateDim]);

// The environment's mutable state. episode_index is -1 after seeding and
// counts up at each reset, so the first episode is episode 0.
#define MAORL_GRIDWORLD_STATE(X)   \
  X(int32_t, x, 1)                 \
  X(int32_t, y, 1)                 \
  X(int32_t, dir, 1)               \
  X(int32_t, step_in_episode, 1)   \
  X(int64_t, episode_index, 1)     \
  X(uint64_t, rng, 4)
MAORL_DECLARE_STATE(GridWorldState, GridWorldConfig, MAORL_GRIDWORLD_STATE)

// Initialises an allocated state: the start-direction generator from the
// named stream of the run seed, the pose and counters cleared.
void gridworld_seed(GridWorldState& state, uint64_t run_seed, const char* stream_name);

// Starts a new episode at the layout's start cell with a direction drawn
// uniformly from {0, 1, 2, 3} by the state's generator (docs/decisions.md D2).
void gridworld_reset(const GridWorldConfig& cfg, GridWorldState& state, float obs[kStateDim]);

struct StepResult {
  float obs[kStateDim];
  float reward;
  bool terminal;   // arrived on lava or goal: the value target does not bootstrap
  bool truncated;  // the episode limit was reached without a terminal: it does
  TerminalReason reason;  // None, Goal, Lava or Truncated
};

// Applies `action` (0, 1 or 2). After a terminal or truncated step the
// caller resets before stepping again. No heap allocation.
StepResult gridworld_step(const GridWorldConfig& cfg, GridWorldState& state, int32_t action);

}  // namespace maorl
