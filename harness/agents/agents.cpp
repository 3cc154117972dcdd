#include "harness/agents/agents.h"

#include <cmath>
#include <cstring>

#include "core/rng.h"
#include "harness/agents/agents_baselines.h"
#include "harness/agents/agents_maorl.h"
#include "harness/io/minari.h"

namespace maorl {

// ---- the offline dataset ------------------------------------------------------------

int64_t agents_dataset_plan_bytes(const Engine& e) {
  if (e.dataset_file_rows >= 0) return dataset_plan_bytes_for_rows(e.dataset_file_rows);
  return dataset_plan_bytes(e.env_cfg.layout, e.dataset_cfg);
}

Status agents_load_dataset(const Engine& e, Arena& arena, Dataset* out) {
  if (e.dataset_file_rows < 0) return generate_dataset(e.env_cfg, e.dataset_cfg, arena, out);
  MAORL_TRY(dataset_file_read(e.config.dataset.path, e.config.dataset.n_step, e.config.dqn.gamma, arena, out)
                .with_context("dataset.path"));
  if (out->count != e.dataset_file_rows) {
    return Status::error("dataset.path: '%s' changed while the run started (%lld rows, then %lld)", e.config.dataset.path,
                         (long long)e.dataset_file_rows, (long long)out->count);
  }
  if (out->count == 0) return Status::error("dataset.path: '%s' holds no transitions", e.config.dataset.path);
  return Status::ok();
}

// ---- shared pieces ----------------------------------------------------------------

// Steps the true GridWorld (online, offline pacing, and the true-MDP variants).
static RolloutStep true_env_step(Engine& e, int32_t action) {
  const StepResult s = gridworld_step(e.env_cfg, e.train_env, action);
  RolloutStep out;
  std::memcpy(out.next_state, s.obs, sizeof(out.next_state));
  out.reward = s.reward;
  out.terminal = s.terminal;
  out.halt = false;
  out.reason = s.reason;
  return out;
}

static void replay_push(ReplayState& replay, int64_t capacity, const TransitionRecord& t) {
  const int64_t slot = (replay.head[0] + replay.size[0]) % capacity;
  std::memcpy(replay.state + 3 * slot, t.state, 3 * sizeof(float));
  replay.action[slot] = t.action;
  replay.reward[slot] = t.reward;
  std::memcpy(replay.next_state + 3 * slot, t.next_state, 3 * sizeof(float));
  replay.done[slot] = t.done ? 1 : 0;
  replay.discount[slot] = t.discount;
  if (replay.size[0] < capacity) {
    replay.size[0] += 1;
  } else {
    replay.head[0] = (replay.head[0] + 1) % capacity;  // FIFO: the oldest transition is overwritten
  }
}

static void copy_replay_row(const ReplayState& replay, int64_t slot, MinibatchBuffers& b, int32_t i) {
  std::memcpy(b.state + 3 * i, replay.state + 3 * slot, 3 * sizeof(float));
  b.action[i] = replay.action[slot];
  b.reward[i] = replay.reward[slot];
  std::memcpy(b.next_state + 3 * i, replay.next_state + 3 * slot, 3 * sizeof(float));
  b.done[i] = replay.done[slot];
  b.discount[i] = replay.discount[slot];
}

void copy_dataset_row(const Engine& e, int64_t row, MinibatchBuffers& b, int32_t i) {
  const Dataset& d = e.dataset;
  std::memcpy(b.state + 3 * i, d.state + 3 * row, 3 * sizeof(float));
  b.action[i] = d.action[row];
  b.reward[i] = d.reward[row];
  std::memcpy(b.next_state + 3 * i, d.next_state + 3 * row, 3 * sizeof(float));
  b.done[i] = d.done[row];
  // A k-step dataset row bootstraps with gamma^k (k < n only when it terminated).
  float discount = 1.0f;
  for (int32_t s = 0; s < d.steps[row]; ++s) discount *= (float)e.dqn_cfg.gamma;
  b.discount[i] = discount;
  b.index[i] = row;
}

// Uniform replay sampling (DQN): each of the batch draws is independent.
static bool sample_replay_uniform(Engine& e) {
  const int64_t size = e.replay.size[0];
  if (size < e.config.dqn.learning_starts || size < e.dqn_cfg.batch_size) return false;
  Rng rng;
  std::memcpy(rng.s, e.run.rng_minibatch, sizeof(rng.s));
  for (int32_t i = 0; i < e.dqn_cfg.batch_size; ++i) {
    const int64_t slot = (e.replay.head[0] + (int64_t)rng.uniform_u64((uint64_t)size)) % e.replay_cfg.capacity;
    copy_replay_row(e.replay, slot, e.batch, i);
    e.batch.index[i] = slot;
  }
  std::memcpy(e.run.rng_minibatch, rng.s, sizeof(rng.s));
  return true;
}

// Naive offline DQN (§3.1, §6.1.1): uniform over the static dataset.
static bool sample_dataset_uniform(Engine& e) {
  Rng rng;
  std::memcpy(rng.s, e.run.rng_minibatch, sizeof(rng.s));
  for (int32_t i = 0; i < e.dqn_cfg.batch_size; ++i) {
    copy_dataset_row(e, (int64_t)rng.uniform_u64((uint64_t)e.dataset.count), e.batch, i);
  }
  std::memcpy(e.run.rng_minibatch, rng.s, sizeof(rng.s));
  return true;
}

// ---- hooks --------------------------------------------------------------------------

static bool is_maorl_family(AgentKind kind) {
  return kind == AgentKind::GradAlign || kind == AgentKind::Nsa || kind == AgentKind::Mborl;
}

static bool is_baseline(AgentKind kind) { return kind == AgentKind::Cql || kind == AgentKind::Bcq; }

Status agents_plan(const Engine& e, MemoryPlan* plan) {
  if (is_maorl_family(e.agent)) return maorl_agents_plan(e, plan);
  if (is_baseline(e.agent)) return baselines_plan(e, plan);
  plan->add("model", 0);
  plan->add("align", 0);
  return Status::ok();
}

Status agents_init(Engine& e, bool fresh) {
  if (is_maorl_family(e.agent)) return maorl_agents_init(e, fresh);
  if (is_baseline(e.agent)) return baselines_init(e, fresh);
  return Status::ok();
}

void agents_tables(const Engine& e, StateTableList* list) {
  if (is_maorl_family(e.agent)) maorl_agents_tables(e, list);
  if (is_baseline(e.agent)) baselines_tables(e, list);
}

void agents_tables(Engine& e, StateTableList* list) {
  if (is_maorl_family(e.agent)) maorl_agents_tables(e, list);
  if (is_baseline(e.agent)) baselines_tables(e, list);
}

Status agents_after_restore(Engine& e) { return is_maorl_family(e.agent) ? maorl_agents_after_restore(e) : Status::ok(); }

void agent_begin_episode(Engine& e, float obs_out[3]) {
  // Every agent's episode starts at the true start state with a random
  // direction (the start distribution is known, §3.5 v_pi(s_0)).
  gridworld_reset(e.env_cfg, e.train_env, obs_out);
  if (is_maorl_family(e.agent)) maorl_begin_episode(e, obs_out);
}

RolloutStep agent_rollout_step(Engine& e, const float obs[3], int32_t action) {
  if (e.uses_learned_mdp) return maorl_learned_step(e, obs, action);
  if (is_maorl_family(e.agent)) {
    const RolloutStep step = maorl_true_step_as_halt(e, true_env_step(e, action));
    if (step.halt && !e.config.sngp.halt_ends_episode) {
      // The OOD move is not executed (Algorithm 2, line 8): the true
      // environment goes back to the pose it had before it.
      e.train_env.x[0] = (int32_t)obs[0] + 10;
      e.train_env.y[0] = (int32_t)obs[1] + 10;
      e.train_env.dir[0] = (int32_t)obs[2] + 1;
    }
    return step;
  }
  return true_env_step(e, action);
}

void agent_store_transition(Engine& e, const TransitionRecord& t) {
  switch (e.agent) {
    case AgentKind::Online:
    case AgentKind::Mborl: replay_push(e.replay, e.replay_cfg.capacity, t); break;
    case AgentKind::Offline:
    case AgentKind::Cql:
    case AgentKind::Bcq: break;  // paced by the true environment, never learns from it (docs/decisions.md D15)
    case AgentKind::GradAlign:
    case AgentKind::Nsa: maorl_store_transition(e, t); break;
  }
}

void agent_note_halt(Engine& e, const float state[3], int32_t action, const float next_state[3]) {
  if (is_maorl_family(e.agent)) maorl_note_halt(e, state, action, next_state);
}

bool agent_sample_minibatch(Engine& e) {
  switch (e.agent) {
    case AgentKind::Online:
    case AgentKind::Mborl: return sample_replay_uniform(e);
    case AgentKind::Offline:
    case AgentKind::Cql:
    case AgentKind::Bcq: return sample_dataset_uniform(e);
    case AgentKind::GradAlign:
    case AgentKind::Nsa: return maorl_sample_minibatch(e);
  }
  return false;
}

int32_t agent_greedy_action(Engine& e, const float* obs, float* q) {
  dqn_q_values(e.dqn_cfg, e.dqn.online, e.dqn_ws, obs, q);
  if (e.agent == AgentKind::Bcq) return baselines_bcq_greedy_action(e, obs, q);
  return argmax_action(q, kNumActions);
}

DqnStepStats agent_train_step(Engine& e, const DqnBatch& batch) {
  if (is_baseline(e.agent)) return baselines_train_step(e, batch);
  return dqn_train_step(e.dqn_cfg, e.dqn, e.dqn_ws, batch);
}

void add_cell_mass(const float* state, double weight, double* mass) {
  const int32_t cell = state_cell_index(state);
  if (cell >= 0) mass[cell] += weight;
}

void agent_sampling_mass(const Engine& e, double* mass) {
  if (e.agent == AgentKind::Online || e.agent == AgentKind::Mborl) {
    const int64_t size = e.replay.size[0];
    for (int64_t i = 0; i < size; ++i) {
      const int64_t slot = (e.replay.head[0] + i) % e.replay_cfg.capacity;
      add_cell_mass(e.replay.state + 3 * slot, 1.0 / (double)size, mass);
    }
  } else if (agent_learns_offline(e.agent)) {
    for (int64_t i = 0; i < e.dataset.count; ++i) add_cell_mass(e.dataset.state + 3 * i, 1.0 / (double)e.dataset.count, mass);
  } else {
    maorl_sampling_mass(e, mass);
  }
}

void agent_buffer_rows(const Engine& e, MmdProbe& probe) {
  float row[7];
  auto add = [&](const float* s, int32_t a, const float* ns) {
    std::memcpy(row, s, 3 * sizeof(float));
    row[3] = (float)a;
    std::memcpy(row + 4, ns, 3 * sizeof(float));
    mmd_probe_add(probe, row, 1.0);
  };
  if (e.agent == AgentKind::Online || e.agent == AgentKind::Mborl) {
    for (int64_t i = 0; i < e.replay.size[0]; ++i) {
      const int64_t slot = (e.replay.head[0] + i) % e.replay_cfg.capacity;
      add(e.replay.state + 3 * slot, e.replay.action[slot], e.replay.next_state + 3 * slot);
    }
  } else if (agent_learns_offline(e.agent)) {
    for (int64_t i = 0; i < e.dataset.count; ++i) add(e.dataset.state + 3 * i, e.dataset.action[i], e.dataset.next_state + 3 * i);
  } else if (e.agent == AgentKind::Nsa) {
    maorl_nsa_buffer_rows(e, probe);
  }
}

Status agents_check_finite(const Engine& e) {
  if (is_baseline(e.agent)) return baselines_check_finite(e);
  return is_maorl_family(e.agent) ? maorl_check_finite(e) : Status::ok();
}

AgentDiagnostics agent_end_episode(Engine& e) {
  AgentDiagnostics d{};
  if (is_maorl_family(e.agent)) d = maorl_end_episode(e);
  if (agent_learns_offline(e.agent)) {
    // Uniform sampling: the goal mass is the dataset's share of goal rows.
    int64_t goal_rows = 0;
    for (int64_t i = 0; i < e.dataset.count; ++i) goal_rows += e.dataset.end_reason[i] == (uint8_t)TerminalReason::Goal;
    d.goal_mass = e.dataset.count > 0 ? (double)goal_rows / (double)e.dataset.count : 0.0;
  }
  return d;
}

}  // namespace maorl
