// The engine: everything one run needs, split the MuJoCo way into a constant
// part (configuration, layout, dataset, trained model) and the mutable state
// tables that a snapshot holds and the state hash covers. A step is
// engine_step(Engine&): act -> step the rollout MDP -> store / select
// transitions -> sample a minibatch -> gradient step -> target sync. Agents
// differ only in their rollout MDP and their sampling regime (docs/decisions.md D15).
#pragma once

#include <cstdint>

#include "alloc/arena.h"
#include "core/hash.h"
#include "core/snapshot.h"
#include "core/state_table.h"
#include "core/state_table_list.h"
#include "env/dataset.h"
#include "env/gridworld.h"
#include "harness/engine/agent_state.h"
#include "align/mmd_probe.h"
#include "harness/engine/run_config.h"
#include "models/dqn.h"

namespace maorl {

#define MAORL_AGENT_ENUM(member, name, family, buffer, learner) member,
enum class AgentKind : int32_t { MAORL_AGENTS(MAORL_AGENT_ENUM) };
#undef MAORL_AGENT_ENUM
#define MAORL_LEARNER_ENUM(member, name) member,
enum class Learner : int32_t { MAORL_LEARNERS(MAORL_LEARNER_ENUM) };
#undef MAORL_LEARNER_ENUM

// An agent's family, buffer and own learner, from MAORL_AGENTS (see there).
enum class AgentFamily : uint8_t { Plain, Maorl };
enum class AgentBuffer : uint8_t { Replay, Dataset, Aligned };
#define MAORL_AGENT_FAMILY(member, name, family, buffer, learner) AgentFamily::family,
inline constexpr AgentFamily kAgentFamilies[] = {MAORL_AGENTS(MAORL_AGENT_FAMILY)};
#undef MAORL_AGENT_FAMILY
#define MAORL_AGENT_BUFFER(member, name, family, buffer, learner) AgentBuffer::buffer,
inline constexpr AgentBuffer kAgentBuffers[] = {MAORL_AGENTS(MAORL_AGENT_BUFFER)};
#undef MAORL_AGENT_BUFFER
#define MAORL_AGENT_LEARNER(member, name, family, buffer, learner) Learner::learner,
inline constexpr Learner kAgentLearners[] = {MAORL_AGENTS(MAORL_AGENT_LEARNER)};
#undef MAORL_AGENT_LEARNER
inline AgentFamily agent_family(AgentKind kind) { return kAgentFamilies[(int)kind]; }
inline AgentBuffer agent_buffer(AgentKind kind) { return kAgentBuffers[(int)kind]; }
inline Learner agent_own_learner(AgentKind kind) { return kAgentLearners[(int)kind]; }
// offline, cql and bcq: paced by the true environment, learning only from the
// static dataset, uniformly (docs/decisions.md D15, docs/baselines.md).
inline bool agent_learns_offline(AgentKind kind) { return agent_buffer(kind) == AgentBuffer::Dataset; }
const char* agent_name(AgentKind kind);
// The learner of a run: run.learner, or the agent's own for auto
// (run_config_validate refuses a learner that contradicts cql or bcq).
Learner run_learner(const RunConfig& config, AgentKind agent);
// False for a name that is not in MAORL_AGENTS.
bool parse_agent(const char* name, AgentKind* kind);
const char* terminal_reason_name(TerminalReason reason);

// What one evaluation rollout in the true environment measured (§6.1.3, docs/decisions.md D12).
struct EvalResult {
  double episode_return;
  int64_t length;
  TerminalReason reason;
  int32_t distance_to_goal;
};

// One row of metrics.csv (written after every training episode).
struct EpisodeMetrics {
  int64_t episode;  // 1-based: the number of training episodes completed
  int64_t steps;    // training steps in this episode
  int64_t global_step;
  double train_return;
  TerminalReason train_reason;
  EvalResult greedy;
  EvalResult explore;  // one rollout with epsilon = run.eval_epsilon
  double epsilon;
  double mean_loss;
  uint64_t state_hash;
  AgentDiagnostics diagnostics;
  bool heatmap_ready;  // this episode's heatmap is in Engine::heatmap_*
};

// Profiling only (maorl run --profile, docs/performance.md "Whole run"): the
// phases of a whole run. The engine and the run driver call the hook at the
// start and end of each phase when it is set; the clock is read inside the
// hook (harness/cli/cmd_run.cpp), never by the engine, and nothing flows back, so
// a run's state is the same with and without it.
enum class RunPhase : int32_t {
  kPlan = 0,        // engine_plan: the memory plan (generates the dataset and sizes K_YY in a scratch arena)
  kDataset,         // the static dataset
  kSngpFit,         // the learned model: one-step data, SNGP fit (or model file load)
  kModelTable,      // the frozen model tabulated at the lattice inputs
  kAlignerInit,     // aligner plan + init (K_YY build) or the NSA index
  kPrefill,         // §6.1.5 OOD prefill
  kAct,             // epsilon-greedy action (Q-values of the online network)
  kRolloutStep,     // one step of the rollout MDP, the HALT check included
  kStore,           // n-step rows into the agent (aligner push: kernel row, linear term)
  kSample,          // the agent's sampling: align step (PGD, projection, table) and the minibatch draws
  kDqnUpdate,       // one Double-DQN gradient step
  kEvaluation,      // the greedy and epsilon evaluation rollouts in the true environment
  kMmdProbe,        // end-of-episode MMD and sampling diagnostics
  kEpisodeChecks,   // the once-per-episode finite scans of weights and priorities
  kHeatmaps,        // heatmap maps (engine) and files (driver)
  kStateHash,       // the state hash of every metrics row
  kSnapshots,       // snapshot files (driver)
  kMetricsIo,       // metrics.csv rows and summary.json (driver)
  kCount,
};
struct RunPhaseHook {
  void (*mark)(void* context, RunPhase phase, bool begin) = nullptr;
  void* context = nullptr;
};
// Marks one phase for the lifetime of the scope; a no-op without a hook.
class RunPhaseScope {
 public:
  RunPhaseScope(const RunPhaseHook* hook, RunPhase phase) : hook_(hook), phase_(phase) {
    if (hook_ != nullptr) hook_->mark(hook_->context, phase_, true);
  }
  ~RunPhaseScope() {
    if (hook_ != nullptr) hook_->mark(hook_->context, phase_, false);
  }
  RunPhaseScope(const RunPhaseScope&) = delete;
  RunPhaseScope& operator=(const RunPhaseScope&) = delete;

