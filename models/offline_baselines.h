// The field's offline baselines for discrete actions, built on the Double DQN
// of models/dqn.h (same network, targets, clipping, Adam and target sync):
//
// CQL (Kumar, Zhou, Tucker and Levine, NeurIPS 2020; d3rlpy DiscreteCQL):
//   L = L_DQN + alpha * (1/B) sum_i [ logsumexp_a Q(s_i, a) - Q(s_i, a_i) ]
//   dR/dQ(s_i, a) = (softmax_a Q(s_i, .) - onehot(a_i)) / B
// The regulariser pushes down the Q-values of every action in proportion to
// its softmax weight and pushes up the action of the data, so an action the
// dataset does not support at s cannot keep an optimistic value.
//
// BCQ, discrete (Fujimoto, Conti, Ghavamzadeh and Pineau 2019, "Benchmarking
// batch deep RL"; d3rlpy DiscreteBCQ): a behaviour-cloning network G(a|s)
// (softmax of its logits l(s)) trained by cross-entropy on the dataset's
// (s, a), plus a penalty beta * mean(l^2) on the raw logits (d3rlpy squares the
// normalised ones, log G: docs/baselines.md "d3rlpy parity"). Actions are limited
// to the set A_tau(s) = {a : G(a|s) / max_a' G(a'|s) > tau}; since the
// softmax normaliser cancels, a is allowed iff l_a(s) - max_a' l_a'(s) > log tau.
//   greedy action:  argmax over A_tau(s) of Q_online(s, a)
//   target:         y = r + gamma^k Q_target(s', a*) (1 - done),
//                   a* = argmax over A_tau(s') of Q_online(s', a)
//   Q loss:         the squared Bellman error of models/dqn.h with that y.
// The equations and the choices are in docs/baselines.md.
#pragma once

#include <cstdint>

#include "alloc/arena.h"
#include "core/rng.h"
#include "core/state_table.h"
#include "core/status.h"
#include "models/adam.h"
#include "models/dqn.h"
#include "models/mlp.h"

