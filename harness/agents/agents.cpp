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
//
// Each agent is a family (its own state and hooks) and a buffer (where its
// minibatches come from), declared once in MAORL_AGENTS (D71). The hooks of
// engine_step look both up in the two tables below instead of switching on
// the agent; a hook a family does not have is a null pointer.

namespace {

Status plain_plan(const Engine&, MemoryPlan* plan) {
  plan->add("model", 0);
  plan->add("align", 0);
  return Status::ok();
}
void maorl_tables_const(const Engine& e, StateTableList* list) { maorl_agents_tables(e, list); }
void maorl_tables(Engine& e, StateTableList* list) { maorl_agents_tables(e, list); }
void learner_tables_const(const Engine& e, StateTableList* list) { baselines_tables(e, list); }
void learner_tables(Engine& e, StateTableList* list) { baselines_tables(e, list); }
// bcq acts greedily only among the actions its behaviour model supports
// (docs/baselines.md); dqn and cql act greedily on Q.
int32_t bcq_greedy_action(Engine& e, const float* obs, float* q) { return baselines_bcq_greedy_action(e, obs, q); }

struct FamilyHooks {
  Status (*plan)(const Engine&, MemoryPlan*);
  Status (*init)(Engine&, bool);
  void (*tables_const)(const Engine&, StateTableList*);
  void (*tables)(Engine&, StateTableList*);
  Status (*after_restore)(Engine&);
  void (*begin_episode)(Engine&, float*);
  void (*note_halt)(Engine&, const float*, int32_t, const float*);
  Status (*check_finite)(const Engine&);
  AgentDiagnostics (*end_episode)(Engine&);
};

constexpr FamilyHooks kPlainHooks{
    .plan = plain_plan,
    .init = nullptr,
    .tables_const = nullptr,
    .tables = nullptr,
    .after_restore = nullptr,
    .begin_episode = nullptr,
    .note_halt = nullptr,
    .check_finite = nullptr,
    .end_episode = nullptr,
};
constexpr FamilyHooks kMaorlHooks{
    .plan = maorl_agents_plan,
    .init = maorl_agents_init,
    .tables_const = maorl_tables_const,
    .tables = maorl_tables,
    .after_restore = maorl_agents_after_restore,
    .begin_episode = maorl_begin_episode,
    .note_halt = maorl_note_halt,
    .check_finite = maorl_check_finite,
    .end_episode = maorl_end_episode,
};

const FamilyHooks& family_hooks(const Engine& e) {
  switch (agent_family(e.agent)) {
    case AgentFamily::Plain: return kPlainHooks;
    case AgentFamily::Maorl: return kMaorlHooks;
  }
  return kPlainHooks;
}

// The gradient step on a sampled minibatch, whatever the sampler (D84): the
// learner's own state (bcq's behaviour-cloning network) comes after the
// family's in the model arena and in the list of tables. dqn has no hooks.
struct LearnerHooks {
  Status (*plan)(const Engine&, MemoryPlan*);
  Status (*init)(Engine&, bool);
  void (*tables_const)(const Engine&, StateTableList*);
  void (*tables)(Engine&, StateTableList*);
  int32_t (*greedy_action)(Engine&, const float*, float*);
  DqnStepStats (*train_step)(Engine&, const DqnBatch&);
  Status (*check_finite)(const Engine&);
};

constexpr LearnerHooks kDqnLearner{
    .plan = nullptr,
    .init = nullptr,
    .tables_const = nullptr,
    .tables = nullptr,
    .greedy_action = nullptr,
    .train_step = nullptr,
    .check_finite = nullptr,
};
constexpr LearnerHooks kCqlLearner{
    .plan = baselines_plan,
    .init = baselines_init,
    .tables_const = nullptr,
    .tables = nullptr,
    .greedy_action = nullptr,
    .train_step = baselines_train_step,
    .check_finite = nullptr,
};
constexpr LearnerHooks kBcqLearner{
    .plan = baselines_plan,
    .init = baselines_init,
    .tables_const = learner_tables_const,
    .tables = learner_tables,
    .greedy_action = bcq_greedy_action,
    .train_step = baselines_train_step,
    .check_finite = baselines_check_finite,
};

const LearnerHooks& learner_hooks(const Engine& e) {
  switch (e.learner) {
    case Learner::Dqn: return kDqnLearner;
    case Learner::Cql: return kCqlLearner;
    case Learner::Bcq: return kBcqLearner;
  }
  return kDqnLearner;
}

// The buffer an agent samples from: what a transition is stored into, how a
// minibatch is drawn, and its rows and mass for the diagnostics.
void replay_store(Engine& e, const TransitionRecord& t) { replay_push(e.replay, e.replay_cfg.capacity, t); }
// Paced by the true environment, never learns from it (docs/decisions.md D15).
void dataset_store(Engine&, const TransitionRecord&) {}

void replay_mass(const Engine& e, double* mass) {
  const int64_t size = e.replay.size[0];
  for (int64_t i = 0; i < size; ++i) {
    const int64_t slot = (e.replay.head[0] + i) % e.replay_cfg.capacity;
    add_cell_mass(e.replay.state + 3 * slot, 1.0 / (double)size, mass);
  }
}
void dataset_mass(const Engine& e, double* mass) {
  for (int64_t i = 0; i < e.dataset.count; ++i) add_cell_mass(e.dataset.state + 3 * i, 1.0 / (double)e.dataset.count, mass);
}

void add_probe_row(MmdProbe& probe, const float* s, int32_t a, const float* ns) {
  float row[7];
  std::memcpy(row, s, 3 * sizeof(float));
  row[3] = (float)a;
  std::memcpy(row + 4, ns, 3 * sizeof(float));
  mmd_probe_add(probe, row, 1.0);
}
void replay_rows(const Engine& e, MmdProbe& probe) {
  for (int64_t i = 0; i < e.replay.size[0]; ++i) {
    const int64_t slot = (e.replay.head[0] + i) % e.replay_cfg.capacity;
    add_probe_row(probe, e.replay.state + 3 * slot, e.replay.action[slot], e.replay.next_state + 3 * slot);
  }
}
void dataset_rows(const Engine& e, MmdProbe& probe) {
  for (int64_t i = 0; i < e.dataset.count; ++i) {
    add_probe_row(probe, e.dataset.state + 3 * i, e.dataset.action[i], e.dataset.next_state + 3 * i);
  }
}
// gradalign runs no probe: its MMD is the aligner's own objective
// (maorl_end_episode); of the aligned buffers only NSA's queue is probed.
void aligned_rows(const Engine& e, MmdProbe& probe) {
  if (e.agent == AgentKind::Nsa) maorl_nsa_buffer_rows(e, probe);
}

struct BufferHooks {
  void (*store)(Engine&, const TransitionRecord&);
  bool (*sample)(Engine&);
  void (*sampling_mass)(const Engine&, double*);
  void (*rows)(const Engine&, MmdProbe&);
};

constexpr BufferHooks kReplayBuffer{
    .store = replay_store,
    .sample = sample_replay_uniform,
    .sampling_mass = replay_mass,
    .rows = replay_rows,
};
constexpr BufferHooks kDatasetBuffer{
    .store = dataset_store,
    .sample = sample_dataset_uniform,
    .sampling_mass = dataset_mass,
    .rows = dataset_rows,
};
constexpr BufferHooks kAlignedBuffer{
    .store = maorl_store_transition,
    .sample = maorl_sample_minibatch,
    .sampling_mass = maorl_sampling_mass,
    .rows = aligned_rows,
};

const BufferHooks& buffer_hooks(const Engine& e) {
  switch (agent_buffer(e.agent)) {
    case AgentBuffer::Replay: return kReplayBuffer;
    case AgentBuffer::Dataset: return kDatasetBuffer;
    case AgentBuffer::Aligned: return kAlignedBuffer;
  }
  return kReplayBuffer;
}

}  // namespace