 private:
  const RunPhaseHook* hook_;
  RunPhase phase_;
};

// Output only (the dataset suite's replay file, harness/cli/dataset_suite.cpp):
// called by engine_step with every training transition of the rollout MDP as
// it happened, before it is stored. Nothing flows back into the run.
struct StepObserver {
  void (*observe)(void* context, const float* obs, int32_t action, float reward, const float* next_obs, bool terminal,
                  bool truncated) = nullptr;
  void* context = nullptr;
};

// The run's arenas, one per component, in plan order: X(member, what it
// holds). Each is named by its member in the memory plan (`maorl plan`), and
// init, the plan check and the tests iterate this list, never a copy of it.
#define MAORL_ARENAS(X)                                                        \
  X(run, "run state, minibatch buffers, rollout bookkeeping")                  \
  X(env, "both environments")                                                  \
  X(dataset, "the static dataset")                                             \
  X(dqn, "networks, Adam moments, workspaces")                                 \
  X(replay, "FIFO replay / NSA queue")                                         \
  X(model, "SNGP dynamics (and reward) model; bcq's behaviour-cloning network") \
  X(align, "the gradient aligner")

struct ArenaSet {
#define MAORL_ARENA_MEMBER(member, what) Arena member;
  MAORL_ARENAS(MAORL_ARENA_MEMBER)
#undef MAORL_ARENA_MEMBER
  // Every arena, in the list's order.
  template <typename F>
  void for_each(F&& f) const {
#define MAORL_ARENA_VISIT(member, what) f(#member, member);
    MAORL_ARENAS(MAORL_ARENA_VISIT)
#undef MAORL_ARENA_VISIT
  }
  template <typename F>
  void for_each(F&& f) {
#define MAORL_ARENA_VISIT(member, what) f(#member, member);
    MAORL_ARENAS(MAORL_ARENA_VISIT)
#undef MAORL_ARENA_VISIT
  }
};

struct Engine {
  // ---- constant for the whole run ----
  RunConfig config;
  AgentKind agent = AgentKind::Online;
  Learner learner = Learner::Dqn;  // the gradient step (resolve_learner)
  uint64_t config_hash = 0;
  GridWorldConfig env_cfg;
  DatasetConfig dataset_cfg;
  DqnConfig dqn_cfg;
  RunStateConfig run_cfg;
  ReplayConfig replay_cfg;
  Dataset dataset;  // what the offline-family agents learn from
  // Rows of config.dataset.path for this n_step (-1: the dataset is generated).
  int64_t dataset_file_rows = -1;
  // XXH3 of a file dataset's rows (every field), mixed into the state hash;
  // 0 and left out when the dataset is generated from the configuration.
  uint64_t dataset_hash = 0;
  bool uses_learned_mdp = false;
  // Rows the learned model's one-step data is planned for (-1: no learned
  // model): the generated bound, or the one-step transitions of
  // config.dataset.path (learned_model_data_rows, docs/decisions.md D73).
  int64_t model_data_rows = -1;
  AgentExtras extras;  // learned model and aligners (agent_state.h)

