// The agents: what differs between online, offline, gradalign, nsa and mborl
// is (1) the MDP the rollout steps in and (2) where the minibatch comes from
// (docs/decisions.md D15); the learner (run.learner, D84) chooses (3) the
// gradient step and, for bcq, (4) the greedy action, for any of them
// (docs/baselines.md). engine_step() calls these hooks in the order of
// Algorithm 2; each agent's implementation reads like its algorithm box.
#pragma once

#include "core/hash.h"
#include "core/snapshot.h"
#include "harness/engine/engine.h"

namespace maorl {

struct RolloutStep {
  float next_state[3];
  float reward;
  bool terminal;  // no bootstrap past this transition
  bool halt;      // the learned MDP's OOD detector fired (Eq. 5.2)
  TerminalReason reason;
};

// An n-step transition assembled from the rollout (s, a, R, s', done, gamma^k).
struct TransitionRecord {
  float state[3];
  int32_t action;
  float reward;
  float next_state[3];
  bool done;
  float discount;
  int32_t steps;
};

// The offline dataset of a run: read from config.dataset.path when it is set
// (CSV or Minari, harness/io/minari.h), generated from the true GridWorld
// otherwise; and the arena bytes that takes.
int64_t agents_dataset_plan_bytes(const Engine& engine);
Status agents_load_dataset(const Engine& engine, Arena& arena, Dataset* out);

Status agents_plan(const Engine& engine, MemoryPlan* plan);
Status agents_init(Engine& engine, bool fresh);
// Appends the agent's own state tables to the engine's list (engine_tables).
void agents_tables(const Engine& engine, StateTableList* list);
void agents_tables(Engine& engine, StateTableList* list);
Status agents_after_restore(Engine& engine);

void agent_begin_episode(Engine& engine, float obs_out[3]);
RolloutStep agent_rollout_step(Engine& engine, const float obs[3], int32_t action);
void agent_store_transition(Engine& engine, const TransitionRecord& transition);
void agent_note_halt(Engine& engine, const float state[3], int32_t action, const float next_state[3]);
bool agent_sample_minibatch(Engine& engine);
// The greedy action at obs (q receives Q_online(obs, .)): argmax_a Q, or for
// the bcq learner the argmax over the actions its behaviour model supports.
int32_t agent_greedy_action(Engine& engine, const float* obs, float* q);
// One gradient step on the sampled minibatch: the learner's (Double DQN, cql or bcq).
DqnStepStats agent_train_step(Engine& engine, const DqnBatch& batch);
AgentDiagnostics agent_end_episode(Engine& engine);
// Non-finite priorities or model values, as an error naming the component.
Status agents_check_finite(const Engine& engine);
// Adds the sampling distribution's mass per start cell into mass[21 * 21].
void agent_sampling_mass(const Engine& engine, double* mass);
// mass[cell of state] += weight (states off the grid are dropped).
void add_cell_mass(const float* state, double weight, double* mass);
// Adds the agent's buffer (what it samples from) to the probe's B side.
void agent_buffer_rows(const Engine& engine, MmdProbe& probe);

}  // namespace maorl
