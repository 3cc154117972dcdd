#include "harness/engine/engine.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>

#include "core/determinism.h"
#include "core/rng.h"
#include "harness/agents/agents.h"
#include "harness/agents/agents_baselines.h"
#include "harness/agents/agents_maorl.h"
#include "harness/agents/learned_model.h"
#include "harness/engine/memory_budget.h"
#include "harness/io/dataset_names.h"
#include "harness/io/files.h"
#include "harness/io/minari.h"

namespace maorl {

const char* agent_name(AgentKind kind) {
  const int index = (int)kind;
  MAORL_ASSERT(index >= 0 && index < kAgentCount);
  return kAgentNames[index];
}

Learner run_learner(const RunConfig& config, AgentKind agent) {
  // kLearnerChoices[0] is "auto"; the learners follow in MAORL_LEARNERS order.
  for (int i = 1; kLearnerChoices[i] != nullptr; ++i) {
    if (std::strcmp(config.run.learner, kLearnerChoices[i]) == 0) return (Learner)(i - 1);
  }
  return agent_own_learner(agent);  // auto
}

bool parse_agent(const char* name, AgentKind* kind) {
  for (int i = 0; i < kAgentCount; ++i) {
    if (std::strcmp(name, kAgentNames[i]) == 0) {
      *kind = (AgentKind)i;
      return true;
    }
  }
  return false;
}

const char* terminal_reason_name(TerminalReason reason) {
  switch (reason) {
    case TerminalReason::None: return "none";
    case TerminalReason::Goal: return "goal";
    case TerminalReason::Lava: return "lava";
    case TerminalReason::Truncated: return "truncated";
    case TerminalReason::Halt: return "halt";
  }
  return "?";
}

// ---- configuration -> component configurations ---------------------------------

DatasetConfig dataset_config_from(const RunConfig& config, bool include_lava_actions) {
  DatasetConfig d;
  d.n_step = config.dataset.n_step;
  d.deduplicate = config.dataset.deduplicate;
  d.exclude_lava_neighbours = config.dataset.exclude_lava_neighbours;
  d.gamma = config.dqn.gamma;
  d.goal_start_rows = config.dataset.goal_start_rows;
  d.bootstrap_last_step = config.dataset.bootstrap_last_step;
  d.include_lava_actions = include_lava_actions;
  return d;
}

// A named dataset of the suite is the file in its folder (D85): the run reads
// it as it would read dataset.path, so a run's config.toml names both.
static Status resolve_dataset_name(AgentKind agent, RunConfig* config) {
  DatasetSettings& d = config->dataset;
  if (!dataset_name_is_file(d.name) || d.path[0] != '\0' || agent == AgentKind::Online) return Status::ok();
  const std::string folder = dataset_suite_folder(d.suite, config->run.env, d.name);
  if (folder.size() >= sizeof(d.path)) return Status::error("dataset.suite: the folder '%s' is too long", folder.c_str());
  if (!path_exists(folder + "/data/main_data.hdf5")) {
    return Status::error("dataset.name = %s: '%s' holds no dataset; maorl run, plan and sweep write it there, and so does "
                         "'maorl dataset suite --out %s'", d.name, folder.c_str(), d.suite);
  }
  std::snprintf(d.path, sizeof(d.path), "%s", folder.c_str());
  return Status::ok();
}

static Status derive_component_configs(const RunConfig& config, Engine* e) {
  MAORL_TRY(run_config_validate(config));
  e->config = config;
  if (!parse_agent(config.run.agent, &e->agent)) return Status::error("run.agent: unknown agent '%s'", config.run.agent);
  MAORL_TRY(resolve_dataset_name(e->agent, &e->config));
  e->learner = run_learner(config, e->agent);
  e->config_hash = run_config_hash(config);
  MAORL_TRY(load_layout(config.run.env, &e->env_cfg.layout).with_context("--env %s", config.run.env));
  e->env_cfg.reward.large_mode = std::strcmp(config.env.reward_mode, "large") == 0;
  e->env_cfg.reward.step_penalty = config.env.step_penalty;
  e->env_cfg.reward.wall_penalty = config.env.wall_penalty;
  e->env_cfg.max_steps = config.env.max_steps;

  e->dataset_cfg = dataset_config_from(config, agent_learns_offline(e->agent));

  DqnConfig& d = e->dqn_cfg;
  d.net.input = kStateDim;
  d.net.output = kNumActions;
  d.net.hidden_layers = config.dqn.hidden_layers;
  for (int i = 0; i < 4; ++i) d.net.hidden[i] = i < config.dqn.hidden_layers ? config.dqn.hidden : 0;
  d.adam.lr = (float)config.dqn.lr;
  d.batch_size = config.dqn.batch_size;
  d.gamma = config.dqn.gamma;
  d.n_step = config.dataset.n_step;
  d.grad_clip_norm = (float)config.dqn.grad_clip_norm;
  d.target_sync_every = config.dqn.target_sync_every;
  MAORL_TRY(dqn_validate(d));

  e->run_cfg.n_step = config.dataset.n_step;
  e->run_cfg.batch_size = config.dqn.batch_size;
  e->replay_cfg.capacity = config.dqn.replay_capacity;
  e->uses_learned_mdp = agent_uses_learned_model(config);
  e->dataset_file_rows = -1;
  if (e->config.dataset.path[0] != '\0' && e->agent != AgentKind::Online) {
    MAORL_TRY(dataset_file_count_rows(e->config.dataset.path, config.dataset.n_step, &e->dataset_file_rows)
                  .with_context("dataset.path"));
  }
  e->model_data_rows = -1;
  if (e->uses_learned_mdp) MAORL_TRY(learned_model_data_rows(e->config, e->env_cfg, &e->model_data_rows));
  return Status::ok();
}

static uint64_t dataset_content_hash(const Dataset& d) {
  Hasher hasher;
  hash_dataset_transitions(hasher, d);
  const size_t n = (size_t)d.count;
  hasher.update(d.steps, n * sizeof(int32_t));
  hasher.update(d.end_reason, n);
  return hasher.digest();
}

// Rows on each side of the MMD probe: the buffer's capacity, or the greedy
// rollout's length limit if that is larger.
static int64_t mmd_probe_capacity(const Engine& e) {
  int64_t buffer = e.replay_cfg.capacity;
  if (agent_learns_offline(e.agent)) {
    buffer = e.dataset_file_rows >= 0 ? e.dataset_file_rows : dataset_capacity_bound(e.env_cfg.layout, e.dataset_cfg);
  }
  if (e.agent == AgentKind::Nsa) buffer = e.config.nsa.queue_capacity;
  return std::max<int64_t>(buffer, e.env_cfg.max_steps);
}

// The run arena's scratch after RunState, in allocation order: the minibatch
// buffers and the greedy evaluation's trajectory. The plan calls it with a
// null arena (docs/decisions.md D48).
static Status carve_run_scratch(Engine* e, Arena* arena, int64_t* bytes) {
  const int32_t b = e->dqn_cfg.batch_size;
  MinibatchBuffers& mb = e->batch;
  MAORL_TRY(carve(arena, 3 * b, &mb.state, bytes));
  MAORL_TRY(carve(arena, b, &mb.action, bytes));
  MAORL_TRY(carve(arena, b, &mb.reward, bytes));
  MAORL_TRY(carve(arena, 3 * b, &mb.next_state, bytes));
  MAORL_TRY(carve(arena, b, &mb.done, bytes));
  MAORL_TRY(carve(arena, b, &mb.discount, bytes));
  MAORL_TRY(carve(arena, b, &mb.index, bytes));
  MAORL_TRY(carve(arena, kStateDim, &mb.obs, bytes));
  MAORL_TRY(carve(arena, kNumActions, &mb.q, bytes));
  MAORL_TRY(carve(arena, ((int64_t)e->env_cfg.max_steps + 1) * 3, &e->greedy_states, bytes));
  return carve(arena, (int64_t)e->env_cfg.max_steps, &e->greedy_actions, bytes);
}

Status engine_model_data_rows(const RunConfig& config, int64_t* rows) {
  std::unique_ptr<Engine> e(new (std::nothrow) Engine());
  if (e == nullptr) return Status::error("out of memory planning the engine");
  MAORL_TRY(derive_component_configs(config, e.get()));
  *rows = e->model_data_rows;
  return Status::ok();
}

// The agents that keep a FIFO replay of their own transitions: online DQN,
// and mborl's model-generated data (the plan and init both ask here).
static bool needs_replay(AgentKind agent) { return agent == AgentKind::Online || agent == AgentKind::Mborl; }

Status engine_plan(const RunConfig& config, MemoryPlan* plan) {
  Engine* e = new (std::nothrow) Engine();
  if (e == nullptr) return Status::error("out of memory planning the engine");
  Status status = derive_component_configs(config, e);
  if (status.is_ok()) {
    *plan = MemoryPlan();
    int64_t scratch_bytes = 0;
    (void)carve_run_scratch(e, nullptr, &scratch_bytes);
    plan->add("run", RunState::plan_bytes(e->run_cfg) + scratch_bytes +
                         (e->agent == AgentKind::GradAlign ? 0 : mmd_probe_plan_bytes(mmd_probe_capacity(*e))));
    plan->add("env", 2 * GridWorldState::plan_bytes(e->env_cfg));
    plan->add("dataset", e->agent == AgentKind::Online ? 0 : agents_dataset_plan_bytes(*e));
    plan->add("dqn", DqnState::plan_bytes(e->dqn_cfg) + dqn_workspace_bytes(e->dqn_cfg));
    plan->add("replay", needs_replay(e->agent) ? ReplayState::plan_bytes(e->replay_cfg) : 0);
    status = agents_plan(*e, plan);
  }
  delete e;
  return status;
}

// Each arena gets exactly its plan; engine_init checks after init that the
// peak equals it (docs/decisions.md D48).
static Status init_arena(Arena& arena, const char* name, const MemoryPlan& plan) {
  return arena.init(name, plan.bytes_for(name));
}

Status engine_init(const RunConfig& config, bool fresh, Engine* e) {
  pin_numeric_environment();
  MAORL_TRY(derive_component_configs(config, e));
  {
    RunPhaseScope phase(e->phase_hook, RunPhase::kPlan);
    MAORL_TRY(engine_plan(config, &e->plan));
  }
  // Before the first arena: a plan above the limit allocates nothing.
  MAORL_TRY(check_memory_budget(e->plan));
  ArenaSet& a = e->arenas;
  Status arenas_made = Status::ok();
  a.for_each([&](const char* name, Arena& arena) {
    if (arenas_made.is_ok()) arenas_made = init_arena(arena, name, e->plan);
  });
  MAORL_TRY(arenas_made);

  MAORL_TRY(e->run.allocate(a.run, e->run_cfg));
  int64_t scratch_bytes = 0;
  MAORL_TRY(carve_run_scratch(e, &a.run, &scratch_bytes));
  if (e->agent != AgentKind::GradAlign) {
    MAORL_TRY(mmd_probe_init(&e->mmd_probe, mmd_probe_capacity(*e), config.align.lengthscale, config.align.truncation, a.run));
    e->has_mmd_probe = true;
  }
  MAORL_TRY(e->train_env.allocate(a.env, e->env_cfg));
  MAORL_TRY(e->eval_env.allocate(a.env, e->env_cfg));
  MAORL_TRY(e->dqn.allocate(a.dqn, e->dqn_cfg));
  MAORL_TRY(dqn_workspace_init(e->dqn_cfg, a.dqn, &e->dqn_ws));
  if (needs_replay(e->agent)) MAORL_TRY(e->replay.allocate(a.replay, e->replay_cfg));
  if (e->agent != AgentKind::Online) {
    RunPhaseScope phase(e->phase_hook, RunPhase::kDataset);
    MAORL_TRY(agents_load_dataset(*e, a.dataset, &e->dataset));
    if (e->dataset_file_rows >= 0) e->dataset_hash = dataset_content_hash(e->dataset);
  }

  if (fresh) {
    const uint64_t seed = (uint64_t)e->config.run.seed;
    gridworld_seed(e->train_env, seed, "env.train");
    gridworld_seed(e->eval_env, seed, "env.eval");
    Rng init = Rng::from_stream(seed, "dqn.init");
    dqn_init(e->dqn_cfg, e->dqn, init);
    const Rng explore = Rng::from_stream(seed, "explore");
    const Rng minibatch = Rng::from_stream(seed, "minibatch");
    const Rng eval_explore = Rng::from_stream(seed, "eval.explore");
    std::memcpy(e->run.rng_explore, explore.s, sizeof(explore.s));
    std::memcpy(e->run.rng_minibatch, minibatch.s, sizeof(minibatch.s));
    std::memcpy(e->run.rng_eval_explore, eval_explore.s, sizeof(eval_explore.s));
  }
  MAORL_TRY(agents_init(*e, fresh));
  // Programmer error if a component allocated a state table that is not in
  // the one list (it would be neither snapshotted nor hashed).
  StateTableList tables;
  engine_tables(*e, &tables);
  const StateTableCoverage coverage = engine_table_coverage(*e, tables);
  MAORL_ASSERT(coverage.allocated_bytes == coverage.listed_bytes);
  // And a plan that over-counts is a programmer error too: every arena's
  // peak (scratch frames included) is exactly what the plan said.
  a.for_each([&](const char* name, const Arena& arena) {
    const int64_t planned = e->plan.bytes_for(name);
    if (align_up(arena.peak_bytes(), kArenaAlignment) != planned) {
      std::fprintf(stderr, "maorl: arena '%s' peaked at %lld bytes, its plan says %lld\n", name,
                   (long long)arena.peak_bytes(), (long long)planned);
      MAORL_ASSERT(!"an arena's plan differs from what init allocated");
    }
  });
  return Status::ok();
}

Engine::~Engine() {
  maorl_extras_destroy(extras.maorl);
  baselines_extras_destroy(extras.baselines);
}

static Status engine_restore_sections(Engine& e, const SnapshotReader& reader, const char* path);

bool engine_finished(const Engine& e) { return e.run.episode[0] >= e.config.run.episodes; }

// ---- the state hash and snapshots ------------------------------------------------

// The engine's own state tables, in hash and snapshot order:
// X(member, snapshot section name, present-if).
#define MAORL_ENGINE_TABLES(X)                  \
  X(run, RunState::kSectionName, true)          \
  X(train_env, "TrainEnv", true)                \
  X(eval_env, "EvalEnv", true)                  \
  X(dqn, DqnState::kSectionName, true)          \
  X(replay, ReplayState::kSectionName, e.replay.head != nullptr)

#define MAORL_ENGINE_TABLE_ADD(member, section, present) \
  if (present) list->add(e.member, section);

template <typename EngineType>
static void list_engine_tables(EngineType& e, StateTableList* list) {
  list->count = 0;
  MAORL_ENGINE_TABLES(MAORL_ENGINE_TABLE_ADD)
  agents_tables(e, list);
}

void engine_tables(const Engine& e, StateTableList* list) { list_engine_tables(e, list); }
void engine_tables(Engine& e, StateTableList* list) { list_engine_tables(e, list); }

StateTableCoverage engine_table_coverage(const Engine& e, const StateTableList& list) {
  const ArenaSet& a = e.arenas;
  const Arena* arenas[] = {&a.run, &a.env, &a.dataset, &a.dqn, &a.replay, &a.model, &a.align};
  StateTableCoverage coverage{0, state_tables_arena_bytes(list)};
  for (const Arena* arena : arenas) coverage.allocated_bytes += arena->state_table_bytes();
  return coverage;
}

uint64_t engine_state_hash(const Engine& e) {
  StateTableList tables;
  engine_tables(e, &tables);
  Hasher hasher;
  hasher.update_value(e.config_hash);
  // A run on a dataset file carries the file's rows in its identity (D54).
  if (e.dataset_file_rows >= 0) hasher.update_value(e.dataset_hash);
  hash_state_tables(tables, hasher);
  return hasher.digest();
}

Status engine_write_snapshot(const Engine& e, const char* path) {
  static char config_text[1 << 16];
  const int64_t config_bytes = write_run_config_toml(e.config, config_text, sizeof(config_text));
  MAORL_ASSERT(config_bytes > 0);
  StateTableList tables;
  engine_tables(e, &tables);
  const uint32_t sections = 1 + (uint32_t)tables.count;  // the configuration, then every table
  SnapshotWriter writer;
  MAORL_TRY(writer.open(path, sections, e.config_hash, (uint64_t)e.run.global_step[0], engine_state_hash(e)));
  MAORL_TRY(writer.begin_section("config", (uint64_t)config_bytes));
  MAORL_TRY(writer.write(config_text, (uint64_t)config_bytes));
  MAORL_TRY(writer.end_section());
  MAORL_TRY(write_state_tables(tables, writer));
  return writer.commit();
}

Status snapshot_read_config(const char* path, RunConfig* config) {
  SnapshotReader reader;
  MAORL_TRY(reader.open(path));
  const SnapshotSectionView* view = nullptr;
  MAORL_TRY(reader.find_section("config", &view));
  *config = RunConfig();
  MAORL_TRY(parse_run_config_toml((const char*)view->payload, view->payload_bytes, path, config)
                .with_context("snapshot '%s' carries an unreadable configuration", path));
  if (run_config_hash(*config) != reader.config_hash()) {
    return Status::error("snapshot '%s' is inconsistent: its configuration does not match its config hash", path);
  }
  return Status::ok();
}

Status engine_restore_snapshot(Engine& e, const char* path) {
  SnapshotReader reader;
  MAORL_TRY(reader.open(path));
  // Field-level errors from the state-table reader do not know the file;
  // name it unless the message already does.
  Status restored = engine_restore_sections(e, reader, path);
  if (!restored.is_ok() && std::strstr(restored.message(), path) == nullptr) restored.with_context("snapshot '%s'", path);
  return restored;
}

// The indices and poses the step loop trusts (its MAORL_ASSERTs in
// env/gridworld.cpp, models/dqn.cpp and emit_oldest_pending). A snapshot can
// only carry others if it was forged with recomputed checksums and state
// hash; it is refused here rather than reaching an assertion
// (docs/reliability.md "Assertions").
static Status check_restored_core_state(const Engine& e, const char* path) {
  const RunState& r = e.run;
  if (r.in_episode[0] != 0 && r.in_episode[0] != 1) return Status::error("snapshot '%s': RunState.in_episode is not 0 or 1", path);
  if (r.pending_count[0] < 0 || r.pending_count[0] > e.run_cfg.n_step) {
    return Status::error("snapshot '%s': RunState.pending_count %d is outside [0, %d]", path, r.pending_count[0], e.run_cfg.n_step);
  }
  for (int32_t i = 0; i < r.pending_count[0]; ++i) {
    if (r.pending_action[i] < 0 || r.pending_action[i] >= kNumActions) {
      return Status::error("snapshot '%s': RunState.pending_action holds action %d", path, r.pending_action[i]);
    }
  }
  const GridWorldState* envs[2] = {&e.train_env, &e.eval_env};
  for (const GridWorldState* env : envs) {
    if ((uint32_t)env->x[0] >= (uint32_t)kGridSize || (uint32_t)env->y[0] >= (uint32_t)kGridSize ||
        (uint32_t)env->dir[0] >= (uint32_t)kNumDirections) {
      return Status::error("snapshot '%s': an environment pose (%d, %d, %d) lies outside the grid", path, env->x[0], env->y[0], env->dir[0]);
    }
  }
  const Cell cell = e.env_cfg.layout.at(e.train_env.x[0], e.train_env.y[0]);
  if (r.in_episode[0] == 1 && cell != Cell::Floor && cell != Cell::Goal) {
    return Status::error("snapshot '%s': the training episode stands on a wall or lava cell", path);
  }
  if (e.replay.head != nullptr) {
    const int64_t capacity = e.replay_cfg.capacity;
    if (e.replay.head[0] < 0 || e.replay.head[0] >= capacity || e.replay.size[0] < 0 || e.replay.size[0] > capacity) {
      return Status::error("snapshot '%s': replay head %lld / size %lld do not fit capacity %lld", path,
                           (long long)e.replay.head[0], (long long)e.replay.size[0], (long long)capacity);
    }
    for (int64_t i = 0; i < capacity; ++i) {
      if (e.replay.action[i] < 0 || e.replay.action[i] >= kNumActions) {
        return Status::error("snapshot '%s': replay slot %lld holds action %d", path, (long long)i, e.replay.action[i]);
      }
    }
  }
  return Status::ok();
}

static Status engine_restore_sections(Engine& e, const SnapshotReader& reader, const char* path) {
  if (reader.config_hash() != e.config_hash) {
    return Status::error("snapshot '%s' was written by a run with a different configuration (config hash %016llx, expected %016llx)",
                         path, (unsigned long long)reader.config_hash(), (unsigned long long)e.config_hash);
  }
  StateTableList tables;
  engine_tables(e, &tables);
  MAORL_TRY(read_state_tables(tables, reader));
  MAORL_TRY(check_restored_core_state(e, path));
  MAORL_TRY(agents_after_restore(e));
  if (engine_state_hash(e) != reader.state_hash()) {
    return Status::error("snapshot '%s' restored to a state whose hash differs from the one it records", path);
  }
  return Status::ok();
}

Status snapshot_load_policy(const char* path, SnapshotPolicy* out) {
  MAORL_TRY(snapshot_read_config(path, &out->config));
  // The component configurations the run derived from the same text.
  std::unique_ptr<Engine> derived(new Engine());
  MAORL_TRY(derive_component_configs(out->config, derived.get()).with_context("snapshot '%s'", path));
  out->env_cfg = derived->env_cfg;
  out->dqn_cfg = derived->dqn_cfg;
  SnapshotReader reader;
  MAORL_TRY(reader.open(path));
  // Exactly what the run's "dqn" arena planned (engine_plan), no slack.
  MAORL_TRY(out->arena.init("policy", DqnState::plan_bytes(out->dqn_cfg) + dqn_workspace_bytes(out->dqn_cfg)));
  MAORL_TRY(out->dqn.allocate(out->arena, out->dqn_cfg));
  MAORL_TRY(dqn_workspace_init(out->dqn_cfg, out->arena, &out->workspace));
  Status status = read_state_section(reader, out->dqn);
  if (!status.is_ok() && std::strstr(status.message(), path) == nullptr) status.with_context("snapshot '%s'", path);
  return status;
}

static void engine_cell_maps(Engine& e, double* mass, double* visits) {
  const int cells = kGridSize * kGridSize;
  int64_t visit_total = 0;
  for (int c = 0; c < cells; ++c) visit_total += e.run.cell_visits[c];
  for (int c = 0; c < cells; ++c) {
    visits[c] = visit_total > 0 ? (double)e.run.cell_visits[c] / (double)visit_total : 0.0;
    e.run.cell_visits[c] = 0;
    mass[c] = 0.0;
  }
  agent_sampling_mass(e, mass);
}

// ---- evaluation (§6.1.3, docs/decisions.md D12) -----------------------------------

EvalResult engine_evaluate(Engine& e, double epsilon) {
  EvalResult result{0.0, 0, TerminalReason::Truncated, 0};
  float* obs = e.batch.obs;
  float* q = e.batch.q;
  gridworld_reset(e.env_cfg, e.eval_env, obs);
  const bool record = epsilon == 0.0;
  if (record) {
    std::memcpy(e.greedy_states, obs, 3 * sizeof(float));
    e.greedy_length = 0;
  }
  Rng rng;
  std::memcpy(rng.s, e.run.rng_eval_explore, sizeof(rng.s));
  for (int64_t t = 0; t < e.env_cfg.max_steps; ++t) {
    int32_t action;
    if (epsilon > 0.0 && rng.uniform_double() < epsilon) {
      action = rng.uniform_int(kNumActions);
    } else {
      action = agent_greedy_action(e, obs, q);
    }
    const StepResult step = gridworld_step(e.env_cfg, e.eval_env, action);
    if (record) {
      e.greedy_actions[t] = action;
      std::memcpy(e.greedy_states + 3 * (t + 1), step.obs, 3 * sizeof(float));
      e.greedy_length = t + 1;
    }
    result.episode_return += (double)step.reward;
    result.length = t + 1;
    std::memcpy(obs, step.obs, kStateDim * sizeof(float));
    if (step.terminal || step.truncated) {
      result.reason = step.reason;
      break;
    }
  }
  result.distance_to_goal = manhattan_distance_to_goal(e.env_cfg.layout, e.eval_env.x[0], e.eval_env.y[0]);
  std::memcpy(e.run.rng_eval_explore, rng.s, sizeof(rng.s));
  return result;
}

// §3.5.2, Figure 3.11: the weighted MMD^2 between the argmax policy's
// rollout (as n-step rows, like the buffer's) and what the agent samples from.
static double greedy_rollout_mmd(Engine& e) {
  MmdProbe& probe = e.mmd_probe;
  const int64_t length = e.greedy_length;
  const int32_t n = e.run_cfg.n_step;
  float row[7];
  mmd_probe_begin(probe);
  for (int64_t t = 0; t < length; ++t) {
    const int64_t end = std::min<int64_t>(t + n, length);
    std::memcpy(row, e.greedy_states + 3 * t, 3 * sizeof(float));
    row[3] = (float)e.greedy_actions[t];
    std::memcpy(row + 4, e.greedy_states + 3 * end, 3 * sizeof(float));
    mmd_probe_add(probe, row, 1.0);
  }
  mmd_probe_end(probe, 0);
  mmd_probe_begin(probe);
  agent_buffer_rows(e, probe);
  mmd_probe_end(probe, 1);
  return mmd_probe_value(probe, agent_learns_offline(e.agent));
}

// ---- the step loop ----------------------------------------------------------------

// Emits the n-step transition that starts at pending slot 0 and ends in
// `end_state` (§4.2.3: the target sums gamma^i r over the intermediate steps).
static void emit_oldest_pending(Engine& e, const float* end_state, bool done) {
  RunState& r = e.run;
  const int32_t k = r.pending_count[0];
  MAORL_ASSERT(k > 0);
  double reward = 0.0;
  double discount = 1.0;
  for (int32_t i = 0; i < k; ++i) {
    reward += discount * (double)r.pending_reward[i];
    discount *= e.dqn_cfg.gamma;
  }
  TransitionRecord t;
  std::memcpy(t.state, r.pending_state, sizeof(t.state));
  t.action = r.pending_action[0];
  t.reward = (float)reward;
  std::memcpy(t.next_state, end_state, sizeof(t.next_state));
  t.done = done;
  t.discount = (float)discount;
  t.steps = k;
  agent_store_transition(e, t);
  // Shift the window left by one.
  for (int32_t i = 1; i < k; ++i) {
    std::memcpy(r.pending_state + 3 * (i - 1), r.pending_state + 3 * i, 3 * sizeof(float));
    r.pending_action[i - 1] = r.pending_action[i];
    r.pending_reward[i - 1] = r.pending_reward[i];
  }
  r.pending_count[0] = k - 1;
}

// Algorithm 2, lines 7-8 read literally (sngp.halt_ends_episode = false):
// the OOD action is not executed, so the agent stays at s_cur and the n-step
// window of executed actions is untouched; the attempt itself is part of
// what the policy visits and enters X as a one-step terminal row with reward
// k, beside its OOD row in Y (agent_note_halt). The step still counts
// towards the episode limit, so every episode ends.
static void store_halt_in_place(Engine& e, int32_t action, float reward, const float halt_next_state[3]) {
  TransitionRecord t;
  std::memcpy(t.state, e.run.obs, sizeof(t.state));
  t.action = action;
  t.reward = reward;
  std::memcpy(t.next_state, halt_next_state, sizeof(t.next_state));
  t.done = true;
  t.discount = (float)e.dqn_cfg.gamma;
  t.steps = 1;
  agent_store_transition(e, t);
}

// Algorithm 2 line 4: a training episode starts at s_init.
static void begin_training_episode(Engine& e) {
  RunState& r = e.run;
  agent_begin_episode(e, r.obs);
  r.in_episode[0] = 1;
  r.episode_steps[0] = 0;
  r.episode_return[0] = 0.0;
  r.episode_reason[0] = (int32_t)TerminalReason::None;
  r.loss_sum[0] = 0.0;
  r.loss_count[0] = 0;
  r.pending_count[0] = 0;
}

// Algorithm 2 line 6, a ~ pi(s_cur): epsilon-greedy on the online network,
// epsilon linear over episodes (Appendix A.1).
static int32_t act(Engine& e, double epsilon) {
  RunState& r = e.run;
  RunPhaseScope phase(e.phase_hook, RunPhase::kAct);
  Rng explore;
  std::memcpy(explore.s, r.rng_explore, sizeof(explore.s));
  int32_t action;
  if (explore.uniform_double() < epsilon) {
    action = explore.uniform_int(kNumActions);
  } else {
    action = agent_greedy_action(e, r.obs, e.batch.q);
  }
  std::memcpy(r.rng_explore, explore.s, sizeof(explore.s));
  return action;
}

// One step of the rollout MDP and what the rest of the step needs of it.
struct MdpStep {
  RolloutStep step;             // after a HALT in place: s' = s_cur, not terminal
  float halt_next_state[3];     // the model's s' of a HALT (the OOD row's s')
  bool halt_in_place;           // sngp.halt_ends_episode = false and U(s, a) fired
  bool truncated;               // the episode reached env.max_steps
};

// Algorithm 2 lines 7-11: U(s, a) is checked inside the agent's rollout
// step (the learned MDP, or lava in the true-MDP variants); read literally
// (halt_ends_episode = false) the OOD action is not executed and the
// episode goes on from s_cur (docs/decisions.md D43); line 10 otherwise.
static MdpStep step_rollout_mdp(Engine& e, int32_t action) {
  RunState& r = e.run;
  const int32_t cell = state_cell_index(r.obs);
  if (cell >= 0) r.cell_visits[cell] += 1;
  MdpStep out;
  {
    RunPhaseScope phase(e.phase_hook, RunPhase::kRolloutStep);
    out.step = agent_rollout_step(e, r.obs, action);
  }
  out.halt_in_place = out.step.halt && !e.config.sngp.halt_ends_episode;
  std::memcpy(out.halt_next_state, out.step.next_state, sizeof(out.halt_next_state));
  if (out.halt_in_place) {
    std::memcpy(out.step.next_state, r.obs, sizeof(out.step.next_state));
    out.step.terminal = false;
    out.step.reason = TerminalReason::None;
  }
  r.episode_steps[0] += 1;
  r.global_step[0] += 1;
  r.episode_return[0] += (double)out.step.reward;
  out.truncated = !out.step.terminal && r.episode_steps[0] >= e.env_cfg.max_steps;
  return out;
}

// Algorithm 2 lines 8 and 12: the transition enters the agent's sampling
// mechanism as n-step windows over the rollout (the aligner updates its
// priorities as rows arrive). Which of the HALT's own rows enters first (X
// or Y) is align.ood_initial_credit. Ends with s_cur <- s'.
static void store_transitions(Engine& e, int32_t action, const MdpStep& m) {
  RunState& r = e.run;
  const RolloutStep& step = m.step;
  RunPhaseScope phase(e.phase_hook, RunPhase::kStore);
  const bool credit_first = e.config.align.ood_initial_credit;
  if (step.halt && credit_first) agent_note_halt(e, r.obs, action, m.halt_next_state);
  if (m.halt_in_place) {
    store_halt_in_place(e, action, step.reward, m.halt_next_state);
    if (m.truncated) {
      while (r.pending_count[0] > 0) emit_oldest_pending(e, r.obs, false);
    }
  } else {
    const int32_t k = r.pending_count[0];
    std::memcpy(r.pending_state + 3 * k, r.obs, 3 * sizeof(float));
    r.pending_action[k] = action;
    r.pending_reward[k] = step.reward;
    r.pending_count[0] = k + 1;
    if (step.terminal) {
      while (r.pending_count[0] > 0) emit_oldest_pending(e, step.next_state, true);
    } else if (m.truncated) {
      while (r.pending_count[0] > 0) emit_oldest_pending(e, step.next_state, false);
    } else if (r.pending_count[0] == e.run_cfg.n_step) {
      emit_oldest_pending(e, step.next_state, false);
    }
  }
  if (step.halt && !credit_first) agent_note_halt(e, r.obs, action, m.halt_next_state);
  std::memcpy(r.obs, step.next_state, 3 * sizeof(float));
}

// Algorithm 2 lines 13-14: a minibatch under the agent's sampling regime,
// then one gradient step (Double DQN, or the cql/bcq step).
static void train_on_minibatch(Engine& e) {
  RunState& r = e.run;
  bool sampled;
  {
    RunPhaseScope phase(e.phase_hook, RunPhase::kSample);
    sampled = agent_sample_minibatch(e);
  }
  if (!sampled) return;
  RunPhaseScope phase(e.phase_hook, RunPhase::kDqnUpdate);
  DqnBatch batch;
  batch.state = e.batch.state;
  batch.action = e.batch.action;
  batch.reward = e.batch.reward;
  batch.next_state = e.batch.next_state;
  batch.done = e.batch.done;
  batch.bootstrap_discount = e.batch.discount;
  batch.size = e.dqn_cfg.batch_size;
  const DqnStepStats stats = agent_train_step(e, batch);  // syncs the target every 1000 steps
  r.loss_sum[0] += (double)stats.loss;
  r.loss_count[0] += 1;
  if (!std::isfinite(stats.loss) || !std::isfinite(stats.grad_norm)) {
    e.fault = Status::error("numeric fault at step %lld (episode %lld): the DQN loss or gradient is not finite (component 'dqn')",
                            (long long)r.global_step[0], (long long)r.episode[0] + 1);
  }
}

static void check_rollout_step_finite(Engine& e, const RolloutStep& step) {
  if (!std::isfinite(step.next_state[0]) || !std::isfinite(step.next_state[1]) || !std::isfinite(step.next_state[2]) ||
      !std::isfinite(step.reward)) {
    e.fault = Status::error("numeric fault at step %lld (episode %lld): the rollout MDP produced a non-finite state or reward (component '%s')",
                            (long long)e.run.global_step[0], (long long)e.run.episode[0] + 1,
                            e.uses_learned_mdp ? "model" : "env");
  }
}

// Once per episode, a full scan of the weights and the agent's priorities.
static void check_episode_finite(Engine& e) {
  const RunState& r = e.run;
  RunPhaseScope phase(e.phase_hook, RunPhase::kEpisodeChecks);
  for (int64_t i = 0; i < e.dqn.online_count && e.fault.is_ok(); ++i) {
    if (!std::isfinite(e.dqn.online[i]) || !std::isfinite(e.dqn.target[i])) {
      e.fault = Status::error("numeric fault after step %lld (episode %lld): network weight %lld is not finite (component 'dqn')",
                              (long long)r.global_step[0], (long long)r.episode[0], (long long)i);
    }
  }
  if (e.fault.is_ok()) {
    const Status agent_status = agents_check_finite(e);
    if (!agent_status.is_ok()) {
      e.fault = Status::error("numeric fault after step %lld (episode %lld): %s", (long long)r.global_step[0],
                              (long long)r.episode[0], agent_status.message());
    }
  }
}

// The training episode ended (Algorithm 2 line 15): evaluate in the true
// environment, take the agent's diagnostics and the MMD probe, and log.
static void end_training_episode(Engine& e, const MdpStep& m, double epsilon, EpisodeMetrics* metrics) {
  RunState& r = e.run;
  const RunPhaseHook* hook = e.phase_hook;
  r.in_episode[0] = 0;
  r.episode_reason[0] = (int32_t)(m.step.terminal ? m.step.reason : TerminalReason::Truncated);
  r.episode[0] += 1;
  if (metrics != nullptr) {
    metrics->episode = r.episode[0];
    metrics->steps = r.episode_steps[0];
    metrics->global_step = r.global_step[0];
    metrics->train_return = r.episode_return[0];
    metrics->train_reason = (TerminalReason)r.episode_reason[0];
    metrics->epsilon = epsilon;
    metrics->mean_loss = r.loss_count[0] > 0 ? r.loss_sum[0] / (double)r.loss_count[0] : 0.0;
  }
  EvalResult greedy;
  EvalResult explore_eval;
  {
    RunPhaseScope phase(hook, RunPhase::kEvaluation);
    greedy = engine_evaluate(e, 0.0);
    explore_eval = engine_evaluate(e, e.config.run.eval_epsilon);
  }
  AgentDiagnostics diagnostics;
  {
    RunPhaseScope phase(hook, RunPhase::kMmdProbe);
    diagnostics = agent_end_episode(e);
    if (e.has_mmd_probe) diagnostics.mmd = greedy_rollout_mmd(e);
  }
  check_episode_finite(e);
  // The visit counters restart at every heatmap, whether or not anyone
  // writes it out, so the state does not depend on the output options.
  const int32_t heatmap_every = e.config.run.heatmap_every;
  const bool heatmap_due = heatmap_every > 0 && r.episode[0] % heatmap_every == 0;
  if (heatmap_due) {
    RunPhaseScope phase(hook, RunPhase::kHeatmaps);
    engine_cell_maps(e, e.heatmap_mass, e.heatmap_visits);
  }
  if (metrics != nullptr) {
    metrics->heatmap_ready = heatmap_due;
    metrics->greedy = greedy;
    metrics->explore = explore_eval;
    metrics->diagnostics = diagnostics;
    RunPhaseScope phase(hook, RunPhase::kStateHash);
    metrics->state_hash = engine_state_hash(e);
  }
}

// One step of Algorithm 2 for every agent (docs/decisions.md D15: agents
// differ only in the hooks): act, step the rollout MDP, store, sample and
// train; at an episode's end, evaluate.
bool engine_step(Engine& e, EpisodeMetrics* metrics) {
  RunState& r = e.run;
  MAORL_ASSERT(!engine_finished(e));
  if (r.in_episode[0] == 0) begin_training_episode(e);
  const double epsilon = linear_epsilon(e.config.dqn.epsilon_start, e.config.dqn.epsilon_end, r.episode[0],
                                        e.config.run.episodes);
  const int32_t action = act(e, epsilon);
  const MdpStep m = step_rollout_mdp(e, action);
  if (e.step_observer != nullptr) {
    e.step_observer->observe(e.step_observer->context, r.obs, action, m.step.reward, m.step.next_state, m.step.terminal,
                             m.truncated);
  }
  store_transitions(e, action, m);
  train_on_minibatch(e);
  check_rollout_step_finite(e, m.step);
  if (!m.step.terminal && !m.truncated) return false;
  end_training_episode(e, m, epsilon, metrics);
  return true;
}

}  // namespace maorl