  // ---- mutable state: each a state table, all in the snapshot and hash ----
  RunState run;
  GridWorldState train_env;
  GridWorldState eval_env;
  DqnState dqn;
  ReplayState replay;

  // ---- scratch, fully rewritten before it is read every step ----
  DqnWorkspace dqn_ws;
  MinibatchBuffers batch;
  // The greedy evaluation's trajectory and the Figure 3.11 MMD probe
  // (agents other than gradalign, whose aligner has its own MMD).
  float* greedy_states = nullptr;   // (max_steps + 1) x 3
  int32_t* greedy_actions = nullptr;  // max_steps
  int64_t greedy_length = 0;
  MmdProbe mmd_probe;
  bool has_mmd_probe = false;

  ArenaSet arenas;
  MemoryPlan plan;

  // Profiling only: set before engine_init to time the init phases too.
  const RunPhaseHook* phase_hook = nullptr;
  // Output only: every training transition (StepObserver).
  const StepObserver* step_observer = nullptr;

  // Set by engine_step when a number went non-finite (docs/decisions.md D35 numeric
  // faults); the driver stops the run and points at the last good snapshot.
  Status fault;

  // Every run.heatmap_every episodes: per start cell (index y * 21 + x) the
  // probability that a minibatch draw starts there, and the share of rollout
  // steps since the previous heatmap (Figures 3.4, 3.5, 4.3, 6.9). Output
  // only: the state they derive from is in the tables.
  double heatmap_mass[kGridSize * kGridSize] = {};
  double heatmap_visits[kGridSize * kGridSize] = {};

  Engine() = default;
  ~Engine();
  Engine(const Engine&) = delete;
  Engine& operator=(const Engine&) = delete;
};

// Computes what every component will allocate, from the configuration alone.
// The rows the learned model's one-step data is planned for, -1 without a
// learned model (Engine::model_data_rows): `maorl plan` prints it beside the
// model arena, which it sizes.
Status engine_model_data_rows(const RunConfig& config, int64_t* rows);

// The generated dataset's configuration. The naive offline baseline (and
// cql, bcq: the same dataset) has the penalised lava transitions (§6.1.1,
// include_lava_actions); the MAORL agents must discover OOD moves
// themselves (§5.2.2).
DatasetConfig dataset_config_from(const RunConfig& config, bool include_lava_actions);
Status engine_plan(const RunConfig& config, MemoryPlan* plan);

// Builds the engine: arenas, layout, dataset, networks. When `fresh` is true
// the state is initialised from the run seed (and a learned model trained if
// the agent needs one and none is configured); when false the caller restores
// every state table from a snapshot next.
Status engine_init(const RunConfig& config, bool fresh, Engine* engine);

// Advances the run by one step. Returns true when that step ended a training
// episode; *metrics is then filled (evaluation included).
bool engine_step(Engine& engine, EpisodeMetrics* metrics);

bool engine_finished(const Engine& engine);

// The one list of the run's state tables, the engine's and then the agent's,
// in hash and snapshot order (docs/decisions.md D48). The state hash, the
// snapshot writer and reader walk it; nothing else lists tables.
void engine_tables(const Engine& engine, StateTableList* list);
void engine_tables(Engine& engine, StateTableList* list);
// Whether the list covers every state table the engine's arenas hold: the
// bytes carved by state-table allocate() calls against the list's bytes.
struct StateTableCoverage {
  int64_t allocated_bytes;
  int64_t listed_bytes;
};
StateTableCoverage engine_table_coverage(const Engine& engine, const StateTableList& list);

uint64_t engine_state_hash(const Engine& engine);

// Snapshots: every state table plus the resolved configuration text.
Status engine_write_snapshot(const Engine& engine, const char* path);
// Reads the configuration out of a snapshot without building an engine.
Status snapshot_read_config(const char* path, RunConfig* config);
Status engine_restore_snapshot(Engine& engine, const char* path);


// The online network of a run snapshot, read without building the run (no
// dataset, no model fit): what the policy map of `maorl figures` draws. The
// snapshot reader checks the file and the DQN section's checksum, field
// names and sizes against the snapshot's own configuration.
struct SnapshotPolicy {
  RunConfig config;
  GridWorldConfig env_cfg;
  DqnConfig dqn_cfg;
  Arena arena;
  DqnState dqn;
  DqnWorkspace workspace;
};
Status snapshot_load_policy(const char* path, SnapshotPolicy* out);

// Greedy (epsilon = 0) or epsilon-greedy rollout of the current online
// network in the true environment from its start state.
EvalResult engine_evaluate(Engine& engine, double epsilon);

}  // namespace maorl
