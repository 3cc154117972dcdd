#include "models/dqn.h"

#include <cstring>
#include <limits>

namespace maorl {

namespace {
int64_t buffer_bytes(int64_t floats) { return align_up(floats * (int64_t)sizeof(float), kArenaAlignment); }
}  // namespace

Status dqn_validate(const DqnConfig& cfg) {
  MAORL_TRY(mlp_validate(cfg.net));
  if (cfg.batch_size < 1) return Status::error("the DQN batch size is %d; it must be at least 1", cfg.batch_size);
  if (cfg.n_step < 1) return Status::error("the DQN n-step horizon is %d; it must be at least 1", cfg.n_step);
  if (cfg.target_sync_every < 1) {
    return Status::error("the DQN target sync interval is %lld gradient steps; it must be at least 1",
                         (long long)cfg.target_sync_every);
  }
  if (!(cfg.gamma >= 0.0 && cfg.gamma <= 1.0)) {
    return Status::error("the DQN discount gamma is %g; it must lie in [0, 1]", cfg.gamma);
  }
  if (!(cfg.adam.lr > 0.0) || !(cfg.adam.beta1 >= 0.0 && cfg.adam.beta1 < 1.0) ||
      !(cfg.adam.beta2 >= 0.0 && cfg.adam.beta2 < 1.0) || !(cfg.adam.eps > 0.0)) {
    return Status::error("the Adam settings (lr %g, beta1 %g, beta2 %g, eps %g) need lr > 0, 0 <= beta < 1, eps > 0",
                         cfg.adam.lr, cfg.adam.beta1, cfg.adam.beta2, cfg.adam.eps);
  }
  return Status::ok();
}

void dqn_init(const DqnConfig& cfg, DqnState& state, Rng& init_rng) {
  const int64_t count = mlp_param_count(cfg.net);
  MAORL_ASSERT(state.online_count == count && state.target_count == count);
  mlp_init(cfg.net, state.online, init_rng);
  std::memcpy(state.target, state.online, sizeof(float) * (size_t)count);
  std::memset(state.adam_m, 0, sizeof(float) * (size_t)count);
  std::memset(state.adam_v, 0, sizeof(float) * (size_t)count);
  state.adam_step[0] = 0;
  state.gradient_steps[0] = 0;
}

int64_t dqn_workspace_bytes(const DqnConfig& cfg) {
  const int64_t batch_by_actions = (int64_t)cfg.batch_size * cfg.net.output;
  return mlp_workspace_bytes(cfg.net, cfg.batch_size) * 2 + 4 * buffer_bytes(batch_by_actions) +
         buffer_bytes(cfg.batch_size) + buffer_bytes(mlp_param_count(cfg.net));
}

Status dqn_workspace_init(const DqnConfig& cfg, Arena& arena, DqnWorkspace* workspace) {
  MAORL_TRY(dqn_validate(cfg));
  *workspace = DqnWorkspace{};
  MAORL_TRY(mlp_workspace_init(cfg.net, cfg.batch_size, arena, &workspace->train));
  MAORL_TRY(mlp_workspace_init(cfg.net, cfg.batch_size, arena, &workspace->evaluate));
  const int64_t batch_by_actions = (int64_t)cfg.batch_size * cfg.net.output;
  MAORL_TRY(arena.allocate(batch_by_actions, &workspace->q));
  MAORL_TRY(arena.allocate(batch_by_actions, &workspace->q_online_next));
  MAORL_TRY(arena.allocate(batch_by_actions, &workspace->q_target_next));
  MAORL_TRY(arena.allocate(batch_by_actions, &workspace->grad_q));
  MAORL_TRY(arena.allocate(cfg.batch_size, &workspace->targets));
  MAORL_TRY(arena.allocate(mlp_param_count(cfg.net), &workspace->grads));
  return Status::ok();
}

int32_t argmax_action(const float* q, int32_t actions) {
  MAORL_ASSERT(actions >= 1);
  // A strict > keeps the first of equal values, like torch.argmax.
  int32_t best = 0;
  for (int32_t a = 1; a < actions; ++a) {
    if (q[a] > q[best]) best = a;
  }
  return best;
}

void dqn_targets(const DqnConfig& cfg, const DqnState& state, DqnWorkspace& workspace, const DqnBatch& batch,
                 float* targets_out) {
  MAORL_ASSERT(batch.size >= 1 && batch.size <= cfg.batch_size);
  const int32_t actions = cfg.net.output;
  // Neither forward is followed by a backward: this is the no-gradient part of the step.
  mlp_forward(cfg.net, state.online, batch.next_state, batch.size, workspace.evaluate, workspace.q_online_next);
  mlp_forward(cfg.net, state.target, batch.next_state, batch.size, workspace.evaluate, workspace.q_target_next);
  for (int32_t i = 0; i < batch.size; ++i) {
    // Double DQN: the online network selects, the target network evaluates.
    const int32_t best_next = argmax_action(workspace.q_online_next + (int64_t)i * actions, actions);
    const float q_next = workspace.q_target_next[(int64_t)i * actions + best_next];
    const float not_done = batch.done[i] != 0 ? 0.0f : 1.0f;
    targets_out[i] = batch.reward[i] + batch.bootstrap_discount[i] * q_next * not_done;
  }
}

float dqn_squared_error_grad_q(const DqnConfig& cfg, const DqnState& state, DqnWorkspace& workspace,
                               const DqnBatch& batch) {
  const int32_t actions = cfg.net.output;
  const int32_t size = batch.size;
  mlp_forward(cfg.net, state.online, batch.state, size, workspace.train, workspace.q);

  // L = (1/B) sum_i (Q(s_i, a_i) - y_i)^2, so dL/dQ(s_i, a_i) = 2 (Q(s_i, a_i) - y_i) / B
  // and every other output has zero gradient (the gather in PyTorch's q.gather(1, a)).
  std::memset(workspace.grad_q, 0, sizeof(float) * (size_t)size * (size_t)actions);
  const float inverse_size = 1.0f / (float)size;
  float squared_error_sum = 0.0f;
  for (int32_t i = 0; i < size; ++i) {
    const int32_t action = batch.action[i];
    MAORL_ASSERT(action >= 0 && action < actions);
    const float td_error = workspace.q[(int64_t)i * actions + action] - workspace.targets[i];
    squared_error_sum += td_error * td_error;
    workspace.grad_q[(int64_t)i * actions + action] = 2.0f * td_error * inverse_size;
  }
  return squared_error_sum * inverse_size;
}

float dqn_loss_gradient(const DqnConfig& cfg, const DqnState& state, DqnWorkspace& workspace, const DqnBatch& batch,
                        float* grad_params) {
  dqn_targets(cfg, state, workspace, batch, workspace.targets);
  const float loss = dqn_squared_error_grad_q(cfg, state, workspace, batch);
  mlp_backward(cfg.net, state.online, batch.size, workspace.train, workspace.grad_q, grad_params);
  return loss;
}

DqnStepStats dqn_apply_gradient(const DqnConfig& cfg, DqnState& state, DqnWorkspace& workspace) {
  const int64_t count = state.online_count;
  DqnStepStats stats{};
  // Appendix A.1: gradient clipping at norm 1 (a non-positive limit disables it).
  if (cfg.grad_clip_norm > 0.0f) {
    stats.grad_norm = clip_grad_norm(workspace.grads, count, cfg.grad_clip_norm);
  } else {
    stats.grad_norm = clip_grad_norm(workspace.grads, count, std::numeric_limits<float>::infinity());
  }
  state.adam_step[0] += 1;
  adam_step(cfg.adam, count, state.online, workspace.grads, state.adam_m, state.adam_v, state.adam_step[0]);
  state.gradient_steps[0] += 1;
  // Appendix A.1: hard target update every 1000 iterations, after the update of that iteration.
  stats.target_synced = state.gradient_steps[0] % cfg.target_sync_every == 0;
  if (stats.target_synced) std::memcpy(state.target, state.online, sizeof(float) * (size_t)count);
  return stats;
}

DqnStepStats dqn_train_step(const DqnConfig& cfg, DqnState& state, DqnWorkspace& workspace, const DqnBatch& batch) {
  const float loss = dqn_loss_gradient(cfg, state, workspace, batch, workspace.grads);
  DqnStepStats stats = dqn_apply_gradient(cfg, state, workspace);
  stats.loss = loss;
  return stats;
}

void dqn_q_values(const DqnConfig& cfg, const float* params, DqnWorkspace& workspace, const float* state,
                  float* q_out) {
  mlp_forward(cfg.net, params, state, 1, workspace.evaluate, q_out);
}

double linear_epsilon(double start, double end, int64_t episode, int64_t total_episodes) {
  if (episode <= 0) return start;
  if (episode >= total_episodes - 1) return end;
  const double fraction = (double)episode / (double)(total_episodes - 1);
  return start + (end - start) * fraction;
}

}  // namespace maorl