Status agents_plan(const Engine& e, MemoryPlan* plan) {
  MAORL_TRY(family_hooks(e).plan(e, plan));
  const LearnerHooks& l = learner_hooks(e);
  return l.plan != nullptr ? l.plan(e, plan) : Status::ok();
}

Status agents_init(Engine& e, bool fresh) {
  const FamilyHooks& h = family_hooks(e);
  if (h.init != nullptr) MAORL_TRY(h.init(e, fresh));
  const LearnerHooks& l = learner_hooks(e);
  return l.init != nullptr ? l.init(e, fresh) : Status::ok();
}

void agents_tables(const Engine& e, StateTableList* list) {
  const FamilyHooks& h = family_hooks(e);
  if (h.tables_const != nullptr) h.tables_const(e, list);
  const LearnerHooks& l = learner_hooks(e);
  if (l.tables_const != nullptr) l.tables_const(e, list);
}

void agents_tables(Engine& e, StateTableList* list) {
  const FamilyHooks& h = family_hooks(e);
  if (h.tables != nullptr) h.tables(e, list);
  const LearnerHooks& l = learner_hooks(e);
  if (l.tables != nullptr) l.tables(e, list);
}

Status agents_after_restore(Engine& e) {
  const FamilyHooks& h = family_hooks(e);
  return h.after_restore != nullptr ? h.after_restore(e) : Status::ok();
}

