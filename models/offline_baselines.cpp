#include "models/offline_baselines.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

namespace maorl {

namespace {
int64_t buffer_bytes(int64_t floats) { return align_up(floats * (int64_t)sizeof(float), kArenaAlignment); }

// The softmax of one row, in double around the row maximum. The
// exponentials are computed once per entry (they dominate the cost of the
// regulariser and of the BC loss; docs/performance.md) and kept for rows of up
// to kCachedActions entries; wider rows recompute them, with the same values.
constexpr int32_t kCachedActions = 8;
struct RowSoftmax {
  const float* x = nullptr;
  double max = 0.0;
  double sum = 0.0;  // sum_a exp(x_a - max), in [1, actions]
  double exps[kCachedActions] = {};
  bool cached = false;
  double log_sum_exp() const { return max + std::log(sum); }
  double probability(int32_t a) const { return (cached ? exps[a] : std::exp((double)x[a] - max)) / sum; }
};

void row_softmax(const float* x, int32_t actions, RowSoftmax* r) {
  r->x = x;
  r->max = (double)x[0];
  for (int32_t a = 1; a < actions; ++a) r->max = std::max(r->max, (double)x[a]);
  r->sum = 0.0;
  r->cached = actions <= kCachedActions;
  for (int32_t a = 0; a < actions; ++a) {
    const double e = std::exp((double)x[a] - r->max);
    if (r->cached) r->exps[a] = e;
    r->sum += e;
  }
}
}  // namespace

// ---- CQL ------------------------------------------------------------------------------

float cql_regulariser(const float* q, const int32_t* action, int32_t batch, int32_t actions, float scale,
                      float* grad_q, const float* row_weight) {
  double sum = 0.0;
  for (int32_t i = 0; i < batch; ++i) {
    const float* row = q + (int64_t)i * actions;
    const int32_t data_action = action[i];
    MAORL_ASSERT(data_action >= 0 && data_action < actions);
    // A row of weight 0 adds exact zeros; without weights no product is taken.
    const float weight = row_weight != nullptr ? row_weight[i] : 1.0f;
    if (weight == 0.0f) continue;
    RowSoftmax soft;
    row_softmax(row, actions, &soft);
    const double term = soft.log_sum_exp() - (double)row[data_action];
    sum += row_weight != nullptr ? (double)weight * term : term;
    if (grad_q == nullptr) continue;
    // d/dq_a [logsumexp q - q_{a_i}] = softmax(q)_a - [a == a_i]; the 1/B of
    // the batch mean and alpha are in `scale`.
    float* grad_row = grad_q + (int64_t)i * actions;
    const float row_scale = row_weight != nullptr ? scale * weight : scale;
    for (int32_t a = 0; a < actions; ++a) {
      const double d = soft.probability(a) - (a == data_action ? 1.0 : 0.0);
      grad_row[a] += row_scale * (float)d;
    }
  }
  return (float)(sum / (double)batch);
}

float cql_loss_gradient(const DqnConfig& cfg, float alpha, const DqnState& state, DqnWorkspace& workspace,
                        const DqnBatch& batch, float* grad_params, CqlStepParts* parts, const float* row_weight) {
  dqn_targets(cfg, state, workspace, batch, workspace.targets);
  const float squared_error = dqn_squared_error_grad_q(cfg, state, workspace, batch);
  // The regulariser acts on the same forward of s that the Bellman error used
  // (workspace.q), so one backward carries both (Kumar et al. 2020, Eq. 4 in
  // its discrete form, as d3rlpy's DiscreteCQL computes it).
  const float scale = alpha / (float)batch.size;
  const float regulariser = cql_regulariser(workspace.q, batch.action, batch.size, cfg.net.output, scale,
                                            workspace.grad_q, row_weight);
  mlp_backward(cfg.net, state.online, batch.size, workspace.train, workspace.grad_q, grad_params);
  if (parts != nullptr) *parts = CqlStepParts{squared_error, regulariser};
  return squared_error + alpha * regulariser;
}

DqnStepStats cql_train_step(const DqnConfig& cfg, float alpha, DqnState& state, DqnWorkspace& workspace,
                            const DqnBatch& batch, const float* row_weight) {
  const float loss = cql_loss_gradient(cfg, alpha, state, workspace, batch, workspace.grads, nullptr, row_weight);
  DqnStepStats stats = dqn_apply_gradient(cfg, state, workspace);
  stats.loss = loss;
  return stats;
}

// ---- BCQ: the behaviour-cloning network --------------------------------------------

Status bc_validate(const BcConfig& cfg) {
  MAORL_TRY(mlp_validate(cfg.net));
  if (cfg.batch_size < 1) return Status::error("the BC batch size is %d; it must be at least 1", cfg.batch_size);
  if (!(cfg.adam.lr > 0.0)) return Status::error("the BC learning rate is %g; it must be positive", cfg.adam.lr);
  if (!(cfg.beta >= 0.0f) || !std::isfinite(cfg.beta)) {
    return Status::error("the BC logit penalty is %g; it must be finite and >= 0", (double)cfg.beta);
  }
  return Status::ok();
}

void bc_init(const BcConfig& cfg, BcState& state, Rng& init_rng) {
  const int64_t count = mlp_param_count(cfg.net);
  MAORL_ASSERT(state.params_count == count);
  mlp_init(cfg.net, state.params, init_rng);
  std::memset(state.adam_m, 0, sizeof(float) * (size_t)count);
  std::memset(state.adam_v, 0, sizeof(float) * (size_t)count);
  state.adam_step[0] = 0;
}

int64_t bc_workspace_bytes(const BcConfig& cfg) {
  const int64_t batch_by_actions = (int64_t)cfg.batch_size * cfg.net.output;
  return mlp_workspace_bytes(cfg.net, cfg.batch_size) * 2 + 3 * buffer_bytes(batch_by_actions) +
         buffer_bytes(mlp_param_count(cfg.net));
}

Status bc_workspace_init(const BcConfig& cfg, Arena& arena, BcWorkspace* workspace) {
  MAORL_TRY(bc_validate(cfg));
  *workspace = BcWorkspace{};
  MAORL_TRY(mlp_workspace_init(cfg.net, cfg.batch_size, arena, &workspace->train));
  MAORL_TRY(mlp_workspace_init(cfg.net, cfg.batch_size, arena, &workspace->evaluate));
  const int64_t batch_by_actions = (int64_t)cfg.batch_size * cfg.net.output;
  MAORL_TRY(arena.allocate(batch_by_actions, &workspace->logits));
  MAORL_TRY(arena.allocate(batch_by_actions, &workspace->logits_next));
  MAORL_TRY(arena.allocate(batch_by_actions, &workspace->grad_logits));
  MAORL_TRY(arena.allocate(mlp_param_count(cfg.net), &workspace->grads));
  return Status::ok();
}

// The BC gradient (and, when loss_out is not null, L_BC). The softmax is
// float32 with Eigen's vectorised exp over the whole batch at once: a scalar
// double exp per entry made the BC step cost as much as the Q step
// (docs/performance.md). Eigen's exp follows the instruction-set level, like
// every other vectorised kernel here (docs/architecture.md).
static void bc_gradient(const BcConfig& cfg, const BcState& state, BcWorkspace& workspace, const float* states,
                        const int32_t* actions, int32_t size, float* grad_params, float* loss_out) {
  MAORL_ASSERT(size >= 1 && size <= cfg.batch_size);
  const int32_t n = cfg.net.output;
  const int64_t entries = (int64_t)size * n;
  mlp_forward(cfg.net, state.params, states, size, workspace.train, workspace.logits);
  // grad_logits <- exp(l - max_row l), then softmax and the gradient in place.
  for (int32_t i = 0; i < size; ++i) {
    const float* row = workspace.logits + (int64_t)i * n;
    float max_logit = row[0];
    for (int32_t a = 1; a < n; ++a) max_logit = std::max(max_logit, row[a]);
    float* out = workspace.grad_logits + (int64_t)i * n;
    for (int32_t a = 0; a < n; ++a) out[a] = row[a] - max_logit;
  }
  Eigen::Map<Eigen::ArrayXf, Eigen::Aligned64> shifted(workspace.grad_logits, entries);
  if (loss_out != nullptr) {
    // -log softmax(l)_{a_i} = log sum_a exp(l_a - max) - (l_{a_i} - max), before exp overwrites the shifts.
    double cross_entropy = 0.0, squares = 0.0;
    for (int32_t i = 0; i < size; ++i) {
      const float* shift_row = workspace.grad_logits + (int64_t)i * n;
      double sum = 0.0;
      for (int32_t a = 0; a < n; ++a) sum += std::exp((double)shift_row[a]);
      cross_entropy += std::log(sum) - (double)shift_row[actions[i]];
    }
    for (int64_t k = 0; k < entries; ++k) squares += (double)workspace.logits[k] * (double)workspace.logits[k];
    *loss_out = (float)(cross_entropy / (double)size + (double)cfg.beta * squares / (double)entries);
  }
  shifted = shifted.exp();
  const float inverse_size = 1.0f / (float)size;
  const float penalty = 2.0f * cfg.beta / (float)entries;
  for (int32_t i = 0; i < size; ++i) {
    const float* row = workspace.logits + (int64_t)i * n;
    float* grad_row = workspace.grad_logits + (int64_t)i * n;
    const int32_t data_action = actions[i];
    MAORL_ASSERT(data_action >= 0 && data_action < n);
    float sum = 0.0f;
    for (int32_t a = 0; a < n; ++a) sum += grad_row[a];
    const float inverse_sum = 1.0f / sum;
    for (int32_t a = 0; a < n; ++a) {
      // d/dl_a of -log softmax(l)_{a_i} is softmax(l)_a - [a == a_i];
      // d/dl_a of beta * mean(l^2) is 2 beta l_a / (B A).
      const float p = grad_row[a] * inverse_sum;
      grad_row[a] = (p - (a == data_action ? 1.0f : 0.0f)) * inverse_size + penalty * row[a];
    }
  }
  mlp_backward(cfg.net, state.params, size, workspace.train, workspace.grad_logits, grad_params);
}

// The BC gradient without the loss value, on the feature-major logits the
// forward leaves in its workspace (actions x size), so every loop runs along
// the batch and vectorises, where bc_gradient's rows are only 3 actions
// long (D80). Every entry goes through the same IEEE operations in the same
// order as in bc_gradient: the row maximum by std::max from action 0, the
// shift, Eigen's exp, the sum from 0 in action order, one division, the same
// gradient expression. Eigen's vectorised exp gives each entry the same bits
// wherever it sits in a packet, but an entry past the last whole packet
// takes the scalar exp, so this path is used only when there is no such
// entry (size x actions a whole number of packets) and bc_gradient runs
// otherwise. Bc.StepIsTheSameWithAndWithoutTheLossValue checks the two agree.
static bool bc_gradient_by_columns(const BcConfig& cfg, const BcState& state, BcWorkspace& workspace,
                                   const float* states, const int32_t* actions, int32_t size, float* grad_params) {
  const int32_t n = cfg.net.output;
  const int64_t entries = (int64_t)size * n;
  if (entries % Eigen::internal::packet_traits<float>::size != 0) return false;
  for (int32_t i = 0; i < size; ++i) MAORL_ASSERT(actions[i] >= 0 && actions[i] < n);
  mlp_forward(cfg.net, state.params, states, size, workspace.train, workspace.logits);
  const float* logits = workspace.train.pre_activation[cfg.net.hidden_layers];  // n x size
  // workspace.logits (the sample-major copy) is not read on this path: it
  // holds the exponentials, then the gradient, feature-major; grad_logits
  // holds one value per column until the gradient is stored into it.
  float* column = workspace.grad_logits;
  float* values = workspace.logits;
  for (int32_t i = 0; i < size; ++i) column[i] = logits[i];
  for (int32_t a = 1; a < n; ++a) {
    const float* row = logits + (int64_t)a * size;
    for (int32_t i = 0; i < size; ++i) column[i] = std::max(column[i], row[i]);
  }
  for (int32_t a = 0; a < n; ++a) {
    const float* row = logits + (int64_t)a * size;
    float* out = values + (int64_t)a * size;
    for (int32_t i = 0; i < size; ++i) out[i] = row[i] - column[i];
  }
  Eigen::Map<Eigen::ArrayXf, Eigen::Aligned64> shifted(values, entries);
  shifted = shifted.exp();
  for (int32_t i = 0; i < size; ++i) column[i] = 0.0f;
  for (int32_t a = 0; a < n; ++a) {
    const float* row = values + (int64_t)a * size;
    for (int32_t i = 0; i < size; ++i) column[i] += row[i];
  }
  for (int32_t i = 0; i < size; ++i) column[i] = 1.0f / column[i];
  const float inverse_size = 1.0f / (float)size;
  const float penalty = 2.0f * cfg.beta / (float)entries;
  for (int32_t a = 0; a < n; ++a) {
    const float* row = logits + (int64_t)a * size;
    float* out = values + (int64_t)a * size;
    for (int32_t i = 0; i < size; ++i) {
      const float p = out[i] * column[i];
      out[i] = (p - (a == actions[i] ? 1.0f : 0.0f)) * inverse_size + penalty * row[i];
    }
  }
  for (int32_t a = 0; a < n; ++a) {
    for (int32_t i = 0; i < size; ++i) workspace.grad_logits[(int64_t)i * n + a] = values[(int64_t)a * size + i];
  }
  mlp_backward(cfg.net, state.params, size, workspace.train, workspace.grad_logits, grad_params);
  return true;
}

float bc_loss_gradient(const BcConfig& cfg, const BcState& state, BcWorkspace& workspace, const float* states,
                       const int32_t* actions, int32_t size, float* grad_params) {
  float loss = 0.0f;
  bc_gradient(cfg, state, workspace, states, actions, size, grad_params, &loss);
  return loss;
}

void bc_train_step(const BcConfig& cfg, BcState& state, BcWorkspace& workspace, const float* states,
                   const int32_t* actions, int32_t size, float* loss_out) {
  const int64_t count = state.params_count;
  if (loss_out != nullptr || !bc_gradient_by_columns(cfg, state, workspace, states, actions, size, workspace.grads)) {
    bc_gradient(cfg, state, workspace, states, actions, size, workspace.grads, loss_out);
  }
  clip_grad_norm(workspace.grads, count,
                 cfg.grad_clip_norm > 0.0f ? cfg.grad_clip_norm : std::numeric_limits<float>::infinity());
  state.adam_step[0] += 1;
  adam_step(cfg.adam, count, state.params, workspace.grads, state.adam_m, state.adam_v, state.adam_step[0]);
}

// ---- BCQ: the constrained argmax and the Q step -------------------------------------

float bcq_log_threshold(double threshold) {
  if (!(threshold > 0.0)) return -std::numeric_limits<float>::infinity();
  return (float)std::log(threshold);
}

bool bcq_allowed(const float* logits, int32_t actions, int32_t a, float log_threshold) {
  float max_logit = logits[0];
  for (int32_t b = 1; b < actions; ++b) max_logit = std::max(max_logit, logits[b]);
  // G(a|s) / max G = exp(l_a - max l): the ratio test in the log domain, which
  // cannot underflow to 0 for a large logit gap the way exp() would.
  return logits[a] - max_logit > log_threshold;
}

int32_t bcq_constrained_argmax(const float* q, const float* logits, int32_t actions, float log_threshold) {
  MAORL_ASSERT(actions >= 1);
  float max_logit = logits[0];
  for (int32_t b = 1; b < actions; ++b) max_logit = std::max(max_logit, logits[b]);
  // Branch-free: whether an action is allowed and whether it beats the best
  // so far depend on the data (perf put this loop at 5% of a whole BCQ run,
  // D80). The selection is the same.
  int32_t best = -1;
  float best_q = 0.0f;
  for (int32_t a = 0; a < actions; ++a) {
    const bool allowed = logits[a] - max_logit > log_threshold;
    // A strict > keeps the first of equal values, as argmax_action does.
    const bool take = allowed && (best < 0 || q[a] > best_q);
    best = take ? a : best;
    best_q = take ? q[a] : best_q;
  }
  // Only a NaN logit leaves the set empty; the fault checks report it, and
  // the unconstrained argmax keeps the step defined meanwhile.
  return best >= 0 ? best : argmax_action(q, actions);
}

void bcq_targets(const DqnConfig& cfg, const DqnState& state, DqnWorkspace& workspace, const BcConfig& bc_cfg,
                 const BcState& bc, BcWorkspace& bc_workspace, float log_threshold, const DqnBatch& batch,
                 float* targets_out) {
  MAORL_ASSERT(batch.size >= 1 && batch.size <= cfg.batch_size && batch.size <= bc_cfg.batch_size);
  MAORL_ASSERT(bc_cfg.net.output == cfg.net.output);
  const int32_t actions = cfg.net.output;
  mlp_forward(cfg.net, state.online, batch.next_state, batch.size, workspace.evaluate, workspace.q_online_next);
  mlp_forward(cfg.net, state.target, batch.next_state, batch.size, workspace.evaluate, workspace.q_target_next);
  mlp_forward(bc_cfg.net, bc.params, batch.next_state, batch.size, bc_workspace.evaluate, bc_workspace.logits_next);
  for (int32_t i = 0; i < batch.size; ++i) {
    // Double DQN with the batch constraint: the online network selects among
    // the actions G supports at s', the target network evaluates.
    const int32_t best_next = bcq_constrained_argmax(workspace.q_online_next + (int64_t)i * actions,
                                                     bc_workspace.logits_next + (int64_t)i * actions, actions,
                                                     log_threshold);
    const float q_next = workspace.q_target_next[(int64_t)i * actions + best_next];
    const float not_done = batch.done[i] != 0 ? 0.0f : 1.0f;
    targets_out[i] = batch.reward[i] + batch.bootstrap_discount[i] * q_next * not_done;
  }
}

DqnStepStats bcq_train_step(const DqnConfig& cfg, DqnState& state, DqnWorkspace& workspace, const BcConfig& bc_cfg,
                            BcState& bc, BcWorkspace& bc_workspace, float log_threshold, const DqnBatch& batch,
                            float* bc_loss) {
  bcq_targets(cfg, state, workspace, bc_cfg, bc, bc_workspace, log_threshold, batch, workspace.targets);
  const float loss = dqn_squared_error_grad_q(cfg, state, workspace, batch);
  mlp_backward(cfg.net, state.online, batch.size, workspace.train, workspace.grad_q, workspace.grads);
  DqnStepStats stats = dqn_apply_gradient(cfg, state, workspace);
  stats.loss = loss;
  bc_train_step(bc_cfg, bc, bc_workspace, batch.state, batch.action, batch.size, bc_loss);
  return stats;
}

}  // namespace maorl
