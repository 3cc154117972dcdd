#include "harness/engine/run_config.h"

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <getopt.h>

#include "harness/engine/memory_budget.h"
#include "harness/io/dataset_names.h"

namespace maorl {
namespace {

const char* const kRewardModes[] = {"small", "large", nullptr};
const char* const kRolloutMdps[] = {"learned", "true", nullptr};
const char* const kOptimizers[] = {"adam", "pgd", "solve", nullptr};
const char* const kRolloutMasses[] = {"ones", "match", nullptr};
const char* const kCqlStates[] = {"all", "missing_actions", "action_entropy", nullptr};

constexpr double kHuge = 1e18;

}  // namespace

namespace {

// Appends bindings in declaration order (the order of the TOML file and of
// the config hash's text).
struct Binder {
  RunConfigBindings* out;
  int n = 0;
  void add(const char* table, const char* key, ConfigType type, void* target, double lo, double hi,
           const char* const* choices, int capacity, const char* doc) {
    MAORL_ASSERT(n < kMaxRunBindings);
    out->items[n++] = ConfigBinding{table, key, type, target, lo, hi, choices, capacity, doc};
  }
  // Marks the key just added as one that came after runs already existed
  // (ConfigHashRule::UnlessDefault, D69). Every key added from now on gets
  // this mark, with a default that reproduces the behaviour before it and
  // does not depend on the layout.
  void added_later() { out->items[n - 1].hash_rule = ConfigHashRule::UnlessDefault; }
  void not_hashed() { out->items[n - 1].hash_rule = ConfigHashRule::Never; }
};

// [run], [env] and [dataset].
void bind_run_env_dataset(RunConfig* c, Binder& b) {
  using T = ConfigType;
  b.add("run", "env", T::String, c->run.env, 0, 0, nullptr, kPathCapacity, "layout: v0, v1 or a map file");
  b.add("run", "agent", T::Choice, c->run.agent, 0, 0, kAgentNames, kNameCapacity, "agent");
  b.add("run", "learner", T::Choice, c->run.learner, 0, 0, kLearnerChoices, kNameCapacity,
        "gradient step on each minibatch: dqn, cql or bcq; auto = the agent's own (dqn; cql and bcq for those agents)");
  b.added_later();
  b.add("run", "seed", T::Int64, &c->run.seed, 0, 9.0e15, nullptr, 0, "run seed");
  b.add("run", "episodes", T::Int32, &c->run.episodes, 1, 1000000, nullptr, 0, "training episodes");
  b.add("run", "snapshot_every", T::Int64, &c->run.snapshot_every, 0, kHuge, nullptr, 0, "snapshot interval in steps, 0 = final only");
  b.add("run", "eval_epsilon", T::Double, &c->run.eval_epsilon, 0, 1, nullptr, 0, "epsilon of the second evaluation rollout");
  b.add("run", "heatmap_every", T::Int32, &c->run.heatmap_every, 0, 1000000, nullptr, 0, "episodes between sampling-mass/visitation heatmaps, 0 = none");

  b.add("env", "reward_mode", T::Choice, c->env.reward_mode, 0, 0, kRewardModes, kNameCapacity, "small or large");
  b.add("env", "step_penalty", T::Double, &c->env.step_penalty, -100, 100, nullptr, 0, "reward added every step");
  b.add("env", "wall_penalty", T::Double, &c->env.wall_penalty, -100, 100, nullptr, 0, "reward added on a wall bump");
  b.add("env", "max_steps", T::Int32, &c->env.max_steps, 1, 1000000, nullptr, 0, "episode step limit (truncation)");

  b.add("dataset", "n_step", T::Int32, &c->dataset.n_step, 1, 4, nullptr, 0, "actions per dataset transition");
  b.add("dataset", "deduplicate", T::Bool, &c->dataset.deduplicate, 0, 0, nullptr, 0, "drop identical rows");
  b.add("dataset", "exclude_lava_neighbours", T::Bool, &c->dataset.exclude_lava_neighbours, 0, 0, nullptr, 0, "drop start cells next to lava");
  b.add("dataset", "goal_start_rows", T::Bool, &c->dataset.goal_start_rows, 0, 0, nullptr, 0, "also enumerate rows that start on the goal cell (the author's dataset)");
  b.add("dataset", "bootstrap_last_step", T::Bool, &c->dataset.bootstrap_last_step, 0, 0, nullptr, 0, "n-step rows (n >= 2) that terminate on their last action keep done = 0 (the author's dataset)");

  b.add("dataset", "path", T::String, c->dataset.path, 0, 0, nullptr, kPathCapacity, "dataset file (CSV or Minari HDF5/folder) instead of the generated dataset; empty = generate");
  b.not_hashed();
  b.add("dataset", "name", T::String, c->dataset.name, 0, 0, nullptr, kNameCapacity,
        "a dataset of the suite: exhaustive, expert, medium, random, mixed or replay; empty = dataset.path or the generated dataset");
  b.added_later();
  b.add("dataset", "suite", T::String, c->dataset.suite, 0, 0, nullptr, kPathCapacity,
        "folder of the suite's files (written there when missing)");
  b.not_hashed();
}

// [dqn] (Appendix A) and [sngp] (Chapter 5).
void bind_dqn_sngp(RunConfig* c, Binder& b) {
  using T = ConfigType;
  b.add("dqn", "hidden", T::Int32, &c->dqn.hidden, 1, 4096, nullptr, 0, "hidden layer width");
  b.add("dqn", "hidden_layers", T::Int32, &c->dqn.hidden_layers, 1, 4, nullptr, 0, "hidden layers");
  b.add("dqn", "lr", T::Double, &c->dqn.lr, 1e-9, 1, nullptr, 0, "Adam learning rate");
  b.add("dqn", "batch_size", T::Int32, &c->dqn.batch_size, 1, 4096, nullptr, 0, "minibatch size");
  b.add("dqn", "gamma", T::Double, &c->dqn.gamma, 0, 1, nullptr, 0, "discount");
  b.add("dqn", "grad_clip_norm", T::Double, &c->dqn.grad_clip_norm, 1e-9, 1e9, nullptr, 0, "global gradient-norm clip");
  b.add("dqn", "target_sync_every", T::Int64, &c->dqn.target_sync_every, 1, kHuge, nullptr, 0, "gradient steps between hard target copies");
  b.add("dqn", "epsilon_start", T::Double, &c->dqn.epsilon_start, 0, 1, nullptr, 0, "epsilon at the first episode");
  b.add("dqn", "epsilon_end", T::Double, &c->dqn.epsilon_end, 0, 1, nullptr, 0, "epsilon at the last episode");
  b.add("dqn", "replay_capacity", T::Int64, &c->dqn.replay_capacity, 1, 1e8, nullptr, 0, "FIFO replay capacity");
  b.add("dqn", "learning_starts", T::Int64, &c->dqn.learning_starts, 1, 1e8, nullptr, 0, "stored transitions before sampling");

  b.add("sngp", "hidden", T::Int32, &c->sngp.hidden, 1, 4096, nullptr, 0, "backbone width");
  b.add("sngp", "features", T::Int32, &c->sngp.features, 1, 8192, nullptr, 0, "random Fourier features");
  b.add("sngp", "epochs", T::Int32, &c->sngp.epochs, 1, 100000, nullptr, 0, "training epochs");
  b.add("sngp", "lr", T::Double, &c->sngp.lr, 1e-9, 1, nullptr, 0, "Adam learning rate");
  b.add("sngp", "batch_size", T::Int32, &c->sngp.batch_size, 1, 65536, nullptr, 0, "minibatch size");
  b.add("sngp", "ridge", T::Double, &c->sngp.ridge, 1e-12, 1e6, nullptr, 0, "precision ridge");
  b.add("sngp", "halt_threshold", T::Double, &c->sngp.halt_threshold, 0, 1e9, nullptr, 0, "normalised variance above which (s,a) is OOD");
  b.add("sngp", "halt_penalty", T::Double, &c->sngp.halt_penalty, -1e6, 1e6, nullptr, 0, "reward k of a HALT transition");
  b.add("sngp", "snap_to_lattice", T::Bool, &c->sngp.snap_to_lattice, 0, 0, nullptr, 0, "round T(s,a) to the grid");
  b.add("sngp", "input_scale", T::Double, &c->sngp.input_scale, 1e-6, 1e3, nullptr, 0, "multiplies the (s, a) input; 1 = the report");
  b.add("sngp", "refit_beta", T::Bool, &c->sngp.refit_beta, 0, 0, nullptr, 0, "refit the output layer exactly after training");
  b.add("sngp", "variance_quantile", T::Double, &c->sngp.variance_quantile, 1e-6, 1, nullptr, 0, "quantile of training variances used as the normaliser; 1 = max");
  b.add("sngp", "normalise_input_layer", T::Bool, &c->sngp.normalise_input_layer, 0, 0, nullptr, 0, "spectrally normalise the input layer too");
  b.add("sngp", "spectral_c", T::Double, &c->sngp.spectral_c, 1e-3, 1e3, nullptr, 0, "spectral norm bound c of the backbone weights");
  b.add("sngp", "train_input_layer", T::Bool, &c->sngp.train_input_layer, 0, 0, nullptr, 0, "train the input layer (false: fixed c-scaled isometry)");
  b.add("sngp", "model_path", T::String, c->sngp.model_path, 0, 0, nullptr, kPathCapacity, "trained model file; empty = train at init");
  b.add("sngp", "model_cache", T::String, c->sngp.model_cache, 0, 0, nullptr, kPathCapacity,
        "folder of the model cache: a fit of the same data, sngp.* keys and seed is read from it, a new one written; empty = none");
  b.not_hashed();
  b.add("sngp", "halt_unknown_states", T::Bool, &c->sngp.halt_unknown_states, 0, 0, nullptr, 0, "HALT when the predicted state starts no dataset row (false: SNGP variance only)");
  b.add("sngp", "halt_ends_episode", T::Bool, &c->sngp.halt_ends_episode, 0, 0, nullptr, 0, "a HALT ends the episode (false: Algorithm 2 literally, stay at s_cur)");
}

// [align] (Chapter 4).
void bind_align(RunConfig* c, Binder& b) {
  using T = ConfigType;
  b.add("align", "rollout_mdp", T::Choice, c->align.rollout_mdp, 0, 0, kRolloutMdps, kNameCapacity, "learned or true");
  b.add("align", "lengthscale", T::Double, &c->align.lengthscale, 1e-6, 1e6, nullptr, 0, "RBF lengthscale");
  b.add("align", "truncation", T::Double, &c->align.truncation, 0, 0.5, nullptr, 0, "kernel values below this are zero");
  b.add("align", "iterations", T::Int32, &c->align.iterations, 1, 100000, nullptr, 0, "PGD iterations per step");
  b.add("align", "tolerance", T::Double, &c->align.tolerance, 0, 1, nullptr, 0, "early-stop relative change");
  b.add("align", "reward_boost", T::Double, &c->align.reward_boost, 0, 1e6, nullptr, 0, "p_pi weight of rewarding rollout rows");
  b.add("align", "gamma_dup", T::Double, &c->align.gamma_dup, 0, 1, nullptr, 0, "Algorithm 5 duplicate margin");
  b.add("align", "ood_capacity", T::Int64, &c->align.ood_capacity, 0, 1e7, nullptr, 0, "OOD rows that may be appended");
  b.add("align", "ring_capacity", T::Int64, &c->align.ring_capacity, 1, 1e7, nullptr, 0, "rollout window N");
  b.add("align", "uniform_mix", T::Double, &c->align.uniform_mix, 0, 1, nullptr, 0, "probability floor: uniform share of each minibatch draw");
  b.add("align", "priority_floor", T::Double, &c->align.priority_floor, 0, 0.99, nullptr, 0,
        "lower bound inside the projection: p_i >= floor * C / M, so this share of the mass is uniform and the MMD sees it; 0 = Eq. 4.4");
  b.added_later();
  b.add("align", "prefill_ood", T::Bool, &c->align.prefill_ood, 0, 0, nullptr, 0, "insert OOD (HALT) rows before training");
  b.add("align", "optimizer", T::Choice, c->align.optimizer, 0, 0, kOptimizers, kNameCapacity, "adam (projected Adam), pgd (fixed-step Eq. 4.4) or solve (FISTA to tolerance)");
  b.add("align", "solve_iterations_max", T::Int32, &c->align.solve_iterations_max, 1, 100000, nullptr, 0, "most FISTA iterations per step (optimizer = solve)");
  b.add("align", "rollout_mass", T::Choice, c->align.rollout_mass, 0, 0, kRolloutMasses, kNameCapacity, "ones: p_pi = 1 per rollout row; match: p_pi scaled to sum C");
  b.add("align", "ood_initial_credit", T::Bool, &c->align.ood_initial_credit, 0, 0, nullptr, 0, "the HALT's own rollout row credits its new OOD row");
  b.add("align", "every", T::Int32, &c->align.every, 1, 1000000, nullptr, 0,
        "realign the priorities every this many steps, drawing from the last ones in between; 1 = every step");
  b.added_later();
}

// [nsa] (Algorithm 3) and the offline baselines [cql], [bcq] (docs/baselines.md).
void bind_nsa_baselines(RunConfig* c, Binder& b) {
  using T = ConfigType;
  b.add("nsa", "rollout_mdp", T::Choice, c->nsa.rollout_mdp, 0, 0, kRolloutMdps, kNameCapacity, "learned or true");
  b.add("nsa", "tolerance", T::Double, &c->nsa.tolerance, 0, 100, nullptr, 0, "find tolerance");
  b.add("nsa", "queue_capacity", T::Int64, &c->nsa.queue_capacity, 1, 1e8, nullptr, 0, "FIFO queue capacity");

  b.add("cql", "alpha", T::Double, &c->cql.alpha, 0, 1e6, nullptr, 0, "weight of the CQL regulariser logsumexp_a Q(s,a) - Q(s,a_data); 0 = naive offline DQN");
  b.added_later();
  b.add("cql", "states", T::Choice, c->cql.states, 0, 0, kCqlStates, kNameCapacity,
        "rows the regulariser acts on: all; missing_actions (states the dataset holds with fewer than all actions); "
        "action_entropy (weight 1 - H(pi_data(.|s)) / log 3)");
  b.added_later();
  b.add("bcq", "threshold", T::Double, &c->bcq.threshold, 0, 0.99, nullptr, 0, "tau: only actions with G(a|s) / max G(.|s) > tau are greedy or target actions; 0 = no constraint");
  b.added_later();
  b.add("bcq", "hidden", T::Int32, &c->bcq.hidden, 1, 4096, nullptr, 0, "behaviour-cloning network width (depth: dqn.hidden_layers)");
  b.added_later();
  b.add("bcq", "lr", T::Double, &c->bcq.lr, 1e-9, 1, nullptr, 0, "behaviour-cloning network Adam learning rate");
  b.added_later();
  b.add("bcq", "beta", T::Double, &c->bcq.beta, 0, 1e6, nullptr, 0, "behaviour-cloning penalty beta * mean(raw logit^2) (not d3rlpy's, docs/baselines.md)");
  b.added_later();
}

}  // namespace

void bind_run_config(RunConfig* c, RunConfigBindings* out) {
  Binder b{out};
  bind_run_env_dataset(c, b);
  bind_dqn_sngp(c, b);
  bind_align(c, b);
  bind_nsa_baselines(c, b);
  out->count = b.n;
}

void apply_layout_defaults(RunConfig* config) {
  // Appendix A.1 and Appendix C: v1 has no step penalty, a smaller replay
  // buffer and a lower starting epsilon.
  const bool v1 = std::strcmp(config->run.env, "v1") == 0;
  config->env.step_penalty = v1 ? 0.0 : -0.005;
  config->dqn.epsilon_start = v1 ? 0.6 : 0.7;
  config->dqn.replay_capacity = v1 ? 8000 : 10000;
  config->nsa.queue_capacity = config->dqn.replay_capacity;
  config->align.ring_capacity = config->dqn.replay_capacity;
  // The report's thresholds are 0.5 (v0) and 0.4 (v1) for its model. The
  // detector is judged by what the agent needs (docs/decisions.md D32): a false
  // HALT on a move of the data can close the only route, so the default is
  // 1.0 against the largest training variance (variance_quantile = 1), which
  // HALTs no training input by construction; lava recall at 1.0 is in
  // docs/sngp.md "HALT quality".
  config->sngp.halt_threshold = 1.0;
}

bool agent_uses_learned_model(const RunConfig& config) {
  const char* agent = config.run.agent;
  if (std::strcmp(agent, "mborl") == 0) return true;
  if (std::strcmp(agent, "gradalign") == 0) return std::strcmp(config.align.rollout_mdp, "learned") == 0;
  if (std::strcmp(agent, "nsa") == 0) return std::strcmp(config.nsa.rollout_mdp, "learned") == 0;
  return false;
}

int64_t write_run_config_toml(const RunConfig& config, char* out, size_t capacity) {
  RunConfig copy = config;
  RunConfigBindings bindings;
  bind_run_config(&copy, &bindings);
  return config_write_toml(bindings.items, bindings.count, out, capacity);
}

uint64_t run_config_hash(const RunConfig& config) {
  // The snapshot interval is an output option: the same experiment with
  // another interval is the same run and must hash the same.
  RunConfig copy = config;
  copy.run.snapshot_every = 0;
  // Naming the agent's own learner (gradalign with learner dqn, cql with
  // learner cql) is the same run as auto (D84).
  for (int a = 0; a < kAgentCount; ++a) {
    if (std::strcmp(copy.run.agent, kAgentNames[a]) == 0 && std::strcmp(copy.run.learner, kAgentOwnLearnerNames[a]) == 0) {
      std::snprintf(copy.run.learner, sizeof(copy.run.learner), "auto");
    }
  }
  RunConfigBindings bindings;
  bind_run_config(&copy, &bindings);
  RunConfig defaults;
  RunConfigBindings default_bindings;
  bind_run_config(&defaults, &default_bindings);
  // dataset.path (Never) names where the data is, not what it is: the engine
  // hashes a file's rows into the state hash instead (Engine::dataset_hash),
  // so the same rows from a CSV and from a Minari file are the same run and a
  // changed file is not. Keys added later (UnlessDefault, D69) count only
  // when they differ from their default, compared as the TOML they write.
  int kept = 0;
  for (int i = 0; i < bindings.count; ++i) {
    const ConfigBinding& b = bindings.items[i];
    if (b.hash_rule == ConfigHashRule::Never) continue;
    if (b.hash_rule == ConfigHashRule::UnlessDefault) {
      char value[kPathCapacity + 256];
      char default_value[kPathCapacity + 256];
      const int64_t n = config_write_toml(&b, 1, value, sizeof(value));
      const int64_t m = config_write_toml(&default_bindings.items[i], 1, default_value, sizeof(default_value));
      MAORL_ASSERT(n >= 0 && m >= 0);
      if (n == m && std::memcmp(value, default_value, (size_t)n) == 0) continue;
    }
    bindings.items[kept++] = b;
  }
  bindings.count = kept;
  return config_hash(bindings.items, bindings.count);
}

Status parse_run_config_toml(const char* text, size_t length, const char* source, RunConfig* out) {
  RunConfigBindings bindings;
  bind_run_config(out, &bindings);
  return config_apply_toml(text, length, source, bindings.items, bindings.count);
}

static Status parse_int64(const char* flag, const char* text, int64_t lo, int64_t hi, int64_t* out) {
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(text, &end, 10);
  if (errno != 0 || end == text || *end != '\0' || v < lo || v > hi) {
    return Status::error("%s expects an integer in [%lld, %lld], got '%s'", flag, (long long)lo, (long long)hi, text);
  }
  *out = v;
  return Status::ok();
}

namespace {

// The flags of `run`, `plan` and `profile` as given; applied in
// resolve_run_flags. Room for every key of the binding table twice in
// --set (a full configuration on the command line; found by the config
// fuzzer at 64).
struct RunFlags {
  const char* env = nullptr;
  const char* agent = nullptr;
  const char* learner = nullptr;
  const char* config_path = nullptr;
  const char* seed = nullptr;
  const char* episodes = nullptr;
  const char* snapshot_every = nullptr;
  const char* rollout_mdp = nullptr;
  const char* model_cache = nullptr;
  static constexpr int kSetsMax = 2 * kMaxRunBindings;
  const char* sets[kSetsMax];
  int set_count = 0;
};

// First pass: collect the flags; the layout defaults must be applied before
// the config file and the overrides, and the layout may come from either.
Status collect_run_flags(int argc, char** argv, const char* command, RunFlags* f, RunCommandLine* out) {
  enum { kEnv = 1000, kAgent, kSeed, kEpisodes, kConfig, kOut, kSnapshotEvery, kSet, kSteps, kTrace, kRolloutMdp, kProfile, kMemoryLimit, kLearner, kModelCache };
  static const option kOptions[] = {
      {"env", required_argument, nullptr, kEnv},           {"agent", required_argument, nullptr, kAgent},
      {"seed", required_argument, nullptr, kSeed},         {"episodes", required_argument, nullptr, kEpisodes},
      {"config", required_argument, nullptr, kConfig},     {"out", required_argument, nullptr, kOut},
      {"snapshot-every", required_argument, nullptr, kSnapshotEvery},
      {"set", required_argument, nullptr, kSet},           {"steps", required_argument, nullptr, kSteps},
      {"trace", required_argument, nullptr, kTrace},       {"rollout-mdp", required_argument, nullptr, kRolloutMdp},
      {"profile", no_argument, nullptr, kProfile},
      {"memory-limit", required_argument, nullptr, kMemoryLimit},
      {"learner", required_argument, nullptr, kLearner},
      {"model-cache", required_argument, nullptr, kModelCache},
      {nullptr, 0, nullptr, 0}};
  opterr = 0;
  optind = 1;
  while (true) {
    const int c = getopt_long(argc, argv, "", kOptions, nullptr);
    if (c == -1) break;
    switch (c) {
      case kEnv: f->env = optarg; break;
      case kAgent: f->agent = optarg; break;
      case kLearner: f->learner = optarg; break;
      case kModelCache: f->model_cache = optarg; break;
      case kSeed: f->seed = optarg; break;
      case kEpisodes: f->episodes = optarg; break;
      case kConfig: f->config_path = optarg; break;
      case kOut:
        if (std::strlen(optarg) >= sizeof(out->out_dir)) return Status::error("--out path is too long");
        std::snprintf(out->out_dir, sizeof(out->out_dir), "%s", optarg);
        break;
      case kSnapshotEvery: f->snapshot_every = optarg; break;
      case kSet:
        if (f->set_count == RunFlags::kSetsMax) return Status::error("too many --set options (at most %d)", RunFlags::kSetsMax);
        f->sets[f->set_count++] = optarg;
        break;
      case kSteps: MAORL_TRY(parse_int64("--steps", optarg, 1, 100000000, &out->profile_steps)); break;
      case kTrace: std::snprintf(out->trace_path, sizeof(out->trace_path), "%s", optarg); break;
      case kRolloutMdp: f->rollout_mdp = optarg; break;
      case kProfile:
        if (std::strcmp(command, "run") != 0) return Status::error("'maorl %s' does not know the option '--profile' (it is 'maorl run --profile')", command);
        out->profile = true;
        break;
      case kMemoryLimit: {
        // The flag is the environment variable, so the limit also holds for
        // the processes this one starts (harness/engine/memory_budget.h).
        int64_t mib = 0;
        MAORL_TRY(parse_int64("--memory-limit", optarg, 1, INT64_MAX / (1 << 20), &mib));
        setenv(kMemoryLimitVariable, optarg, 1);
        break;
      }
      case '?':
      default:
        if (optopt != 0) {
          return Status::error("'%s %s': option '%s' needs a value or is not known", "maorl", command, argv[optind - 1]);
        }
        return Status::error("'maorl %s' does not know the option '%s' (see maorl help)", command, argv[optind - 1]);
    }
  }
  if (optind < argc) return Status::error("'maorl %s' takes no positional argument '%s'", command, argv[optind]);
  return Status::ok();
}

// One --set table.key=value.
Status apply_set_flag(const RunConfigBindings& bindings, const char* set) {
  char buffer[kPathCapacity + 64];
  std::snprintf(buffer, sizeof(buffer), "%s", set);
  char* dot = std::strchr(buffer, '.');
  char* equals = std::strchr(buffer, '=');
  if (dot == nullptr || equals == nullptr || dot > equals) {
    return Status::error("--set expects table.key=value, got '%s'", set);
  }
  *dot = '\0';
  *equals = '\0';
  return config_set_from_string(bindings.items, bindings.count, buffer, dot + 1, equals + 1).with_context("--set");
}

// Second pass: layout defaults, then the file, then the flags, then --set.
Status resolve_run_flags(const RunFlags& f, RunConfig& config) {
  config = RunConfig();
  RunConfigBindings bindings;
  bind_run_config(&config, &bindings);
  // The layout decides the defaults, so find it first: flag, else file.
  if (f.config_path != nullptr) {
    RunConfig probe;
    RunConfigBindings probe_bindings;
    bind_run_config(&probe, &probe_bindings);
    MAORL_TRY(config_apply_file(f.config_path, probe_bindings.items, probe_bindings.count));
    std::snprintf(config.run.env, sizeof(config.run.env), "%s", probe.run.env);
  }
  auto set = [&](const char* table, const char* key, const char* value) {
    return config_set_from_string(bindings.items, bindings.count, table, key, value);
  };
  if (f.env != nullptr) MAORL_TRY(set("run", "env", f.env));
  apply_layout_defaults(&config);
  if (f.config_path != nullptr) MAORL_TRY(config_apply_file(f.config_path, bindings.items, bindings.count));
  if (f.env != nullptr) MAORL_TRY(set("run", "env", f.env));
  if (f.agent != nullptr) MAORL_TRY(set("run", "agent", f.agent).with_context("--agent"));
  if (f.learner != nullptr) MAORL_TRY(set("run", "learner", f.learner).with_context("--learner"));
  if (f.model_cache != nullptr) MAORL_TRY(set("sngp", "model_cache", f.model_cache).with_context("--model-cache"));
  if (f.seed != nullptr) MAORL_TRY(set("run", "seed", f.seed).with_context("--seed"));
  if (f.episodes != nullptr) MAORL_TRY(set("run", "episodes", f.episodes).with_context("--episodes"));
  if (f.snapshot_every != nullptr) {
    MAORL_TRY(set("run", "snapshot_every", f.snapshot_every).with_context("--snapshot-every"));
  }
  if (f.rollout_mdp != nullptr) {
    const char* table = std::strcmp(config.run.agent, "nsa") == 0 ? "nsa" : "align";
    MAORL_TRY(set(table, "rollout_mdp", f.rollout_mdp).with_context("--rollout-mdp"));
  }
  for (int i = 0; i < f.set_count; ++i) MAORL_TRY(apply_set_flag(bindings, f.sets[i]));
  return run_config_validate(config);
}

}  // namespace

Status parse_run_command_line(int argc, char** argv, const char* command, RunCommandLine* out) {
  RunFlags flags;
  MAORL_TRY(collect_run_flags(argc, argv, command, &flags, out));
  return resolve_run_flags(flags, out->config);
}

// dataset.name is a name of the suite, and says what dataset.path would
// otherwise say: a file of the suite may be named by both only as the same
// folder (a run's own config.toml holds both, D85).
static Status validate_dataset_name(const DatasetSettings& d, const char* env) {
  if (d.name[0] == '\0') return Status::ok();
  if (!dataset_suite_has(d.name)) {
    return Status::error("dataset.name = \"%s\" is not a dataset of the suite; the names are: %s", d.name,
                         dataset_suite_name_list().c_str());
  }
  if (d.path[0] == '\0') return Status::ok();
  if (dataset_name_is_file(d.name) && dataset_suite_folder(d.suite, env, d.name) == d.path) return Status::ok();
  return Status::error("dataset.name = %s and dataset.path = '%s' name two datasets; give one of them", d.name, d.path);
}

Status run_config_validate(const RunConfig& config) {
  MAORL_TRY(validate_dataset_name(config.dataset, config.run.env));
  // cql and bcq are offline with their learner (D84): another learner under
  // their name would be another agent than the name says.
  const bool learner_agent = std::strcmp(config.run.agent, "cql") == 0 || std::strcmp(config.run.agent, "bcq") == 0;
  if (learner_agent && std::strcmp(config.run.learner, "auto") != 0 && std::strcmp(config.run.learner, config.run.agent) != 0) {
    return Status::error("run.learner = %s contradicts agent %s, which is offline with learner %s (use agent offline with "
                         "learner %s)", config.run.learner, config.run.agent, config.run.agent, config.run.learner);
  }
  if (config.dqn.epsilon_end > config.dqn.epsilon_start) {
    return Status::error("dqn.epsilon_end (%g) must not exceed dqn.epsilon_start (%g)", config.dqn.epsilon_end,
                         config.dqn.epsilon_start);
  }
  // The dataset's n-step rows discount by gamma (env/dataset.cpp needs it in
  // (0, 1]); the online agent has no dataset and may learn with gamma = 0.
  if (std::strcmp(config.run.agent, "online") != 0 && !(config.dqn.gamma > 0.0)) {
    return Status::error("dqn.gamma = 0 leaves the %s agent's dataset rows undiscountable; it must be in (0, 1] for every "
                         "agent but online", config.run.agent);
  }
  // The fixed input layer is a c-scaled isometry (docs/sngp.md): its h x 4
  // weight needs orthonormal columns, which h < 4 cannot hold.
  if (agent_uses_learned_model(config) && !config.sngp.train_input_layer && config.sngp.hidden < kSngpInputs) {
    return Status::error("sngp.hidden = %d is below the model's %d inputs; with sngp.train_input_layer = false the fixed "
                         "input layer needs sngp.hidden >= %d (or set sngp.train_input_layer = true)",
                         config.sngp.hidden, kSngpInputs, kSngpInputs);
  }
  return Status::ok();
}

}  // namespace maorl

