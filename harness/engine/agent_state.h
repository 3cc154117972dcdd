// State tables owned by the harness: the step loop's own bookkeeping and the
// FIFO replay buffer. Declared once each (core/state_table.h), so the arena
// plan, the snapshot and the state hash all follow from these lists.
#pragma once

#include <cstdint>

#include "core/state_table.h"

namespace maorl {

struct RunStateConfig {
  int32_t n_step = 2;
  int32_t batch_size = 32;
};

// The step loop's bookkeeping. cell_visits counts rollout steps per start
// cell since the last heatmap (Figures 3.4b, 4.3b, 6.9 "state visitation").
// The pending_* arrays hold the last n_step
// (state, action, reward) triples of the current episode, from which n-step
// transitions (s_t, a_t, sum_i gamma^i r_{t+i}, s_{t+n}) are emitted (§4.2.3).
#define MAORL_RUN_STATE(X)                      \
  X(int64_t, episode, 1)                        \
  X(int64_t, global_step, 1)                    \
  X(int32_t, in_episode, 1)                     \
  X(float, obs, 3)                              \
  X(int64_t, episode_steps, 1)                  \
  X(double, episode_return, 1)                  \
  X(int32_t, episode_reason, 1)                 \
  X(double, loss_sum, 1)                        \
  X(int64_t, loss_count, 1)                     \
  X(int32_t, pending_count, 1)                  \
  X(float, pending_state, 3 * cfg.n_step)       \
  X(int32_t, pending_action, cfg.n_step)        \
  X(float, pending_reward, cfg.n_step)          \
  X(uint64_t, rng_explore, 4)                   \
  X(uint64_t, rng_minibatch, 4)                 \
  X(uint64_t, rng_eval_explore, 4)              \
  X(int64_t, cell_visits, 21 * 21)
MAORL_DECLARE_STATE(RunState, RunStateConfig, MAORL_RUN_STATE)

struct ReplayConfig {
  int64_t capacity = 10000;
};

// FIFO experience replay (the online and mborl agents) of n-step transitions.
#define MAORL_REPLAY_STATE(X)                \
  X(float, state, 3 * cfg.capacity)          \
  X(int32_t, action, cfg.capacity)           \
  X(float, reward, cfg.capacity)             \
  X(float, next_state, 3 * cfg.capacity)     \
  X(uint8_t, done, cfg.capacity)             \
  X(float, discount, cfg.capacity)           \
  X(int64_t, head, 1)                        \
  X(int64_t, size, 1)
MAORL_DECLARE_STATE(ReplayState, ReplayConfig, MAORL_REPLAY_STATE)

// Minibatch assembly buffers (scratch: rewritten every step).
struct MinibatchBuffers {
  float* state = nullptr;
  int32_t* action = nullptr;
  float* reward = nullptr;
  float* next_state = nullptr;
  uint8_t* done = nullptr;
  float* discount = nullptr;
  int64_t* index = nullptr;
  // Network inputs and outputs outside the minibatch also live in the arena:
  // Eigen's vectorised reductions peel a number of leading elements that
  // depends on the address, so a stack buffer could change the bits.
  float* obs = nullptr;
  float* q = nullptr;
};

// Per-episode diagnostics of the sampling regime (zero where not defined).
struct AgentDiagnostics {
  double mmd;                  // weighted MMD^2 between rollout window and sampling distribution (Eq. 3.7)
  int64_t nonzero_priorities;  // aligners: |{m : p_m > 0}|
  double max_priority;         // aligners: max p_m / C
  double goal_mass;            // probability that a draw is a goal (rewarding) transition
  int64_t ood_rows;            // OOD (HALT) rows stored
  int64_t halts;               // HALT transitions in this episode
};

// Components only the model-aligned agents use (learned MDP, aligner, NSA),
// defined in harness/agents/agents_maorl.cpp; the engine owns the object.
struct MaorlExtras;
// The offline baselines' parts (cql, bcq), defined in harness/agents/agents_baselines.cpp.
struct BaselineExtras;
struct AgentExtras {
  MaorlExtras* maorl = nullptr;
  BaselineExtras* baselines = nullptr;
};

}  // namespace maorl
