// The resolved configuration of one run: every hyperparameter of every
// component, declared once in a binding table (run_config.cpp) that drives
// the TOML reader, the command-line overrides, the resolved config written
// into the run folder and the config hash a snapshot carries.
#pragma once

#include <cstdint>
#include <cstdio>

#include "core/config.h"
#include "core/status.h"

namespace maorl {

// Every agent once: X(enum member, name, family, buffer, learner). The
// AgentKind enum (engine.h), the names, the run.agent choice list, the
// sweep's --agents check (docs/decisions.md D48) and the agents' hook tables
// (harness/agents/agents.cpp, D71) all come from this list. The family owns
// the agent's own state and hooks: Plain (none) or Maorl (learned model,
// aligner or NSA queue: harness/agents/agents_maorl.cpp). The buffer is what
// its minibatches are drawn from: Replay (FIFO of its own rollouts), Dataset
// (uniform over the static dataset) or Aligned (the MAORL sampling mechanism
// g). The learner is the gradient step an agent takes unless run.learner
// names another (MAORL_LEARNERS, docs/decisions.md D84): cql and bcq are the
// names of offline with the cql and bcq learners.
#define MAORL_AGENTS(X)                                \
  X(Online, "online", Plain, Replay, Dqn)              \
  X(Offline, "offline", Plain, Dataset, Dqn)           \
  X(GradAlign, "gradalign", Maorl, Aligned, Dqn)       \
  X(Nsa, "nsa", Maorl, Aligned, Dqn)                   \
  X(Mborl, "mborl", Maorl, Replay, Dqn)                \
  X(Cql, "cql", Plain, Dataset, Cql)                   \
  X(Bcq, "bcq", Plain, Dataset, Bcq)

// Every learner once: X(enum member, name). The gradient step on a sampled
// minibatch (harness/agents/agents.cpp, agents_baselines.cpp): dqn (Double DQN, Appendix
// A), cql (Double DQN + alpha times the CQL regulariser) and bcq (Q step with
// targets over the behaviour model's actions, plus a behaviour-cloning step);
// docs/baselines.md. run.learner = auto is the agent's own.
#define MAORL_LEARNERS(X) \
  X(Dqn, "dqn")           \
  X(Cql, "cql")           \
  X(Bcq, "bcq")

#define MAORL_LEARNER_NAME(member, name) name,
// "auto" (the agent's own learner), then the learners in list order, then nullptr.
inline constexpr const char* kLearnerChoices[] = {"auto", MAORL_LEARNERS(MAORL_LEARNER_NAME) nullptr};
#undef MAORL_LEARNER_NAME
#define MAORL_LEARNER_NAME_CONSTANT(member, name) inline constexpr const char* kLearnerName##member = name;
MAORL_LEARNERS(MAORL_LEARNER_NAME_CONSTANT)
#undef MAORL_LEARNER_NAME_CONSTANT

#define MAORL_AGENT_NAME(member, name, family, buffer, learner) name,
// The agents' names in list order, then nullptr (a choice list).
inline constexpr const char* kAgentNames[] = {MAORL_AGENTS(MAORL_AGENT_NAME) nullptr};
#undef MAORL_AGENT_NAME
inline constexpr int kAgentCount = (int)(sizeof(kAgentNames) / sizeof(kAgentNames[0])) - 1;
#define MAORL_AGENT_OWN_LEARNER(member, name, family, buffer, learner) kLearnerName##learner,
// Each agent's own learner by name, in list order (what run.learner = auto means).
inline constexpr const char* kAgentOwnLearnerNames[] = {MAORL_AGENTS(MAORL_AGENT_OWN_LEARNER)};
#undef MAORL_AGENT_OWN_LEARNER

inline constexpr int kNameCapacity = 32;
inline constexpr int kPathCapacity = 1024;

struct RunSettings {
  char env[kPathCapacity] = "v0";  // "v0", "v1" or a map file
  char agent[kNameCapacity] = "gradalign";
  // The gradient step (MAORL_LEARNERS); auto = the agent's own (D84).
  char learner[kNameCapacity] = "auto";
  int64_t seed = 0;
  int32_t episodes = 300;
  int64_t snapshot_every = 0;  // steps; 0 = only the final snapshot
  double eval_epsilon = 0.05;
  int32_t heatmap_every = 50;  // episodes between heatmaps of sampling mass and visitation; 0 = none
};

struct EnvSettings {
  char reward_mode[kNameCapacity] = "small";
  double step_penalty = -0.005;
  double wall_penalty = 0.0;
  int32_t max_steps = 1764;
};

struct DatasetSettings {
  int32_t n_step = 2;
  bool deduplicate = true;
  bool exclude_lava_neighbours = false;
  // The two quirks of the report author's dataset (docs/decisions.md D47),
  // for the naive offline baseline: rows that start on the goal cell, and
  // n-step rows whose last action terminates keep done = 0 (they bootstrap).
  bool goal_start_rows = false;
  bool bootstrap_last_step = false;
  // A dataset file (the engine's CSV, or a Minari file or folder) that the
  // offline-family agents learn from instead of the generated dataset; empty
  // = generate it (docs/dataset_format.md "Runs on a dataset file").
  char path[kPathCapacity] = "";
  // A dataset of the named suite (harness/io/dataset_names.h, D85): empty =
  // dataset.path or the generated dataset; exhaustive = the generated one;
  // the others are read from <suite>/gridworld-<layout>/<name>-v0, which
  // maorl run, plan and sweep write there when it is missing.
  char name[kNameCapacity] = "";
  char suite[kPathCapacity] = "datasets";
};

struct DqnSettings {
  int32_t hidden = 32;
  int32_t hidden_layers = 1;
  double lr = 1e-3;
  int32_t batch_size = 32;
  double gamma = 0.98;
  double grad_clip_norm = 1.0;
  int64_t target_sync_every = 1000;
  double epsilon_start = 0.7;
  double epsilon_end = 0.05;
  int64_t replay_capacity = 10000;
  int64_t learning_starts = 32;  // replay agents sample once this many transitions are stored
};

struct SngpSettings {
  int32_t hidden = 128;
  int32_t features = 1024;
  int32_t epochs = 300;
  double lr = 1e-3;
  int32_t batch_size = 64;
  double ridge = 1e-6;
  double halt_threshold = 0.5;
  double halt_penalty = -1.764;
  bool snap_to_lattice = true;
  // Tuned for GridWorld (docs/sngp.md "HALT quality"): with the report's
  // settings no threshold separates lava moves from in-distribution ones;
  // a fixed isometric input layer at input_scale 1.5 with the exact beta
  // refit separates them on every seed measured (0-7, v0 and v1).
  double input_scale = 1.5;
  bool refit_beta = true;
  double variance_quantile = 1.0;
  bool normalise_input_layer = true;
  double spectral_c = 0.9;
  bool train_input_layer = false;
  char model_path[kPathCapacity] = "";  // empty: train at init from the run seed
  // Folder of the content-addressed model cache (docs/decisions.md D88);
  // empty: no cache. Not hashed: a cached fit is the fit, bit for bit.
  char model_cache[kPathCapacity] = "";
  // A predicted state that no dataset row starts from HALTs (our rule on top
  // of Eq. 5.3); false leaves the SNGP variance as the only detector.
  bool halt_unknown_states = true;
  // true: a HALT ends the episode (§4.1 "a terminal HALT state"); false:
  // Algorithm 2 lines 7-11 read literally, the agent stays at s_cur (the
  // default since the held-out confirmation, docs/decisions.md D76).
  bool halt_ends_episode = false;
};

struct AlignSettings {
  char rollout_mdp[kNameCapacity] = "learned";  // learned | true
  // 0.5: neighbouring lattice transitions get k = exp(-2) = 0.14, close to
  // the hard-alignment limit of §4.3.4, and each kernel row keeps about 20
  // entries, so one align step costs under 1 ms on v0 (docs/alignment.md).
  double lengthscale = 0.5;
  double truncation = 1e-3;
  int32_t iterations = 3;
  double tolerance = 0.0;
  double reward_boost = 10.0;  // §4.3.7's boost; 10 since D76 (1 = none)
  double gamma_dup = 0.05;
  int64_t ood_capacity = 4096;
  int64_t ring_capacity = 10000;
  double uniform_mix = 0.0;  // probability floor: sample uniformly with this probability
  double priority_floor = 0.0;  // lower bound p_i >= priority_floor * C / M inside the projection (D89)
  bool prefill_ood = false;
  char optimizer[kNameCapacity] = "pgd";  // adam | pgd | solve (align/aligner.h); pgd since D76
  int32_t solve_iterations_max = 200;      // cap of the solve optimiser per step
  char rollout_mass[kNameCapacity] = "ones";  // ones: p_pi = 1 per row; match: sum p_pi = C
  // The HALT's own rollout row enters X after its OOD row enters Y, so it
  // credits b_z at once (Algorithm 5 leaves the order open).
  bool ood_initial_credit = false;
  // Realign every this many steps (docs/decisions.md D87); in between the
  // minibatches are drawn from the last priorities. 1 = every step (Algorithm 4).
  int32_t every = 1;
};

struct NsaSettings {
  char rollout_mdp[kNameCapacity] = "true";
  double tolerance = 0.5;
  int64_t queue_capacity = 10000;
};

// The offline baselines (models/offline_baselines.h, docs/baselines.md).
struct CqlSettings {
  double alpha = 1.0;  // weight of the CQL regulariser (d3rlpy's default)
  // The minibatch rows the regulariser acts on (docs/decisions.md D86): all
  // (d3rlpy's DiscreteCQL); missing_actions, the rows whose state the dataset
  // holds with fewer than all actions; action_entropy, every row weighted by
  // how far the data's actions at its state are from uniform.
  char states[kNameCapacity] = "all";
};

struct BcqSettings {
  double threshold = 0.3;  // tau: a is allowed when G(a|s) / max G > tau (d3rlpy's action_flexibility)
  int32_t hidden = 32;     // BC network width (its depth is dqn.hidden_layers)
  double lr = 1e-3;        // BC network Adam learning rate
  double beta = 0.5;       // penalty beta * mean(l^2) on the raw logits (d3rlpy's squares log G: docs/baselines.md)
};

struct RunConfig {
  RunSettings run;
  EnvSettings env;
  DatasetSettings dataset;
  DqnSettings dqn;
  SngpSettings sngp;
  AlignSettings align;
  NsaSettings nsa;
  CqlSettings cql;
  BcqSettings bcq;
};

// The binding table over one RunConfig instance.
inline constexpr int kMaxRunBindings = 80;
struct RunConfigBindings {
  ConfigBinding items[kMaxRunBindings];
  int count = 0;
};
void bind_run_config(RunConfig* config, RunConfigBindings* out);

// Defaults that depend on the layout (docs/decisions.md D3, D9, D32): step penalty, epsilon
// start, replay capacity, HALT threshold.
void apply_layout_defaults(RunConfig* config);

bool agent_uses_learned_model(const RunConfig& config);

// Resolves a configuration from the command line of `run`, `plan` and
// `profile`: flags --env --agent --seed --episodes --config --snapshot-every
// and --set table.key=value; the TOML file (if any) is applied after the
// layout defaults and before the flags. Unknown flags are errors.
struct RunCommandLine {
  RunConfig config;
  char out_dir[kPathCapacity] = "";
  int64_t profile_steps = 2000;
  char trace_path[kPathCapacity] = "";
  bool profile = false;  // `maorl run --profile`
};
Status parse_run_command_line(int argc, char** argv, const char* command, RunCommandLine* out);

// The checks that involve more than one key (each key's own range is in the
// binding table). The command line, engine_plan and engine_init all apply it,
// so a configuration from a file or a snapshot is held to the same rules.
inline constexpr int kSngpInputs = 4;  // (x, y, direction, action)
Status run_config_validate(const RunConfig& config);

// Writes the resolved configuration as TOML; returns bytes or -1.
int64_t write_run_config_toml(const RunConfig& config, char* out, size_t capacity);
uint64_t run_config_hash(const RunConfig& config);
Status parse_run_config_toml(const char* text, size_t length, const char* source, RunConfig* out);

// A Markdown table of every key with its type, range, value in `config`
// and meaning (docs/configuration.md is generated from it).
void print_config_reference(const RunConfig& config, FILE* out);

}  // namespace maorl
