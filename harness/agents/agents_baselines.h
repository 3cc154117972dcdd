// The field's offline baselines as learners: cql (conservative Q-learning) and
// bcq (batch-constrained Q-learning), discrete forms (models/offline_baselines.h,
// docs/baselines.md). A learner is the gradient step on whatever minibatch the
// agent's buffer samples (run.learner, docs/decisions.md D84); the cql and bcq
// agents are offline with these learners -- paced by the true environment, a
// uniform minibatch of the static dataset every step, the same Double-DQN
// network and hyperparameters -- and differ from offline only in the gradient
// step (cql, bcq) and the greedy action (bcq).
#pragma once

#include "harness/agents/agents.h"
#include "models/offline_baselines.h"

namespace maorl {

// bcq's behaviour-cloning configuration as the engine derives it from the
// run configuration (exposed for tests and maorl plan).
BcConfig baselines_bc_config(const RunConfig& config, const DqnConfig& dqn);

Status baselines_plan(const Engine& e, MemoryPlan* plan);
Status baselines_init(Engine& e, bool fresh);
// The bcq learner's BcState (cql has no table of its own), for the engine's one list of tables.
void baselines_tables(const Engine& e, StateTableList* list);
void baselines_tables(Engine& e, StateTableList* list);
Status baselines_check_finite(const Engine& e);
void baselines_extras_destroy(BaselineExtras* extras);

DqnStepStats baselines_train_step(Engine& e, const DqnBatch& batch);
// bcq's greedy action at obs given q = Q_online(obs, .).
int32_t baselines_bcq_greedy_action(Engine& e, const float* obs, const float* q);

// Tests: bcq's behaviour-cloning state, workspace and log tau (nullptr / 0 for other learners).
const BcState* baselines_bc_state(const Engine& e);
BcWorkspace* baselines_bc_workspace(Engine& e);
float baselines_bcq_log_threshold(const Engine& e);
// Tests: the cql learner's regulariser weight per pose (cell * 4 + direction),
// nullptr unless cql.states weighs rows (D86).
const float* baselines_cql_pose_weights(const Engine& e);

}  // namespace maorl