namespace maorl {

void print_config_reference(const RunConfig& config, FILE* out) {
  RunConfig copy = config;
  RunConfigBindings bindings;
  bind_run_config(&copy, &bindings);
  std::fprintf(out, "| key | type | range / choices | value | meaning |\n|---|---|---|---|---|\n");
  for (int i = 0; i < bindings.count; ++i) {
    const ConfigBinding& b = bindings.items[i];
    char range[256] = "";
    char value[256] = "";
    const char* type = "";
    switch (b.type) {
      case ConfigType::Int32:
        type = "integer";
        std::snprintf(range, sizeof(range), "%.0f .. %.0f", b.min_value, b.max_value);
        std::snprintf(value, sizeof(value), "%d", *static_cast<const int32_t*>(b.target));
        break;
      case ConfigType::Int64:
        type = "integer";
        std::snprintf(range, sizeof(range), "%.0f .. %.4g", b.min_value, b.max_value);
        std::snprintf(value, sizeof(value), "%lld", (long long)*static_cast<const int64_t*>(b.target));
        break;
      case ConfigType::Double:
      case ConfigType::Float:
        type = "number";
        std::snprintf(range, sizeof(range), "%.4g .. %.4g", b.min_value, b.max_value);
        std::snprintf(value, sizeof(value), "%.6g",
                      b.type == ConfigType::Float ? (double)*static_cast<const float*>(b.target)
                                                  : *static_cast<const double*>(b.target));
        break;
      case ConfigType::Bool:
        type = "bool";
        std::snprintf(value, sizeof(value), "%s", *static_cast<const bool*>(b.target) ? "true" : "false");
        break;
      case ConfigType::String:
        type = "string";
        std::snprintf(value, sizeof(value), "\"%s\"", static_cast<const char*>(b.target));
        break;
      case ConfigType::Choice: {
        type = "choice";
        size_t used = 0;
        for (const char* const* c = b.choices; *c != nullptr; ++c) {
          used += (size_t)std::snprintf(range + used, sizeof(range) - used, "%s%s", c == b.choices ? "" : ", ", *c);
        }
        std::snprintf(value, sizeof(value), "\"%s\"", static_cast<const char*>(b.target));
        break;
      }
    }
    std::fprintf(out, "| `%s.%s` | %s | %s | %s | %s |\n", b.table, b.key, type, range, value, b.doc);
  }
}

}  // namespace maorl
