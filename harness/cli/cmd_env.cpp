#include "harness/cli/cmd_env.h"
#include "harness/io/cli.h"

#include <getopt.h>

#include <cerrno>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>

#include <string>

#include "env/dataset.h"
#include "env/gridworld.h"
#include "harness/cli/behaviour.h"
#include "harness/cli/dataset_suite.h"
#include "harness/engine/engine.h"
#include "harness/io/files.h"
#include "harness/io/minari.h"

namespace maorl {
namespace {

const char* const kEnvUsage =
    "usage: maorl env show [--env v0|v1|FILE]\n"
    "       maorl env transitions [--env v0|v1|FILE] [--reward-mode small|large]\n"
    "                             [--step-penalty X] [--wall-penalty X]\n";
const char* const kDatasetUsage =
    "usage: maorl dataset export [--env v0|v1|FILE] [--n-step N] [--include-lava-actions]\n"
    "                            [--exclude-lava-neighbours] [--no-deduplicate] [--gamma G]\n"
    "                            [--reward-mode small|large] [--step-penalty X] [--wall-penalty X]\n"
    "                            [--format csv|minari] --out FILE|DIR\n"
    "       maorl dataset collect [--env v0|v1|FILE] --policy random|medium|expert|run:RUN_DIR [--epsilon E]\n"
    "                             --episodes N [--seed S] [--max-steps M] [--n-step N] [--gamma G]\n"
    "                             [--reward-mode small|large] [--step-penalty X] [--wall-penalty X]\n"
    "                             [--format csv|minari] --out FILE|DIR\n"
    "       maorl dataset import FILE|DIR [--n-step N] [--gamma G] --out FILE.csv\n"
    "       maorl dataset info FILE|DIR [--n-step N] [--gamma G]\n"
    "       maorl dataset suite [--envs v0,v1] [--names exhaustive,expert,medium,random,mixed,replay] --out DIR\n"
    "\n"
    "--format minari writes DIR/data/main_data.hdf5 (Minari 0.4 layout, docs/dataset_format.md).\n"
    "--policy run:RUN_DIR acts with the online network of a finished run's last snapshot, greedy\n"
    "unless --epsilon E, in the run's environment (layout and rewards; no --env or reward options).\n"
    "A Minari file is turned into n-step rows with --n-step (default 2) and --gamma (default 0.98).\n";

// Everything the env and dataset subcommands can be told.
struct Options {
  const char* env = "v0";
  bool env_set = false;
  const char* reward_mode = nullptr;  // "small" or "large"; nullptr = small
  bool step_penalty_set = false;
  double step_penalty = 0.0;
  bool wall_penalty_set = false;
  double wall_penalty = 0.0;
  DatasetConfig dataset;
  const char* format = nullptr;
  const char* out = nullptr;
  const char* policy = nullptr;
  double epsilon = -1.0;
  bool epsilon_set = false;
  int32_t episodes = 0;
  bool episodes_set = false;
  int64_t seed = 0;
  int32_t max_steps = kEpisodeStepsMax;
  bool help = false;
  const char* positional[4] = {nullptr, nullptr, nullptr, nullptr};
  int positional_count = 0;
};

enum OptionId {
  kOptEnv = 256,
  kOptRewardMode,
  kOptStepPenalty,
  kOptWallPenalty,
  kOptNStep,
  kOptIncludeLava,
  kOptExcludeNeighbours,
  kOptNoDedupe,
  kOptGamma,
  kOptFormat,
  kOptOut,
  kOptHelp,
  kOptPolicy,
  kOptEpsilon,
  kOptEpisodes,
  kOptSeed,
  kOptMaxSteps,
};

Status parse_double(const char* option, const char* text, double* out) {
  char* end = nullptr;
  errno = 0;
  const double value = std::strtod(text, &end);
  if (end == text || *end != '\0' || errno == ERANGE || !std::isfinite(value)) {
    return Status::error("option --%s expects a number, got '%s'", option, text);
  }
  *out = value;
  return Status::ok();
}

Status parse_int(const char* option, const char* text, int32_t* out) {
  char* end = nullptr;
  errno = 0;
  const long value = std::strtol(text, &end, 10);
  if (end == text || *end != '\0' || errno == ERANGE || value < INT32_MIN || value > INT32_MAX) {
    return Status::error("option --%s expects an integer, got '%s'", option, text);
  }
  *out = (int32_t)value;
  return Status::ok();
}

// --env and the reward settings (the environment every subcommand describes).
Status apply_environment_option(int id, const char* value, Options* options) {
  switch (id) {
    case kOptEnv:
      options->env = value;
      options->env_set = true;
      break;
    case kOptRewardMode:
      if (std::strcmp(value, "small") != 0 && std::strcmp(value, "large") != 0) {
        return Status::error("option --reward-mode expects 'small' or 'large', got '%s'", value);
      }
      options->reward_mode = value;
      break;
    case kOptStepPenalty:
      MAORL_TRY(parse_double("step-penalty", value, &options->step_penalty));
      options->step_penalty_set = true;
      break;
    case kOptWallPenalty:
      MAORL_TRY(parse_double("wall-penalty", value, &options->wall_penalty));
      options->wall_penalty_set = true;
      break;
    default: break;
  }
  return Status::ok();
}

// How a dataset is built and written: n-step rows, the lava rules, the format, the file.
Status apply_dataset_option(int id, const char* value, Options* options) {
  switch (id) {
    case kOptNStep:
      MAORL_TRY(parse_int("n-step", value, &options->dataset.n_step));
      if (options->dataset.n_step < 1 || options->dataset.n_step > kDatasetStepsMax) {
        return Status::error("option --n-step is %d, but it must be between 1 and %d", options->dataset.n_step,
                             kDatasetStepsMax);
      }
      break;
    case kOptIncludeLava: options->dataset.include_lava_actions = true; break;
    case kOptExcludeNeighbours: options->dataset.exclude_lava_neighbours = true; break;
    case kOptNoDedupe: options->dataset.deduplicate = false; break;
    case kOptGamma:
      MAORL_TRY(parse_double("gamma", value, &options->dataset.gamma));
      if (!(options->dataset.gamma > 0.0 && options->dataset.gamma <= 1.0)) {
        return Status::error("option --gamma is %s, but it must be in (0, 1]", value);
      }
      break;
    case kOptFormat:
      if (std::strcmp(value, "csv") != 0 && std::strcmp(value, "minari") != 0) {
        return Status::error("option --format: unknown format '%s' (supported: csv, minari)", value);
      }
      options->format = value;
      break;
    case kOptOut: options->out = value; break;
    default: break;
  }
  return Status::ok();
}

// How `dataset collect` acts: the behaviour policy, its epsilon, the episodes, the seed.
Status apply_collect_option(int id, const char* value, Options* options) {
  switch (id) {
    case kOptPolicy: {
      BehaviourPolicy policy;
      if (std::strncmp(value, "run:", 4) == 0) {
        if (value[4] == '\0') return Status::error("option --policy run: needs a run folder (--policy run:RUN_DIR)");
      } else if (!parse_behaviour_policy(value, &policy)) {
        return Status::error("option --policy: unknown policy '%s' (supported: random, medium, expert, run:RUN_DIR)", value);
      }
      options->policy = value;
      break;
    }
    case kOptEpsilon:
      MAORL_TRY(parse_double("epsilon", value, &options->epsilon));
      if (!(options->epsilon >= 0.0 && options->epsilon <= 1.0)) {
        return Status::error("option --epsilon is %s, but it must be in [0, 1]", value);
      }
      options->epsilon_set = true;
      break;
    case kOptEpisodes:
      MAORL_TRY(parse_int("episodes", value, &options->episodes));
      if (options->episodes < 1 || options->episodes > 1000000) {
        return Status::error("option --episodes is %s, but it must be between 1 and 1000000", value);
      }
      options->episodes_set = true;
      break;
    case kOptSeed: {
      char* end = nullptr;
      errno = 0;
      const long long seed = std::strtoll(value, &end, 10);
      if (end == value || *end != '\0' || errno == ERANGE || seed < 0) {
        return Status::error("option --seed expects a non-negative integer, got '%s'", value);
      }
      options->seed = seed;
      break;
    }
    case kOptMaxSteps:
      MAORL_TRY(parse_int("max-steps", value, &options->max_steps));
      if (options->max_steps < 1 || options->max_steps > 1000000) {
        return Status::error("option --max-steps is %s, but it must be between 1 and 1000000", value);
      }
      break;
    default: break;
  }
  return Status::ok();
}

// One option's value into `options`, by topic; each value is checked by its option.
Status apply_option(int id, const char* command, const char* value, Options* options) {
  switch (id) {
    case kOptEnv:
    case kOptRewardMode:
    case kOptStepPenalty:
    case kOptWallPenalty: return apply_environment_option(id, value, options);
    case kOptNStep:
    case kOptIncludeLava:
    case kOptExcludeNeighbours:
    case kOptNoDedupe:
    case kOptGamma:
    case kOptFormat:
    case kOptOut: return apply_dataset_option(id, value, options);
    case kOptPolicy:
    case kOptEpsilon:
    case kOptEpisodes:
    case kOptSeed:
    case kOptMaxSteps: return apply_collect_option(id, value, options);
    case kOptHelp: options->help = true; return Status::ok();
    default: return Status::error("'maorl %s': internal option parsing error", command);
  }
}

// Parses argv[1..] (argv[0] is the subcommand word). `allowed` lists the
// option ids this subcommand accepts, so an option of another subcommand
// is refused by name instead of ignored.
Status parse_options(int argc, char** argv, const char* command, const int* allowed, int allowed_count,
                     Options* options) {
  static const option kLongOptions[] = {
      {"env", required_argument, nullptr, kOptEnv},
      {"reward-mode", required_argument, nullptr, kOptRewardMode},
      {"step-penalty", required_argument, nullptr, kOptStepPenalty},
      {"wall-penalty", required_argument, nullptr, kOptWallPenalty},
      {"n-step", required_argument, nullptr, kOptNStep},
      {"include-lava-actions", no_argument, nullptr, kOptIncludeLava},
      {"exclude-lava-neighbours", no_argument, nullptr, kOptExcludeNeighbours},
      {"no-deduplicate", no_argument, nullptr, kOptNoDedupe},
      {"gamma", required_argument, nullptr, kOptGamma},
      {"format", required_argument, nullptr, kOptFormat},
      {"out", required_argument, nullptr, kOptOut},
      {"help", no_argument, nullptr, kOptHelp},
      {"policy", required_argument, nullptr, kOptPolicy},
      {"epsilon", required_argument, nullptr, kOptEpsilon},
      {"episodes", required_argument, nullptr, kOptEpisodes},
      {"seed", required_argument, nullptr, kOptSeed},
      {"max-steps", required_argument, nullptr, kOptMaxSteps},
      {nullptr, 0, nullptr, 0},
  };
  optind = 0;  // glibc: a full re-initialisation, so the commands can be called more than once
  opterr = 0;  // errors are reported here, in the maorl format
  for (;;) {
    int long_index = -1;
    const int c = getopt_long(argc, argv, ":h", kLongOptions, &long_index);
    if (c == -1) break;
    if (c == '?') {
      return Status::error("'maorl %s' does not know the option '%s' (see --help)", command, argv[optind - 1]);
    }
    if (c == ':') return Status::error("'maorl %s': option '%s' needs a value", command, argv[optind - 1]);
    const int id = c == 'h' ? (int)kOptHelp : c;
    bool is_allowed = id == kOptHelp;
    for (int i = 0; i < allowed_count; ++i) is_allowed = is_allowed || allowed[i] == id;
    if (!is_allowed) {
      return Status::error("'maorl %s' does not take the option '--%s' (see --help)", command,
                           long_index >= 0 ? kLongOptions[long_index].name : "help");
    }
    MAORL_TRY(apply_option(id, command, optarg, options));
  }
  for (int i = optind; i < argc; ++i) {
    if (options->positional_count == 4) return Status::error("'maorl %s': too many arguments", command);
    options->positional[options->positional_count++] = argv[i];
  }
  return Status::ok();
}

// The environment a command describes: the layout, and the reward settings
// with the command line's overrides on top of the layout's defaults.
Status make_env_config(const Options& options, GridWorldConfig* cfg) {
  MAORL_TRY(load_layout(options.env, &cfg->layout));
  const bool large = options.reward_mode != nullptr && std::strcmp(options.reward_mode, "large") == 0;
  cfg->reward = default_reward_config(cfg->layout.name, large);
  if (options.step_penalty_set) cfg->reward.step_penalty = options.step_penalty;
  if (options.wall_penalty_set) cfg->reward.wall_penalty = options.wall_penalty;
  return Status::ok();
}

// Skips the group word ("env", "dataset") if the dispatcher passed it.
void skip_group_word(const char* group, int* argc, char*** argv) {
  if (*argc > 0 && std::strcmp((*argv)[0], group) == 0) {
    --*argc;
    ++*argv;
  }
}

int finish_stdout() {
  if (std::fflush(stdout) != 0 || std::ferror(stdout)) {
    return cli_error(kExitRuntime, Status::error("writing to standard output failed"));
  }
  return 0;
}

int env_show(const Options& options) {
  GridWorldConfig cfg;
  const Status status = make_env_config(options, &cfg);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  char text[kLayoutTextCapacity];
  format_layout(cfg.layout, text, sizeof(text));
  std::fputs(text, stdout);
  return finish_stdout();
}

// One row per floor cell (the start included), direction and action, in the
// order y, x, dir, action; the reward is the float the environment step
// returns, printed so that it reads back exactly.
int env_transitions(const Options& options) {
  GridWorldConfig cfg;
  const Status status = make_env_config(options, &cfg);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  std::fputs("x,y,dir,action,nx,ny,ndir,reward,done\n", stdout);
  for (int32_t y = 0; y < kGridSize; ++y) {
    for (int32_t x = 0; x < kGridSize; ++x) {
      if (cfg.layout.at(x, y) != Cell::Floor) continue;
      for (int32_t dir = 0; dir < kNumDirections; ++dir) {
        for (int32_t action = 0; action < kNumActions; ++action) {
          const CellTransition t = gridworld_transition(cfg, x, y, dir, action);
          char reward[32];
          format_float_exact((float)t.reward, reward, sizeof(reward));
          std::printf("%d,%d,%d,%d,%d,%d,%d,%s,%d\n", x, y, dir, action, t.x, t.y, t.dir, reward, t.terminal ? 1 : 0);
        }
      }
    }
  }
  return finish_stdout();
}

void print_counts(const DatasetCounts& counts) {
  std::printf("transitions=%" PRId64 "\nterminal=%" PRId64 "\nlava=%" PRId64 "\ngoal=%" PRId64 "\n", counts.transitions,
              counts.terminal, counts.lava, counts.goal);
}

bool wants_minari(const Options& options) { return options.format != nullptr && std::strcmp(options.format, "minari") == 0; }

// A Minari 0.4 dataset id, (env_name-)dataset_name-v(version), with the
// layout's name made of word characters only.
std::string dataset_id(const GridWorldConfig& env, const char* kind) {
  std::string layout = env.layout.name;
  for (char& ch : layout) {
    const bool word = (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '_';
    if (!word) ch = '_';
  }
  return "gridworld_" + layout + "-" + kind + "-v0";
}

// A dataset file is an experiment's input: a command never replaces one
// (docs/reliability.md). The file of a Minari folder is
// DIR/data/main_data.hdf5; an existing folder without it is fine.
int refuse_existing_dataset(const char* command, const char* out, bool minari) {
  const std::string target = minari ? std::string(out) + "/data/main_data.hdf5" : std::string(out);
  if (!path_exists(target)) return -1;
  return cli_error(kExitRuntime, Status::error("'maorl dataset %s': '%s' already exists; choose another --out or remove it first",
                                               command, target.c_str()));
}

MinariMetadata minari_metadata(const Options& options, const GridWorldConfig& env) {
  MinariMetadata metadata;
  metadata.layout = options.env;
  metadata.gamma = options.dataset.gamma;
  metadata.max_episode_steps = env.max_steps;
  return metadata;
}

int dataset_export(const Options& options) {
  if (options.out == nullptr) {
    return cli_error(kExitUsage, Status::error("'maorl dataset export' needs --out FILE"));
  }
  const int exists = refuse_existing_dataset("export", options.out, wants_minari(options));
  if (exists >= 0) return exists;
  GridWorldConfig env;
  Status status = make_env_config(options, &env);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  Arena arena;
  status = arena.init("offline dataset", dataset_plan_bytes(env.layout, options.dataset));
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  Dataset dataset;
  status = generate_dataset(env, options.dataset, arena, &dataset);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  if (wants_minari(options)) {
    EpisodeStore episodes;
    episodes_from_rows(dataset, &episodes);
    MinariMetadata metadata = minari_metadata(options, env);
    char kind[32];
    std::snprintf(kind, sizeof(kind), "exhaustive_n%d", options.dataset.n_step);
    metadata.dataset_id = dataset_id(env, kind);
    metadata.algorithm_name = "exhaustive";
    // Each row is one stored step of n_step actions (its reward the discounted sum).
    metadata.step_actions = options.dataset.n_step;
    status = minari_write(options.out, episodes, metadata);
    if (!status.is_ok()) return cli_error(kExitRuntime, status);
    std::fprintf(stderr, "maorl: wrote %" PRId64 " transitions (one single-step episode each) to %s/data/main_data.hdf5\n",
                 dataset.count, options.out);
    return 0;
  }
  status = write_dataset_csv(dataset, options.out);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  std::fprintf(stderr, "maorl: wrote %" PRId64 " transitions to %s\n", dataset.count, options.out);
  return 0;
}

// Rows of a dataset file for --n-step/--gamma (CSV or Minari), into `arena`.
Status read_any_dataset(const Options& options, const char* path, Arena& arena, Dataset* dataset) {
  int64_t rows = 0;
  MAORL_TRY(dataset_file_count_rows(path, options.dataset.n_step, &rows));
  MAORL_TRY(arena.init("dataset import", dataset_plan_bytes_for_rows(rows)));
  if (!dataset_file_is_minari(path)) return read_dataset_csv(path, arena, dataset);
  return dataset_file_read(path, options.dataset.n_step, options.dataset.gamma, arena, dataset);
}

int dataset_import(const Options& options) {
  if (options.positional_count != 1) {
    return cli_error(kExitUsage, Status::error("'maorl dataset import' takes exactly one dataset file or folder"));
  }
  if (options.out == nullptr) return cli_error(kExitUsage, Status::error("'maorl dataset import' needs --out FILE.csv"));
  const int exists = refuse_existing_dataset("import", options.out, false);
  if (exists >= 0) return exists;
  Arena arena;
  Dataset dataset;
  Status status = read_any_dataset(options, options.positional[0], arena, &dataset);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  status = write_dataset_csv(dataset, options.out);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  std::fprintf(stderr, "maorl: wrote %" PRId64 " transitions to %s\n", dataset.count, options.out);
  return 0;
}

// The behaviour policy and the environment it acts in: a run's network in
// the run's own environment, or a scripted policy in the asked one. Returns
// -1 to go on, otherwise the exit code (after printing the error).
int choose_collect_policy(const Options& options, const char* run_dir, CollectConfig* config,
                          std::unique_ptr<SnapshotPolicy>* network, std::string* snapshot, GridWorldConfig* env) {
  Status status;
  if (run_dir != nullptr) {
    // The network acts in the environment it was trained in: another layout
    // or reward would be a different experiment, asked for by training there.
    if (options.env_set || options.reward_mode != nullptr || options.step_penalty_set || options.wall_penalty_set) {
      return cli_error(kExitUsage, Status::error("--policy run:%s acts in the run's own environment; drop --env, --reward-mode, "
                                            "--step-penalty and --wall-penalty", run_dir));
    }
    config->policy = BehaviourPolicy::Network;
    network->reset(new SnapshotPolicy());
    status = load_run_policy(run_dir, network->get(), snapshot);
    if (!status.is_ok()) return cli_error(kExitRuntime, status);
    config->network = network->get();
    *env = (*network)->env_cfg;
  } else {
    parse_behaviour_policy(options.policy, &config->policy);
    status = make_env_config(options, env);
    if (!status.is_ok()) return cli_error(kExitRuntime, status);
  }
  return -1;
}

// Episodes whose last step is a rewarded termination.
int64_t goals_reached(const EpisodeStore& episodes) {
  int64_t goals = 0;
  for (int64_t e = 0; e < episodes.episodes(); ++e) {
    const int64_t last = episodes.offset[e + 1] - 1;
    goals += episodes.terminations[last] != 0 && episodes.rewards[last] > 0.0;
  }
  return goals;
}

// The episodes as a Minari dataset, its algorithm_name naming the policy.
int write_collected_minari(const Options& options, const GridWorldConfig& env, const CollectConfig& config,
                           const char* run_dir, const std::string& snapshot, const EpisodeStore& episodes, int64_t goals) {
  MinariMetadata metadata = minari_metadata(options, env);
  metadata.dataset_id = dataset_id(env, behaviour_policy_name(config.policy));
  char algorithm[1200];
  if (run_dir != nullptr) {
    std::snprintf(algorithm, sizeof(algorithm), "run network %s (epsilon %g, seed %lld)", snapshot.c_str(),
                  config.epsilon < 0.0 ? behaviour_default_epsilon(config.policy) : config.epsilon, (long long)options.seed);
  } else {
    std::snprintf(algorithm, sizeof(algorithm), "%s (epsilon %g, seed %lld)", behaviour_policy_name(config.policy),
                  config.epsilon < 0.0 ? behaviour_default_epsilon(config.policy) : config.epsilon, (long long)options.seed);
  }
  metadata.algorithm_name = algorithm;
  metadata.step_actions = 1;
  const Status status = minari_write(options.out, episodes, metadata);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  std::fprintf(stderr, "maorl: wrote %" PRId64 " episodes, %" PRId64 " steps (%" PRId64 " reached the goal) to %s/data/main_data.hdf5\n",
               episodes.episodes(), episodes.steps(), goals, options.out);
  return 0;
}

// The episodes cut into n-step transitions, as a dataset CSV.
int write_collected_csv(const Options& options, const EpisodeStore& episodes, int64_t goals) {
  Arena arena;
  Status status = arena.init("collected dataset",
                             dataset_plan_bytes_for_rows(dataset_rows_from_episodes_count(episodes.view(), options.dataset.n_step)));
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  Dataset dataset;
  status = dataset_from_episodes(episodes.view(), options.dataset.n_step, options.dataset.gamma, "collected episodes",
                                 arena, &dataset);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  status = write_dataset_csv(dataset, options.out);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  std::fprintf(stderr, "maorl: wrote %" PRId64 " transitions from %" PRId64 " episodes (%" PRId64 " reached the goal) to %s\n",
               dataset.count, episodes.episodes(), goals, options.out);
  return 0;
}

int dataset_collect(const Options& options) {
  if (options.out == nullptr) return cli_error(kExitUsage, Status::error("'maorl dataset collect' needs --out FILE|DIR"));
  if (options.policy == nullptr) {
    return cli_error(kExitUsage, Status::error("'maorl dataset collect' needs --policy random|medium|expert"));
  }
  if (!options.episodes_set) return cli_error(kExitUsage, Status::error("'maorl dataset collect' needs --episodes N"));
  const int exists = refuse_existing_dataset("collect", options.out, wants_minari(options));
  if (exists >= 0) return exists;
  CollectConfig config;
  const char* run_dir = std::strncmp(options.policy, "run:", 4) == 0 ? options.policy + 4 : nullptr;
  std::unique_ptr<SnapshotPolicy> network;
  std::string snapshot;
  GridWorldConfig env;
  const int chosen = choose_collect_policy(options, run_dir, &config, &network, &snapshot, &env);
  if (chosen >= 0) return chosen;
  if (config.policy == BehaviourPolicy::Random && options.epsilon_set) {
    return cli_error(kExitUsage, Status::error("option --epsilon does not apply to the random policy (it is always random)"));
  }
  config.epsilon = options.epsilon_set ? options.epsilon : -1.0;
  config.episodes = options.episodes;
  config.seed = (uint64_t)options.seed;
  env.max_steps = options.max_steps;
  EpisodeStore episodes;
  const Status status = collect_episodes(env, config, &episodes);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  const int64_t goals = goals_reached(episodes);
  if (wants_minari(options)) return write_collected_minari(options, env, config, run_dir, snapshot, episodes, goals);
  return write_collected_csv(options, episodes, goals);
}

int dataset_info(const Options& options) {
  if (options.positional_count != 1) {
    return cli_error(kExitUsage, Status::error("'maorl dataset info' takes exactly one dataset file"));
  }
  const char* path = options.positional[0];
  Arena arena;
  Dataset dataset;
  const Status status = read_any_dataset(options, path, arena, &dataset);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  print_counts(dataset_counts(dataset));
  return finish_stdout();
}

}  // namespace

int cmd_env(int argc, char** argv) {
  skip_group_word("env", &argc, &argv);
  if (argc < 1) {
    return cli_error(kExitUsage, Status::error("'maorl env' needs a subcommand: show or transitions (see 'maorl env --help')"));
  }
  if (std::strcmp(argv[0], "--help") == 0 || std::strcmp(argv[0], "-h") == 0) {
    std::fputs(kEnvUsage, stdout);
    return 0;
  }
  const bool show = std::strcmp(argv[0], "show") == 0;
  const bool transitions = std::strcmp(argv[0], "transitions") == 0;
  if (!show && !transitions) {
    return cli_error(kExitUsage, Status::error("'maorl env' has no subcommand '%s' (expected show or transitions)", argv[0]));
  }
  Options options;
  static const int kShowOptions[] = {kOptEnv};
  static const int kTransitionOptions[] = {kOptEnv, kOptRewardMode, kOptStepPenalty, kOptWallPenalty};
  const Status status = show ? parse_options(argc, argv, "env show", kShowOptions, 1, &options)
                             : parse_options(argc, argv, "env transitions", kTransitionOptions, 4, &options);
  if (!status.is_ok()) return cli_error(kExitUsage, status);
  if (options.help) {
    std::fputs(kEnvUsage, stdout);
    return 0;
  }
  if (options.positional_count > 0) {
    return cli_error(kExitUsage, Status::error("'maorl env %s' takes no argument '%s' (use --env)", argv[0],
                                          options.positional[0]));
  }
  return show ? env_show(options) : env_transitions(options);
}

int cmd_dataset(int argc, char** argv) {
  skip_group_word("dataset", &argc, &argv);
  if (argc < 1) {
    return cli_error(kExitUsage, Status::error("'maorl dataset' needs a subcommand: export, collect, import, info or suite (see 'maorl dataset --help')"));
  }
  if (std::strcmp(argv[0], "--help") == 0 || std::strcmp(argv[0], "-h") == 0) {
    std::fputs(kDatasetUsage, stdout);
    return 0;
  }
  if (std::strcmp(argv[0], "suite") == 0) return cmd_dataset_suite(argc, argv);
  const bool do_export = std::strcmp(argv[0], "export") == 0;
  const bool info = std::strcmp(argv[0], "info") == 0;
  const bool import = std::strcmp(argv[0], "import") == 0;
  const bool collect = std::strcmp(argv[0], "collect") == 0;
  if (!do_export && !info && !import && !collect) {
    return cli_error(kExitUsage, Status::error("'maorl dataset' has no subcommand '%s' (expected export, collect, import, info or suite)",
                                          argv[0]));
  }
  Options options;
  static const int kExportOptions[] = {kOptEnv,      kOptNStep,      kOptIncludeLava, kOptExcludeNeighbours,
                                       kOptNoDedupe, kOptGamma,      kOptRewardMode,  kOptStepPenalty,
                                       kOptWallPenalty, kOptFormat, kOptOut};
  static const int kCollectOptions[] = {kOptEnv,    kOptPolicy,   kOptEpsilon,    kOptEpisodes,    kOptSeed,
                                        kOptMaxSteps, kOptNStep,  kOptGamma,      kOptRewardMode,  kOptStepPenalty,
                                        kOptWallPenalty, kOptFormat, kOptOut};
  static const int kImportOptions[] = {kOptNStep, kOptGamma, kOptOut};
  static const int kInfoOptions[] = {kOptNStep, kOptGamma};
  Status status;
  if (do_export) {
    status = parse_options(argc, argv, "dataset export", kExportOptions,
                           (int)(sizeof(kExportOptions) / sizeof(kExportOptions[0])), &options);
  } else if (collect) {
    status = parse_options(argc, argv, "dataset collect", kCollectOptions,
                           (int)(sizeof(kCollectOptions) / sizeof(kCollectOptions[0])), &options);
  } else if (import) {
    status = parse_options(argc, argv, "dataset import", kImportOptions, 3, &options);
  } else {
    status = parse_options(argc, argv, "dataset info", kInfoOptions, 2, &options);
  }
  if (!status.is_ok()) return cli_error(kExitUsage, status);
  if (options.help) {
    std::fputs(kDatasetUsage, stdout);
    return 0;
  }
  if ((do_export || collect) && options.positional_count > 0) {
    return cli_error(kExitUsage, Status::error("'maorl dataset %s' takes no argument '%s' (use --out FILE)", argv[0],
                                          options.positional[0]));
  }
  if (do_export) return dataset_export(options);
  if (collect) return dataset_collect(options);
  if (import) return dataset_import(options);
  return dataset_info(options);
}

}  // namespace maorl
