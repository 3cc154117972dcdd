// The model-aligned agents (gradalign, nsa) and the model-based baseline
// (mborl): the learned uncertainty-penalised MDP (Chapter 5), gradient-based
// alignment (Algorithm 2 + 4 + 5) and NSA queue alignment (Algorithm 3).
#pragma once

#include "align/aligner.h"
#include "align/nsa.h"
#include "harness/agents/agents.h"

namespace maorl {

void copy_dataset_row(const Engine& e, int64_t row, MinibatchBuffers& b, int32_t i);

// The aligner's and NSA's settings from the run's (the run's binding table
// holds the defaults; tests/test_harness_defaults.cpp keeps the component
// structs' own defaults equal to them, docs/decisions.md D72).
AlignConfig align_config_from(const RunConfig& c, int64_t dataset_rows);
NsaConfig nsa_config_from(const RunConfig& c, int64_t dataset_rows);
Status maorl_agents_plan(const Engine& e, MemoryPlan* plan);
Status maorl_agents_init(Engine& e, bool fresh);
void maorl_agents_tables(const Engine& e, StateTableList* list);
void maorl_agents_tables(Engine& e, StateTableList* list);
Status maorl_agents_after_restore(Engine& e);
void maorl_begin_episode(Engine& e, float obs[3]);
RolloutStep maorl_learned_step(Engine& e, const float obs[3], int32_t action);
void maorl_store_transition(Engine& e, const TransitionRecord& t);
void maorl_note_halt(Engine& e, const float state[3], int32_t action, const float next_state[3]);
bool maorl_sample_minibatch(Engine& e);
AgentDiagnostics maorl_end_episode(Engine& e);
RolloutStep maorl_true_step_as_halt(Engine& e, RolloutStep step);
void maorl_extras_destroy(MaorlExtras* extras);
Status maorl_check_finite(const Engine& e);
void maorl_sampling_mass(const Engine& e, double* mass);
// The gradient aligner of a gradalign engine, or nullptr (maorl profile).
struct Aligner;
Aligner* maorl_aligner(Engine& e);
// The learned MDP of an engine that has one, or nullptr (tests, model maps).
struct LearnedModel;
LearnedModel* maorl_learned_model(Engine& e);
const LearnedModel* maorl_learned_model(const Engine& e);
// HALTs since the start of the run (0 for agents without a HALT rule).
int64_t maorl_halts_total(const Engine& e);
void maorl_nsa_buffer_rows(const Engine& e, MmdProbe& probe);

}  // namespace maorl
