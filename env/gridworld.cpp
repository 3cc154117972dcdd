#include "env/gridworld.h"

#include <cmath>

#include <cstring>

namespace maorl {
namespace {

// Direction d moves by (kMoveX[d], kMoveY[d]): east, south, west, north.
constexpr int32_t kMoveX[kNumDirections] = {1, 0, -1, 0};
constexpr int32_t kMoveY[kNumDirections] = {0, 1, 0, -1};
// Action a turns the agent by kTurn[a] quarter turns clockwise: left is
// (dir + 3) mod 4, right is (dir + 1) mod 4, forward keeps the direction.
constexpr int32_t kTurn[kNumActions] = {3, 1, 0};
// The reason an arrival on each cell type ends the episode (indexed by Cell).
constexpr TerminalReason kReasonByCell[4] = {TerminalReason::None, TerminalReason::None, TerminalReason::Lava,
                                             TerminalReason::Goal};
// Appendix C, Figure C.2: reward on arrival by cell type (indexed by Cell).
// Rotations "arrive" on the floor cell the agent stands on; a wall bump
// arrives on the wall and stays put.
constexpr double kArrivalRewardSmall[4] = {0.0, 0.0, kLavaRewardSmall, kGoalRewardSmall};
constexpr double kArrivalRewardLarge[4] = {kOtherRewardLarge, kOtherRewardLarge, kLavaRewardLarge,
                                           kGoalRewardLarge};

// The dynamics without branches on the action: the action selects table
// entries, and the only data-dependent choices are conditional moves, so a
// uniformly random policy does not pay for mispredicted branches.
inline CellTransition transition_from_floor(const GridWorldConfig& cfg, int32_t x, int32_t y, int32_t dir,
                                            int32_t action) {
  const int32_t forward = action == kActionForward;
  const int32_t target_x = x + kMoveX[dir] * forward;
  const int32_t target_y = y + kMoveY[dir] * forward;
  // A rotation arrives on the cell the agent stands on, which is floor in
  // every episode; only a dataset row that starts on the goal
  // (goal_start_rows) stands elsewhere, and rotating there earns nothing,
  // as in MiniGrid.
  const Cell target = forward != 0 ? cfg.layout.cells[cell_index(target_x, target_y)] : Cell::Floor;
  const bool bump = target == Cell::Wall;
  const int32_t target_type = (int32_t)target;

  CellTransition result;
  result.x = bump ? x : target_x;
  result.y = bump ? y : target_y;
  result.dir = (dir + kTurn[action]) & 3;
  const double* arrival = cfg.reward.large_mode ? kArrivalRewardLarge : kArrivalRewardSmall;
  result.reward = arrival[target_type] + cfg.reward.step_penalty + (bump ? cfg.reward.wall_penalty : 0.0);
  result.terminal = target_type >= (int32_t)Cell::Lava;
  result.reason = kReasonByCell[target_type];
  return result;
}

inline void check_pose(const GridWorldConfig& cfg, int32_t x, int32_t y, int32_t dir, int32_t action) {
  // The border is wall and nothing starts from wall or lava, so a pose on a
  // floor cell can never index outside the grid. Only the dataset's
  // goal_start_rows option starts from the goal (the episode never does).
  MAORL_ASSERT((uint32_t)x < (uint32_t)kGridSize && (uint32_t)y < (uint32_t)kGridSize);
  MAORL_ASSERT(cfg.layout.at(x, y) == Cell::Floor || cfg.layout.at(x, y) == Cell::Goal);
  MAORL_ASSERT((uint32_t)dir < (uint32_t)kNumDirections);
  MAORL_ASSERT((uint32_t)action < (uint32_t)kNumActions);
}

}  // namespace

RewardConfig default_reward_config(const char* layout_name) { return default_reward_config(layout_name, false); }

RewardConfig default_reward_config(const char* layout_name, bool large_mode) {
  RewardConfig reward;
  reward.large_mode = large_mode;
  reward.step_penalty = (!large_mode && std::strcmp(layout_name, "v0") == 0) ? kStepPenaltyV0 : 0.0;
  reward.wall_penalty = 0.0;
  return reward;
}

CellTransition gridworld_transition(const GridWorldConfig& cfg, int32_t x, int32_t y, int32_t dir, int32_t action) {
  check_pose(cfg, x, y, dir, action);
  return transition_from_floor(cfg, x, y, dir, action);
}

void state_vector(int32_t x, int32_t y, int32_t dir, float out[kStateDim]) {
  out[0] = (float)(x - 10);
  out[1] = (float)(y - 10);
  out[2] = (float)(dir - 1);
}

int32_t manhattan_distance_to_goal(const Layout& layout, int32_t x, int32_t y) {
  const int32_t dx = x - layout.goal_x;
  const int32_t dy = y - layout.goal_y;
  return (dx < 0 ? -dx : dx) + (dy < 0 ? -dy : dy);
}

void gridworld_seed(GridWorldState& state, uint64_t run_seed, const char* stream_name) {
  MAORL_ASSERT(state.rng_count == 4);
  const Rng rng = Rng::from_stream(run_seed, stream_name);
  std::memcpy(state.rng, rng.s, sizeof(rng.s));
  *state.x = 0;
  *state.y = 0;
  *state.dir = 0;
  *state.step_in_episode = 0;
  *state.episode_index = -1;
}

void gridworld_reset(const GridWorldConfig& cfg, GridWorldState& state, float obs[kStateDim]) {
  Rng rng;
  std::memcpy(rng.s, state.rng, sizeof(rng.s));
  // docs/decisions.md D2: the start direction is uniform over the four directions.
  const int32_t dir = (int32_t)rng.uniform_u64(kNumDirections);
  std::memcpy(state.rng, rng.s, sizeof(rng.s));
  *state.x = cfg.layout.start_x;
  *state.y = cfg.layout.start_y;
  *state.dir = dir;
  *state.step_in_episode = 0;
  *state.episode_index += 1;
  state_vector(cfg.layout.start_x, cfg.layout.start_y, dir, obs);
}

StepResult gridworld_step(const GridWorldConfig& cfg, GridWorldState& state, int32_t action) {
  const int32_t x = *state.x;
  const int32_t y = *state.y;
  const int32_t dir = *state.dir;
  check_pose(cfg, x, y, dir, action);
  const CellTransition next = transition_from_floor(cfg, x, y, dir, action);
  const int32_t steps = *state.step_in_episode + 1;
  *state.x = next.x;
  *state.y = next.y;
  *state.dir = next.dir;
  *state.step_in_episode = steps;

  StepResult result;
  state_vector(next.x, next.y, next.dir, result.obs);
  result.reward = (float)next.reward;
  result.terminal = next.terminal;
  // docs/decisions.md D4: reaching the episode limit is a truncation, not a terminal; a
  // terminal on the last allowed step stays a terminal.
  result.truncated = !next.terminal && steps >= cfg.max_steps;
  result.reason = result.truncated ? TerminalReason::Truncated : next.reason;
  return result;
}

int32_t state_cell_index(const float state[kStateDim]) {
  const int32_t x = (int32_t)std::lround((double)state[0]) + 10;
  const int32_t y = (int32_t)std::lround((double)state[1]) + 10;
  if (x < 0 || x >= kGridSize || y < 0 || y >= kGridSize) return -1;
  return y * kGridSize + x;
}

}  // namespace maorl
