#include "harness/cmd_env.h"

#include <getopt.h>

#include <cerrno>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "env/dataset.h"
#include "env/gridworld.h"

namespace maorl {
namespace {

constexpr int kExitRuntime = 1;
constexpr int kExitUsage = 2;

int fail(int exit_code, const Status& status) {
  std::fprintf(stderr, "maorl: error: %s\n", status.message());
  return exit_code;
}

const char* const kEnvUsage =
    "usage: maorl env show [--env v0|v1|FILE]\n"
    "       maorl env transitions [--env v0|v1|FILE] [--reward-mode small|large]\n"
    "                             [--step-penalty X] [--wall-penalty X]\n";
const char* const kDatasetUsage =
    "usage: maorl dataset export [--env v0|v1|FILE] [--n-step N] [--include-lava-actions]\n"
    "                            [--exclude-lava-neighbours] [--no-deduplicate] [--gamma G]\n"
    "                            [--reward-mode small|large] [--step-penalty X] [--wall-penalty X]\n"
    "                            [--format csv] --out FILE\n"
    "       maorl dataset info FILE\n";

// Everything the env and dataset subcommands can be told.
struct Options {
  const char* env = "v0";
  const char* reward_mode = nullptr;  // "small" or "large"; nullptr = small
  bool step_penalty_set = false;
  double step_penalty = 0.0;
  bool wall_penalty_set = false;
  double wall_penalty = 0.0;
  DatasetConfig dataset;
  const char* format = nullptr;
  const char* out = nullptr;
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
    switch (id) {
      case kOptEnv: options->env = optarg; break;
      case kOptRewardMode:
        if (std::strcmp(optarg, "small") != 0 && std::strcmp(optarg, "large") != 0) {
          return Status::error("option --reward-mode expects 'small' or 'large', got '%s'", optarg);
        }
        options->reward_mode = optarg;
        break;
      case kOptStepPenalty:
        MAORL_TRY(parse_double("step-penalty", optarg, &options->step_penalty));
        options->step_penalty_set = true;
        break;
      case kOptWallPenalty:
        MAORL_TRY(parse_double("wall-penalty", optarg, &options->wall_penalty));
        options->wall_penalty_set = true;
        break;
      case kOptNStep:
        MAORL_TRY(parse_int("n-step", optarg, &options->dataset.n_step));
        if (options->dataset.n_step < 1 || options->dataset.n_step > kDatasetStepsMax) {
          return Status::error("option --n-step is %d, but it must be between 1 and %d", options->dataset.n_step,
                               kDatasetStepsMax);
        }
        break;
      case kOptIncludeLava: options->dataset.include_lava_actions = true; break;
      case kOptExcludeNeighbours: options->dataset.exclude_lava_neighbours = true; break;
      case kOptNoDedupe: options->dataset.deduplicate = false; break;
      case kOptGamma:
        MAORL_TRY(parse_double("gamma", optarg, &options->dataset.gamma));
        if (!(options->dataset.gamma > 0.0 && options->dataset.gamma <= 1.0)) {
          return Status::error("option --gamma is %s, but it must be in (0, 1]", optarg);
        }
        break;
      case kOptFormat:
        if (std::strcmp(optarg, "csv") != 0) {
          return Status::error("option --format: unknown format '%s' (supported: csv)", optarg);
        }
        options->format = optarg;
        break;
      case kOptOut: options->out = optarg; break;
      case kOptHelp: options->help = true; break;
      default: return Status::error("'maorl %s': internal option parsing error", command);
    }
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
    return fail(kExitRuntime, Status::error("writing to standard output failed"));
  }
  return 0;
}

int env_show(const Options& options) {
  GridWorldConfig cfg;
  const Status status = make_env_config(options, &cfg);
  if (!status.is_ok()) return fail(kExitRuntime, status);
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
  if (!status.is_ok()) return fail(kExitRuntime, status);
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

int dataset_export(const Options& options) {
  if (options.out == nullptr) {
    return fail(kExitUsage, Status::error("'maorl dataset export' needs --out FILE"));
  }
  GridWorldConfig env;
  Status status = make_env_config(options, &env);
  if (!status.is_ok()) return fail(kExitRuntime, status);
  Arena arena;
  status = arena.init("offline dataset", dataset_plan_bytes(env.layout, options.dataset));
  if (!status.is_ok()) return fail(kExitRuntime, status);
  Dataset dataset;
  status = generate_dataset(env, options.dataset, arena, &dataset);
  if (!status.is_ok()) return fail(kExitRuntime, status);
  status = write_dataset_csv(dataset, options.out);
  if (!status.is_ok()) return fail(kExitRuntime, status);
  std::fprintf(stderr, "maorl: wrote %" PRId64 " transitions to %s\n", dataset.count, options.out);
  return 0;
}

int dataset_info(const Options& options) {
  if (options.positional_count != 1) {
    return fail(kExitUsage, Status::error("'maorl dataset info' takes exactly one dataset file"));
  }
  const char* path = options.positional[0];
  int64_t rows = 0;
  Status status = count_dataset_csv_rows(path, &rows);
  if (!status.is_ok()) return fail(kExitRuntime, status);
  Arena arena;
  status = arena.init("dataset import", dataset_plan_bytes_for_rows(rows));
  if (!status.is_ok()) return fail(kExitRuntime, status);
  Dataset dataset;
  status = read_dataset_csv(path, arena, &dataset);
  if (!status.is_ok()) return fail(kExitRuntime, status);
  print_counts(dataset_counts(dataset));
  return finish_stdout();
}

}  // namespace

int cmd_env(int argc, char** argv) {
  skip_group_word("env", &argc, &argv);
  if (argc < 1) {
    return fail(kExitUsage, Status::error("'maorl env' needs a subcommand: show or transitions (see 'maorl env --help')"));
  }
  if (std::strcmp(argv[0], "--help") == 0 || std::strcmp(argv[0], "-h") == 0) {
    std::fputs(kEnvUsage, stdout);
    return 0;
  }
  const bool show = std::strcmp(argv[0], "show") == 0;
  const bool transitions = std::strcmp(argv[0], "transitions") == 0;
  if (!show && !transitions) {
    return fail(kExitUsage, Status::error("'maorl env' has no subcommand '%s' (expected show or transitions)", argv[0]));
  }
  Options options;
  static const int kShowOptions[] = {kOptEnv};
  static const int kTransitionOptions[] = {kOptEnv, kOptRewardMode, kOptStepPenalty, kOptWallPenalty};
  const Status status = show ? parse_options(argc, argv, "env show", kShowOptions, 1, &options)
                             : parse_options(argc, argv, "env transitions", kTransitionOptions, 4, &options);
  if (!status.is_ok()) return fail(kExitUsage, status);
  if (options.help) {
    std::fputs(kEnvUsage, stdout);
    return 0;
  }
  if (options.positional_count > 0) {
    return fail(kExitUsage, Status::error("'maorl env %s' takes no argument '%s' (use --env)", argv[0],
                                          options.positional[0]));
  }
  return show ? env_show(options) : env_transitions(options);
}

int cmd_dataset(int argc, char** argv) {
  skip_group_word("dataset", &argc, &argv);
  if (argc < 1) {
    return fail(kExitUsage, Status::error("'maorl dataset' needs a subcommand: export or info (see 'maorl dataset --help')"));
  }
  if (std::strcmp(argv[0], "--help") == 0 || std::strcmp(argv[0], "-h") == 0) {
    std::fputs(kDatasetUsage, stdout);
    return 0;
  }
  const bool do_export = std::strcmp(argv[0], "export") == 0;
  const bool info = std::strcmp(argv[0], "info") == 0;
  if (!do_export && !info) {
    return fail(kExitUsage, Status::error("'maorl dataset' has no subcommand '%s' (expected export or info)", argv[0]));
  }
  Options options;
  static const int kExportOptions[] = {kOptEnv,      kOptNStep,      kOptIncludeLava, kOptExcludeNeighbours,
                                       kOptNoDedupe, kOptGamma,      kOptRewardMode,  kOptStepPenalty,
                                       kOptWallPenalty, kOptFormat, kOptOut};
  const Status status = do_export ? parse_options(argc, argv, "dataset export", kExportOptions,
                                                  (int)(sizeof(kExportOptions) / sizeof(kExportOptions[0])), &options)
                                  : parse_options(argc, argv, "dataset info", nullptr, 0, &options);
  if (!status.is_ok()) return fail(kExitUsage, status);
  if (options.help) {
    std::fputs(kDatasetUsage, stdout);
    return 0;
  }
  if (do_export && options.positional_count > 0) {
    return fail(kExitUsage, Status::error("'maorl dataset export' takes no argument '%s' (use --out FILE)",
                                          options.positional[0]));
  }
  return do_export ? dataset_export(options) : dataset_info(options);
}

}  // namespace maorl
