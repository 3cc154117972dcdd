// Double DQN (van Hasselt, Guez and Silver, 2016) with n-step returns: the
// value learner shared by every agent (report §2.1, Appendix A.1).
//
// One gradient step, as Algorithm 2 calls it:
//   a*  = argmax_a Q_online(s', a)                          (action selection: online network)
//   y   = r + discount * Q_target(s', a*) * (1 - done)      (evaluation: target network)
//   L   = mean over the batch of (Q_online(s, a) - y)^2     (squared Bellman error, PyTorch MSELoss)
//   g   = dL/dtheta, clipped to global norm <= 1, Adam step
//   every target_sync_every gradient steps: target <- online (hard copy)
// where discount = gamma^k for a k-step transition (k = n_step, or fewer when
// the sequence was cut by a truncation), supplied per transition by the
// caller, which also builds the k-step discounted reward r.
//
// The targets y are computed with the target network and the online
// network's argmax only; no gradient flows through them (the equivalent of
// PyTorch's torch.no_grad() around the target computation).
#pragma once

#include <cstdint>

#include "alloc/arena.h"
#include "core/rng.h"
#include "core/state_table.h"
#include "core/status.h"
#include "models/adam.h"
#include "models/mlp.h"

namespace maorl {

struct DqnConfig {
  MlpConfig net;
  AdamConfig adam;
  int32_t batch_size = 32;
  double gamma = 0.98;  // used by the caller to build n-step rewards and bootstrap discounts
  int32_t n_step = 2;
  float grad_clip_norm = 1.0f;
  int64_t target_sync_every = 1000;
};

Status dqn_validate(const DqnConfig& cfg);

// The DQN's mutable state: both networks, Adam's moments and the counters.
// adam_step is the number of Adam updates applied (PyTorch's state['step']);
// gradient_steps is the number of dqn_train_step calls. They are equal in a
// plain run but are kept apart so that an agent may, for example, reset the
// optimiser without changing the target-sync schedule.
#define MAORL_DQN_STATE(X)                   \
  X(float, online, mlp_param_count(cfg.net)) \
  X(float, target, mlp_param_count(cfg.net)) \
  X(float, adam_m, mlp_param_count(cfg.net)) \
  X(float, adam_v, mlp_param_count(cfg.net)) \
  X(int64_t, adam_step, 1)                   \
  X(int64_t, gradient_steps, 1)
MAORL_DECLARE_STATE(DqnState, DqnConfig, MAORL_DQN_STATE)

// Initialises the online network as PyTorch's nn.Linear does (mlp_init),
// copies it to the target network, and zeroes the moments and counters.
void dqn_init(const DqnConfig& cfg, DqnState& state, Rng& init_rng);

// A minibatch of n-step transitions, row-major (one transition per row).
struct DqnBatch {
  const float* state = nullptr;               // size x net.input
  const int32_t* action = nullptr;            // size, in [0, net.output)
  const float* reward = nullptr;              // size, discounted k-step reward sum_{i<k} gamma^i r_i
  const float* next_state = nullptr;          // size x net.input, the state k steps later
  const uint8_t* done = nullptr;              // size, 1 when the sequence ended in a terminal state
  const float* bootstrap_discount = nullptr;  // size, gamma^k
  int32_t size = 0;                           // 1 .. batch_size
};

// Scratch for one gradient step; not state (fully overwritten every step).
struct DqnWorkspace {
  MlpWorkspace train;     // online forward on s, kept for the backward pass
  MlpWorkspace evaluate;  // no-gradient forwards: online and target on s', single-state Q-values
  float* q = nullptr;              // batch x actions, Q_online(s, .)
  float* q_online_next = nullptr;  // batch x actions, Q_online(s', .)
  float* q_target_next = nullptr;  // batch x actions, Q_target(s', .)
  float* targets = nullptr;        // batch, y
  float* grad_q = nullptr;         // batch x actions, dL/dQ_online(s, .)
  float* grads = nullptr;          // param_count, dL/dtheta
};

int64_t dqn_workspace_bytes(const DqnConfig& cfg);
Status dqn_workspace_init(const DqnConfig& cfg, Arena& arena, DqnWorkspace* workspace);

struct DqnStepStats {
  float loss;           // the squared Bellman error before the update
  float grad_norm;      // the global gradient norm before clipping
  bool target_synced;   // whether this step copied online -> target
};

// One Double-DQN gradient step (the sequence in the header comment).
DqnStepStats dqn_train_step(const DqnConfig& cfg, DqnState& state, DqnWorkspace& workspace, const DqnBatch& batch);

// The Double-DQN targets y for a batch (size floats), from the current networks.
void dqn_targets(const DqnConfig& cfg, const DqnState& state, DqnWorkspace& workspace, const DqnBatch& batch,
                 float* targets_out);

// The loss L of a batch at the current online parameters and dL/dtheta
// (written to grad_params, param_count floats, unclipped). dqn_train_step is
// this followed by clipping, Adam and the target sync.
float dqn_loss_gradient(const DqnConfig& cfg, const DqnState& state, DqnWorkspace& workspace, const DqnBatch& batch,
                        float* grad_params);

// The pieces the offline baselines (models/offline_baselines.h) reuse; the
// three calls in order are dqn_loss_gradient + dqn_apply_gradient = dqn_train_step.
// Forward of the online network on batch.state into workspace.q and the
// squared-error part of dL/dQ into workspace.grad_q (zero off the data
// action), from the targets already in workspace.targets. Returns that loss.
float dqn_squared_error_grad_q(const DqnConfig& cfg, const DqnState& state, DqnWorkspace& workspace,
                               const DqnBatch& batch);
// Clips workspace.grads, takes the Adam step on the online network and
// syncs the target when due (stats.loss is left 0 for the caller to fill).
DqnStepStats dqn_apply_gradient(const DqnConfig& cfg, DqnState& state, DqnWorkspace& workspace);

// Q(s, .) of one state (net.input floats) under `params` (online or target).
void dqn_q_values(const DqnConfig& cfg, const float* params, DqnWorkspace& workspace, const float* state,
                  float* q_out);

// The greedy action: the index of the largest Q-value, the LOWEST index on
// ties (like torch.argmax and numpy.argmax). A NaN is never preferred over
// an earlier number.
int32_t argmax_action(const float* q, int32_t actions);

// Epsilon of the linear exploration schedule (Appendix A.1: 0.7 -> 0.05 on
// v0, 0.6 -> 0.05 on v1): `start` at episode 0, `end` at episode
// total_episodes - 1, linear in between, `end` after it. With a single
// episode (total_episodes <= 1) it is `start`.
double linear_epsilon(double start, double end, int64_t episode, int64_t total_episodes);

}  // namespace maorl