namespace maorl {

// ---- CQL ------------------------------------------------------------------------------

// The regulariser R = (1/B) sum_i w_i [logsumexp_a q_i(a) - q_i(a_i)] of a
// batch of Q-values (batch x actions, row-major), and, when grad_q is not
// null, grad_q += scale * dR/dq. w_i = row_weight[i], or 1 for every row when
// row_weight is null (d3rlpy's DiscreteCQL; the bits do not depend on which).
// The log-sum-exp is taken in double around the row's maximum (no overflow
// for any finite q) and rounded to float once.
float cql_regulariser(const float* q, const int32_t* action, int32_t batch, int32_t actions, float scale,
                      float* grad_q, const float* row_weight = nullptr);

struct CqlStepParts {
  float squared_error;  // L_DQN before the update
  float regulariser;    // R before the update
};

// L = L_DQN + alpha * R and dL/dtheta into grad_params (unclipped). With
// alpha = 0 every added term is an exact zero, so the gradient and the loss
// are the bits of dqn_loss_gradient.
// row_weight as in cql_regulariser (docs/decisions.md D86: cql.states).
float cql_loss_gradient(const DqnConfig& cfg, float alpha, const DqnState& state, DqnWorkspace& workspace,
                        const DqnBatch& batch, float* grad_params, CqlStepParts* parts, const float* row_weight = nullptr);

// cql_loss_gradient, then clipping, Adam and the target sync of dqn_train_step.
DqnStepStats cql_train_step(const DqnConfig& cfg, float alpha, DqnState& state, DqnWorkspace& workspace,
                            const DqnBatch& batch, const float* row_weight = nullptr);

// ---- BCQ: the behaviour-cloning network --------------------------------------------

struct BcConfig {
  MlpConfig net;  // input: the state; output: one logit per action
  AdamConfig adam;
  int32_t batch_size = 32;
  float beta = 0.5f;            // penalty beta * mean(l^2) on the raw logits
  float grad_clip_norm = 1.0f;  // global-norm clip of the BC gradient; <= 0 disables it
};

Status bc_validate(const BcConfig& cfg);

// The BC network's mutable state: its parameters, Adam's moments and step.
#define MAORL_BC_STATE(X)                    \
  X(float, params, mlp_param_count(cfg.net)) \
  X(float, adam_m, mlp_param_count(cfg.net)) \
  X(float, adam_v, mlp_param_count(cfg.net)) \
  X(int64_t, adam_step, 1)
MAORL_DECLARE_STATE(BcState, BcConfig, MAORL_BC_STATE)

// PyTorch nn.Linear initialisation of the parameters; zero moments and step.
void bc_init(const BcConfig& cfg, BcState& state, Rng& init_rng);

// Scratch (not state; rewritten before it is read).
struct BcWorkspace {
  MlpWorkspace train;     // forward on s, kept for the backward pass
  MlpWorkspace evaluate;  // no-gradient forwards (s' of a batch, one state)
  float* logits = nullptr;       // batch x actions, l(s) (scratch on the column path, models/offline_baselines.cpp)
  float* logits_next = nullptr;  // batch x actions, l(s')
  float* grad_logits = nullptr;  // batch x actions
  float* grads = nullptr;        // param_count
};

int64_t bc_workspace_bytes(const BcConfig& cfg);
Status bc_workspace_init(const BcConfig& cfg, Arena& arena, BcWorkspace* workspace);

// L_BC = (1/B) sum_i [ -log softmax(l(s_i))_{a_i} ] + beta * (1/(B A)) sum_{i,a} l_a(s_i)^2
// and dL_BC/dtheta into grad_params (unclipped).
float bc_loss_gradient(const BcConfig& cfg, const BcState& state, BcWorkspace& workspace, const float* states,
                       const int32_t* actions, int32_t size, float* grad_params);

// The BC gradient, clipping and one Adam step; L_BC before the update into
// *loss_out when it is not null (the value costs a log per row and nothing in
// the step needs it).
void bc_train_step(const BcConfig& cfg, BcState& state, BcWorkspace& workspace, const float* states,
                   const int32_t* actions, int32_t size, float* loss_out);

// ---- BCQ: the constrained argmax and the Q step -------------------------------------

// log tau as the comparison uses it (tau = 0 gives -infinity: every action allowed).
float bcq_log_threshold(double threshold);

// Whether action a is in A_tau(s): l_a - max l > log tau.
bool bcq_allowed(const float* logits, int32_t actions, int32_t a, float log_threshold);

// argmax of q over A_tau (lowest index on ties, like argmax_action). The
// action with the largest logit always qualifies (its difference is 0 >
// log tau for tau < 1), so the set is never empty.
int32_t bcq_constrained_argmax(const float* q, const float* logits, int32_t actions, float log_threshold);

// The BCQ targets y (size floats) with a* restricted to A_tau(s').
void bcq_targets(const DqnConfig& cfg, const DqnState& state, DqnWorkspace& workspace, const BcConfig& bc_cfg,
                 const BcState& bc, BcWorkspace& bc_workspace, float log_threshold, const DqnBatch& batch,
                 float* targets_out);

// One BCQ update: the Q step with the constrained targets (then clipping,
// Adam and the sync of dqn_train_step) and one BC step on the batch's
// (s, a). The Q targets use G before this step's BC update (as d3rlpy's
// joint loss does). *bc_loss receives L_BC when not null (computing it costs
// a log per row; the engine leaves it null and scans the BC weights once per
// episode instead).
DqnStepStats bcq_train_step(const DqnConfig& cfg, DqnState& state, DqnWorkspace& workspace, const BcConfig& bc_cfg,
                            BcState& bc, BcWorkspace& bc_workspace, float log_threshold, const DqnBatch& batch,
                            float* bc_loss);

}  // namespace maorl