void agent_begin_episode(Engine& e, float obs_out[3]) {
  // Every agent's episode starts at the true start state with a random
  // direction (the start distribution is known, §3.5 v_pi(s_0)).
  gridworld_reset(e.env_cfg, e.train_env, obs_out);
  const FamilyHooks& h = family_hooks(e);
  if (h.begin_episode != nullptr) h.begin_episode(e, obs_out);
}

RolloutStep agent_rollout_step(Engine& e, const float obs[3], int32_t action) {
  if (e.uses_learned_mdp) return maorl_learned_step(e, obs, action);
  if (agent_family(e.agent) == AgentFamily::Maorl) {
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

void agent_store_transition(Engine& e, const TransitionRecord& t) { buffer_hooks(e).store(e, t); }

void agent_note_halt(Engine& e, const float state[3], int32_t action, const float next_state[3]) {
  const FamilyHooks& h = family_hooks(e);
  if (h.note_halt != nullptr) h.note_halt(e, state, action, next_state);
}

bool agent_sample_minibatch(Engine& e) { return buffer_hooks(e).sample(e); }

int32_t agent_greedy_action(Engine& e, const float* obs, float* q) {
  dqn_q_values(e.dqn_cfg, e.dqn.online, e.dqn_ws, obs, q);
  const LearnerHooks& l = learner_hooks(e);
  if (l.greedy_action != nullptr) return l.greedy_action(e, obs, q);
  return argmax_action(q, kNumActions);
}

DqnStepStats agent_train_step(Engine& e, const DqnBatch& batch) {
  const LearnerHooks& l = learner_hooks(e);
  if (l.train_step != nullptr) return l.train_step(e, batch);
  return dqn_train_step(e.dqn_cfg, e.dqn, e.dqn_ws, batch);
}

void add_cell_mass(const float* state, double weight, double* mass) {
  const int32_t cell = state_cell_index(state);
  if (cell >= 0) mass[cell] += weight;
}

void agent_sampling_mass(const Engine& e, double* mass) { buffer_hooks(e).sampling_mass(e, mass); }

void agent_buffer_rows(const Engine& e, MmdProbe& probe) { buffer_hooks(e).rows(e, probe); }

Status agents_check_finite(const Engine& e) {
  const FamilyHooks& h = family_hooks(e);
  if (h.check_finite != nullptr) MAORL_TRY(h.check_finite(e));
  const LearnerHooks& l = learner_hooks(e);
  return l.check_finite != nullptr ? l.check_finite(e) : Status::ok();
}

AgentDiagnostics agent_end_episode(Engine& e) {
  AgentDiagnostics d{};
  const FamilyHooks& h = family_hooks(e);
  if (h.end_episode != nullptr) d = h.end_episode(e);
  if (agent_learns_offline(e.agent)) {
    // Uniform sampling: the goal mass is the dataset's share of goal rows.
    int64_t goal_rows = 0;
    for (int64_t i = 0; i < e.dataset.count; ++i) goal_rows += e.dataset.end_reason[i] == (uint8_t)TerminalReason::Goal;
    d.goal_mass = e.dataset.count > 0 ? (double)goal_rows / (double)e.dataset.count : 0.0;
  }
  return d;
}

}  // namespace maorl
