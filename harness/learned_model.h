// The learned, uncertainty-penalised MDP M = {T, U, k} of Chapter 5, as the
// step loop uses it: the SNGP dynamics model (T and U), the HALT penalty k,
// and a termination rule taken from the dataset. mborl adds a learned reward
// model (a second SNGP regressing the one-step reward, §6.1.4).
#pragma once

#include <cstdint>

#include "env/dataset.h"
#include "env/gridworld.h"
#include "harness/run_config.h"
#include "models/learned_mdp.h"
#include "models/sngp.h"

namespace maorl {

inline constexpr int kLatticeStates = kGridSize * kGridSize * kNumDirections;

struct LearnedModel {
  SngpConfig dynamics_cfg;
  SngpState dynamics;
  SngpWorkspace dynamics_ws;
  LearnedMdpConfig mdp_cfg;
  bool halt_unknown_states = true;  // sngp.halt_unknown_states
  bool has_reward_model = false;
  SngpConfig reward_cfg;
  SngpState reward;
  SngpWorkspace reward_ws;

  // Termination from the data (the MDP is reward-free, so it cannot know the
  // goal): a lattice state that some dataset transition ends in with done = 1
  // is terminal; a predicted state that no dataset transition starts from is
  // outside the support and HALTs like an OOD action. terminal_reward is the
  // largest dataset reward into that state, used only to boost rewarding
  // rollout rows (§4.3.7) and to log the training return.
  uint8_t* known_start = nullptr;     // kLatticeStates
  uint8_t* known_terminal = nullptr;  // kLatticeStates
  float* terminal_reward = nullptr;   // kLatticeStates

  // The one-step training data (no lava transitions, §5.2.2).
  Dataset one_step;
  float* inputs = nullptr;          // rows x 4: (s, a)
  float* delta_targets = nullptr;   // rows x 3: s' - s
  float* reward_targets = nullptr;  // rows x 1
  float* query = nullptr;           // aligned scratch: one (s, a) input

  // Diagnostics for maorl run --profile; not state (neither snapshotted nor hashed).
  int64_t table_hits = 0;    // steps answered from the lattice table
  int64_t live_queries = 0;  // steps that queried the SNGP
};

int32_t lattice_index(const float state[3]);  // -1 when off the grid

SngpConfig dynamics_config_from(const RunConfig& config);
int64_t learned_model_plan_bytes(const RunConfig& config, const GridWorldConfig& env, bool with_reward_model);
// Builds the model's memory and tables; trains when `train` (else the caller
// restores or loads the SNGP state).
Status learned_model_init(const RunConfig& config, const GridWorldConfig& env, bool with_reward_model, bool train,
                          Arena& arena, LearnedModel* model);

struct ModelStep {
  float next_state[3];
  float reward;  // k on HALT; otherwise 0, or the reward model's prediction (mborl)
  bool halt;
  bool terminal;
  TerminalReason reason;
  double normalised_variance;
};
ModelStep learned_model_step(LearnedModel& model, const float state[3], int32_t action);

// A standalone model file (`maorl model train` writes it, `sngp.model_path`
// loads it): a snapshot container holding the SNGP state and the settings
// it was trained with.
Status learned_model_save(const LearnedModel& model, const RunConfig& config, const char* path);
Status learned_model_load(LearnedModel& model, const RunConfig& config, const char* path);

}  // namespace maorl
