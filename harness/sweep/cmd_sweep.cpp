// maorl sweep: the report's final-performance experiment (§6.1.3) as a grid
// of independent runs. Each (env, agent, seed) is its own `maorl run`
// process of this same binary, so a run inside a sweep is byte-for-byte the
// run a user would start by hand, and a crash of one run cannot touch the
// others. The sweep only schedules processes, inspects run folders and
// aggregates their summary.json files; it never links a run's engine state.
//
// Like cmd_run.cpp this file reads the wall clock, but only for the progress
// line: nothing it measures feeds back into a run.
#include "harness/io/files.h"
#include "harness/io/cli.h"
#include "harness/sweep/cmd_sweep.h"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cinttypes>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <csignal>
#include <cstring>
#include <dirent.h>
#include <limits>
#include <fcntl.h>
#include <spawn.h>
#include <sys/file.h>
#include <string>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>
#include <vector>

#include "env/layout.h"
#include "harness/io/json_io.h"
#include "harness/io/progress.h"
#include "harness/engine/run_config.h"
#include "harness/report/run_scores.h"
#include "harness/report/stats.h"
#include "harness/sweep/sweep_variants.h"

extern char** environ;

namespace maorl {
namespace {

using Clock = std::chrono::steady_clock;

// Interrupted runs continue from their latest snapshot; at this interval a
// v0 episode (at most 1764 steps) loses at most a few seconds of work while
// snapshots stay a small share of the run's disk use.
constexpr int64_t kDefaultSnapshotEverySteps = 20000;
// A gradalign snapshot holds the kernel state and buffers (about 80 MB on
// v0), and a 300-episode run can pass 25 intervals: keeping every snapshot
// of a 42-run grid would take tens of GB. Resuming needs only the latest,
// and `maorl verify` replays from the seed to the first kept one, so by
// default the sweep keeps the last two (the final one always among them).
constexpr int64_t kDefaultKeepSnapshots = 2;
constexpr int64_t kMaxSeeds = 100000;
// A statistic that is undefined (no seeds, or a spread of one seed).
constexpr double kUndefined = std::numeric_limits<double>::quiet_NaN();
constexpr int kMaxSets = 64;
// The report's §6.1.3 final greedy returns (mean over 7 seeds); docs/decisions.md D42.
struct ReportNumber {
  const char* env;
  const char* agent;
  double final_return_mean;
};
constexpr ReportNumber kReportNumbers[] = {
    {"v0", "offline", -2.949}, {"v0", "gradalign", -0.428}, {"v0", "online", -0.174},
    {"v1", "offline", 0.0},    {"v1", "gradalign", 0.42},   {"v1", "online", 0.39},
};

struct SweepOptions {
  std::vector<std::string> envs{"v0", "v1"};
  std::vector<std::string> agents{"offline", "gradalign", "online"};
  std::vector<int64_t> seeds{0, 1, 2, 3, 4, 5, 6};
  std::string episodes;  // empty: the configuration's run.episodes
  int64_t jobs = 0;      // 0: one per online core
  bool jobs_given = false;
  int64_t snapshot_every = kDefaultSnapshotEverySteps;
  int64_t keep_snapshots = kDefaultKeepSnapshots;  // 0: keep all
  std::vector<std::string> sets;
  std::string config_path;
  std::string out_dir;
  std::string variants_path;  // --variants FILE.toml; empty: one sweep
  bool emit_slurm = false;
  bool aggregate_only = false;
};

// One cell of the grid and where its run folder lives.
struct RunSpec {
  std::string env;
  std::string env_label;  // "v0", or a map file's name without folder and extension
  std::string agent;
  int64_t seed = 0;
  std::string name;  // <env_label>-<agent>-seed<seed>
  std::string dir;   // <out>/runs/<name>
  std::vector<std::string> args;  // its `maorl run` arguments (a variant's runs differ in their --set options)
};

// One variant of a --variants sweep (or the whole sweep without one): its
// options as the equivalent plain sweep would have them, and its runs' range
// in the sweep's list of runs.
struct SubSweep {
  std::string variant;  // empty without --variants
  SweepOptions options;
  size_t first_run;
  size_t run_count;
};

// What a run folder holds when the sweep starts, and so what to do with it.
enum class FolderState {
  kFresh,     // no folder, an empty one, or one with only log.txt: start the run
  kFinished,  // summary.json with a state hash: skip
  kResume,    // metrics.csv and a snapshot but no summary: continue in place
  kRestart,   // metrics.csv and no snapshot: move aside and start again
};

struct FolderInspection {
  FolderState state = FolderState::kFresh;
  std::string latest_snapshot;
  std::string state_hash;
};

// The fields of a finished run's summary.json and metrics.csv the table uses.
struct RunResult {
  bool present = false;
  std::string state_hash;
  double final_greedy_return = 0.0;
  double greedy_success_rate = 0.0;
  double explore_success_rate = 0.0;
  double train_success_rate = 0.0;
  int64_t first_success_episode = -1;
  double wall_seconds = 0.0;
  double final_explore_return = 0.0;
  double final_greedy_distance = 0.0;
  // The two per-run scores of the rliable statistics, from metrics.csv: the
  // mean greedy return and the share of greedy evaluations that reached the
  // goal, over the last kLastEvaluations episodes (all, in shorter runs).
  double last50_return = 0.0;
  double last50_success = 0.0;
};

bool is_regular_file(const std::string& path) {
  struct stat info;
  return ::stat(path.c_str(), &info) == 0 && S_ISREG(info.st_mode);
}

// Table and script files are rewritten whole on every sweep; temp + rename
// keeps a reader (or a crash) from ever seeing half a table.
Status write_text_file(const std::string& path, const std::string& text, mode_t mode) {
  const std::string temp = path + ".tmp";
  const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, mode);
  if (fd < 0) return Status::error("cannot write '%s': %s", temp.c_str(), std::strerror(errno));
  size_t written = 0;
  while (written < text.size()) {
    const ssize_t n = ::write(fd, text.data() + written, text.size() - written);
    if (n <= 0) break;
    written += (size_t)n;
  }
  const bool ok = written == text.size() && ::fsync(fd) == 0;
  ::close(fd);
  if (!ok || ::rename(temp.c_str(), path.c_str()) != 0) {
    ::unlink(temp.c_str());
    return Status::error("cannot write '%s' (disk full?)", path.c_str());
  }
  return Status::ok();
}

std::string absolute_path(const std::string& path) {
  if (!path.empty() && path[0] == '/') return path;
  char cwd[PATH_MAX];
  if (::getcwd(cwd, sizeof(cwd)) == nullptr) return path;
  return std::string(cwd) + "/" + path;
}

std::string join(const std::vector<std::string>& items, const char* separator) {
  std::string out;
  for (size_t i = 0; i < items.size(); ++i) out += (i == 0 ? "" : separator) + items[i];
  return out;
}

// ---------------------------------------------------------------------------
// Command line.

bool parse_int64_text(const char* text, int64_t* out) {
  if (text == nullptr || *text == '\0') return false;
  errno = 0;
  char* end = nullptr;
  const long long value = std::strtoll(text, &end, 10);
  if (errno != 0 || end == text || *end != '\0') return false;
  *out = (int64_t)value;
  return true;
}

// "0-6", "0,2,5", "0-2,7": inclusive ranges and single seeds, each at most once.
Status parse_seed_list(const char* text, std::vector<int64_t>* seeds) {
  seeds->clear();
  const std::string list = text;
  if (list.empty()) return Status::error("--seeds is empty; give seeds like 0-6, 0,2,5 or 0-2,7");
  size_t start = 0;
  while (start <= list.size()) {
    size_t comma = list.find(',', start);
    if (comma == std::string::npos) comma = list.size();
    const std::string item = list.substr(start, comma - start);
    const size_t dash = item.find('-', 1);
    int64_t first = 0;
    int64_t last = 0;
    const bool parsed = dash == std::string::npos
                            ? parse_int64_text(item.c_str(), &first) && (last = first, true)
                            : parse_int64_text(item.substr(0, dash).c_str(), &first) &&
                                  parse_int64_text(item.substr(dash + 1).c_str(), &last);
    if (!parsed || first < 0 || last < 0) {
      return Status::error("--seeds item '%s' is not a seed or a range of non-negative integers (like 0-6, 0,2,5 or 0-2,7)",
                           item.c_str());
    }
    if (last < first) {
      return Status::error("--seeds range '%s' runs backwards (%" PRId64 " > %" PRId64 "); write it as %" PRId64 "-%" PRId64,
                           item.c_str(), first, last, last, first);
    }
    if (last - first >= kMaxSeeds || (int64_t)seeds->size() + (last - first + 1) > kMaxSeeds) {
      return Status::error("--seeds '%s' asks for more than %" PRId64 " seeds", text, kMaxSeeds);
    }
    for (int64_t seed = first; seed <= last; ++seed) {
      for (int64_t seen : *seeds) {
        if (seen == seed) return Status::error("--seeds lists seed %" PRId64 " twice ('%s')", seed, text);
      }
      seeds->push_back(seed);
    }
    start = comma + 1;
  }
  return Status::ok();
}

Status parse_name_list(const char* flag, const char* text, std::vector<std::string>* names) {
  names->clear();
  const std::string list = text;
  size_t start = 0;
  while (start <= list.size()) {
    size_t comma = list.find(',', start);
    if (comma == std::string::npos) comma = list.size();
    const std::string item = list.substr(start, comma - start);
    if (item.empty()) return Status::error("%s '%s' has an empty entry", flag, text);
    for (const std::string& seen : *names) {
      if (seen == item) return Status::error("%s lists '%s' twice", flag, item.c_str());
    }
    names->push_back(item);
    start = comma + 1;
  }
  return Status::ok();
}

// Accepts both "--flag value" and "--flag=value", like getopt_long in `run`.
bool take_value(int argc, char** argv, int* i, const char* flag, const char** value) {
  const size_t length = std::strlen(flag);
  if (std::strncmp(argv[*i], flag, length) != 0) return false;
  if (argv[*i][length] == '=') {
    *value = argv[*i] + length + 1;
    return true;
  }
  if (argv[*i][length] != '\0') return false;
  *value = *i + 1 < argc ? argv[++*i] : nullptr;
  return true;
}

Status parse_sweep_options(int argc, char** argv, SweepOptions* out) {
  for (int i = 1; i < argc; ++i) {
    const char* value = nullptr;
    const char* flag = argv[i];
    if (std::strcmp(flag, "--aggregate-only") == 0) {
      out->aggregate_only = true;
      continue;
    }
    bool known = true;
    if (take_value(argc, argv, &i, "--envs", &value)) {
      if (value == nullptr) return Status::error("--envs needs a value like v0,v1");
      MAORL_TRY(parse_name_list("--envs", value, &out->envs));
    } else if (take_value(argc, argv, &i, "--agents", &value)) {
      if (value == nullptr) return Status::error("--agents needs a value like offline,gradalign,online");
      MAORL_TRY(parse_name_list("--agents", value, &out->agents));
      for (const std::string& agent : out->agents) {
        bool found = false;
        std::string choices;
        for (int a = 0; a < kAgentCount; ++a) {
          found = found || agent == kAgentNames[a];
          choices += (a > 0 ? ", " : "") + std::string(kAgentNames[a]);
        }
        if (!found) return Status::error("--agents: unknown agent '%s' (choose from %s)", agent.c_str(), choices.c_str());
      }
    } else if (take_value(argc, argv, &i, "--seeds", &value)) {
      if (value == nullptr) return Status::error("--seeds needs a value like 0-6, 0,2,5 or 0-2,7");
      MAORL_TRY(parse_seed_list(value, &out->seeds));
    } else if (take_value(argc, argv, &i, "--episodes", &value)) {
      int64_t episodes = 0;
      if (!parse_int64_text(value, &episodes) || episodes < 1 || episodes > INT32_MAX) {
        return Status::error("--episodes expects a positive integer, got '%s'", value == nullptr ? "" : value);
      }
      out->episodes = value;
    } else if (take_value(argc, argv, &i, "--jobs", &value)) {
      if (!parse_int64_text(value, &out->jobs) || out->jobs < 1 || out->jobs > 4096) {
        return Status::error("--jobs expects an integer from 1 to 4096, got '%s'", value == nullptr ? "" : value);
      }
      out->jobs_given = true;
    } else if (take_value(argc, argv, &i, "--snapshot-every", &value)) {
      if (!parse_int64_text(value, &out->snapshot_every) || out->snapshot_every < 0) {
        return Status::error("--snapshot-every expects a number of steps (0 = only the final snapshot), got '%s'",
                             value == nullptr ? "" : value);
      }
    } else if (take_value(argc, argv, &i, "--keep-snapshots", &value)) {
      if (!parse_int64_text(value, &out->keep_snapshots) || out->keep_snapshots < 0) {
        return Status::error("--keep-snapshots expects how many of a run's latest snapshots to keep (0 = all), got '%s'",
                             value == nullptr ? "" : value);
      }
    } else if (take_value(argc, argv, &i, "--set", &value)) {
      if (value == nullptr) return Status::error("--set needs a value like table.key=value");
      if ((int)out->sets.size() == kMaxSets) return Status::error("too many --set options (at most %d)", kMaxSets);
      out->sets.push_back(value);
    } else if (take_value(argc, argv, &i, "--config", &value)) {
      if (value == nullptr) return Status::error("--config needs a TOML file");
      out->config_path = value;
    } else if (take_value(argc, argv, &i, "--out", &value)) {
      if (value == nullptr || *value == '\0') return Status::error("--out needs a folder");
      out->out_dir = value;
      while (out->out_dir.size() > 1 && out->out_dir.back() == '/') out->out_dir.pop_back();
    } else if (take_value(argc, argv, &i, "--variants", &value)) {
      if (value == nullptr || *value == '\0') return Status::error("--variants needs a TOML file of [variant.NAME] tables");
      out->variants_path = value;
    } else if (take_value(argc, argv, &i, "--emit", &value)) {
      if (value == nullptr || std::strcmp(value, "slurm") != 0) {
        return Status::error("--emit knows only 'slurm', got '%s'", value == nullptr ? "" : value);
      }
      out->emit_slurm = true;
    } else {
      known = false;
    }
    if (!known) {
      if (flag[0] == '-') return Status::error("'maorl sweep' does not know the option '%s' (see maorl help)", flag);
      return Status::error("'maorl sweep' takes no positional argument '%s'", flag);
    }
  }
  if (out->out_dir.empty()) return Status::error("'maorl sweep' needs --out DIR for the run folders and the table");
  if (out->emit_slurm && out->aggregate_only) return Status::error("--emit slurm and --aggregate-only exclude each other");
  if (out->emit_slurm && !out->variants_path.empty()) {
    return Status::error("--emit slurm does not support --variants; emit one array per variant with --out OUT/<variant> and its --set options");
  }
  if (out->jobs == 0) {
    const long cores = ::sysconf(_SC_NPROCESSORS_ONLN);
    out->jobs = cores > 0 ? cores : 1;
  }
  return Status::ok();
}

// A built-in layout keeps its name; a map file is named by its file name
// without folder and extension, so the run folder name stays a plain word.
std::string env_label(const std::string& env) {
  std::string label = env;
  const size_t slash = label.find_last_of('/');
  if (slash != std::string::npos) label = label.substr(slash + 1);
  const size_t dot = label.find_last_of('.');
  if (dot != std::string::npos && dot > 0) label = label.substr(0, dot);
  return label;
}

// The flags every run of the sweep shares, in the order `maorl run` is given them.
std::vector<std::string> common_run_flags(const SweepOptions& options) {
  std::vector<std::string> flags;
  if (!options.config_path.empty()) flags.insert(flags.end(), {"--config", options.config_path});
  if (!options.episodes.empty()) flags.insert(flags.end(), {"--episodes", options.episodes});
  flags.insert(flags.end(), {"--snapshot-every", std::to_string(options.snapshot_every)});
  for (const std::string& set : options.sets) flags.insert(flags.end(), {"--set", set});
  return flags;
}

std::vector<std::string> run_arguments(const SweepOptions& options, const RunSpec& run) {
  std::vector<std::string> args{"run", "--env", run.env, "--agent", run.agent, "--seed", std::to_string(run.seed)};
  const std::vector<std::string> common = common_run_flags(options);
  args.insert(args.end(), common.begin(), common.end());
  args.insert(args.end(), {"--out", run.dir});
  return args;
}

// Resolves a run's configuration exactly as its `maorl run` process will, so
// a bad --set, --config or --env stops the sweep before anything starts.
Status resolve_run_config(const RunSpec& run, RunConfig* config) {
  std::vector<std::string> args = run.args;
  std::vector<char*> argv;
  for (std::string& arg : args) argv.push_back(arg.data());
  argv.push_back(nullptr);
  RunCommandLine* cl = new (std::nothrow) RunCommandLine();
  if (cl == nullptr) return Status::error("out of memory");
  Status status = parse_run_command_line((int)args.size(), argv.data(), "sweep", cl);
  if (status.is_ok()) *config = cl->config;
  delete cl;
  return status;
}

std::vector<RunSpec> make_runs(const SweepOptions& options) {
  std::vector<RunSpec> runs;
  for (const std::string& env : options.envs) {
    for (const std::string& agent : options.agents) {
      for (int64_t seed : options.seeds) {
        RunSpec run;
        run.env = env;
        run.env_label = env_label(env);
        run.agent = agent;
        run.seed = seed;
        run.name = run.env_label + "-" + agent + "-seed" + std::to_string(seed);
        run.dir = options.out_dir + "/runs/" + run.name;
        run.args = run_arguments(options, run);
        runs.push_back(run);
      }
    }
  }
  return runs;
}

// The sweep command line in canonical form: the table records it, and the
// Slurm aggregation job runs it with --aggregate-only.
std::string sweep_command_line(const SweepOptions& options, const char* binary, bool aggregate_only);

// ---------------------------------------------------------------------------
// Run folders.

// A run folder's summary.json, parsed (harness/io/json_io.h). False, with
// *problem naming the file, when it cannot be read or is not a JSON object.
bool read_summary(const std::string& dir, Json* summary, std::string* problem) {
  const Status status = json_read_object_file(dir + "/summary.json", summary);
  if (status.is_ok()) return true;
  *problem = status.message();
  return false;
}

// The snapshot file names of a run folder, oldest first.
std::vector<std::string> snapshot_names(const std::string& dir) {
  std::vector<std::string> names;
  DIR* listing = ::opendir((dir + "/snapshots").c_str());
  if (listing == nullptr) return names;
  while (dirent* entry = ::readdir(listing)) {
    const std::string name = entry->d_name;
    // step_<12 digits>.snap: zero padding makes the name order the step order,
    // and a .snap.tmp left by a crash mid-write is not a snapshot.
    const bool snapshot = name.size() == 22 && name.compare(0, 5, "step_") == 0 && name.compare(17, 5, ".snap") == 0;
    if (snapshot) names.push_back(name);
  }
  ::closedir(listing);
  std::sort(names.begin(), names.end());
  return names;
}

std::string latest_snapshot(const std::string& dir) {
  const std::vector<std::string> names = snapshot_names(dir);
  return names.empty() ? "" : dir + "/snapshots/" + names.back();
}

// Removes all but the latest `keep` snapshots of a run this sweep started.
// Safe while the run is still going: it writes each snapshot under a
// temporary name and renames it, and never reads an older one.
void prune_snapshots(const std::string& dir, int64_t keep) {
  if (keep <= 0) return;
  const std::vector<std::string> names = snapshot_names(dir);
  for (size_t i = 0; i + (size_t)keep < names.size(); ++i) ::unlink((dir + "/snapshots/" + names[i]).c_str());
}

FolderInspection inspect_run_folder(const std::string& dir) {
  FolderInspection inspection;
  if (path_exists(dir + "/summary.json")) {
    Json summary;
    std::string problem;
    if (read_summary(dir, &summary, &problem)) {
      json_get_string(summary, "state_hash", &inspection.state_hash);
      if (!inspection.state_hash.empty()) {
        inspection.state = FolderState::kFinished;
        return inspection;
      }
    } else {
      // Not a finished run then: resumed from its latest snapshot (which
      // rewrites summary.json) or restarted, as a run without one would be.
      std::fprintf(stderr, "maorl sweep: warning: %s; treating the run as unfinished\n", problem.c_str());
    }
  }
  if (!path_exists(dir + "/metrics.csv") && !path_exists(dir + "/summary.json")) return inspection;
  inspection.latest_snapshot = latest_snapshot(dir);
  inspection.state = inspection.latest_snapshot.empty() ? FolderState::kRestart : FolderState::kResume;
  return inspection;
}

// A folder made by an earlier sweep with other settings must not be skipped
// or continued as if it were this sweep's run. The snapshot interval does not
// change a run's results, so it is left out of the comparison.
Status check_folder_config(const RunSpec& run, const RunConfig& wanted) {
  std::string text;
  const std::string path = run.dir + "/config.toml";
  if (!read_text_file(path, &text)) return Status::ok();
  RunConfig* found = new (std::nothrow) RunConfig();
  RunConfig* expected = new (std::nothrow) RunConfig(wanted);
  if (found == nullptr || expected == nullptr) {
    delete found;
    delete expected;
    return Status::error("out of memory");
  }
  Status status = parse_run_config_toml(text.data(), text.size(), path.c_str(), found);
  if (status.is_ok()) {
    expected->run.snapshot_every = found->run.snapshot_every;
    if (run_config_hash(*found) != run_config_hash(*expected)) {
      status = Status::error("run folder '%s' was made with a different configuration than this sweep asks for; use another --out, "
                             "or move the folder away",
                             run.dir.c_str());
    }
  }
  delete found;
  delete expected;
  return status;
}

// Keeps the user's partial data: DIR/runs/E-A-seedS.partial-<n>.
Status move_aside(const std::string& dir, std::string* moved_to) {
  for (int n = 0; n < 10000; ++n) {
    const std::string target = dir + ".partial-" + std::to_string(n);
    if (path_exists(target)) continue;
    if (::rename(dir.c_str(), target.c_str()) != 0) {
      return Status::error("cannot move the interrupted run '%s' aside to '%s': %s", dir.c_str(), target.c_str(), std::strerror(errno));
    }
    *moved_to = target;
    return Status::ok();
  }
  return Status::error("too many '%s.partial-<n>' folders; clean some up", dir.c_str());
}

RunResult read_run_result(const RunSpec& run, std::string* problem) {
  RunResult result;
  if (!path_exists(run.dir + "/summary.json")) return result;
  Json summary;
  if (!read_summary(run.dir, &summary, problem)) return result;
  json_get_string(summary, "state_hash", &result.state_hash);
  double first_success = -1.0;
  const bool complete = !result.state_hash.empty() && json_get_number(summary, "final_greedy_return", &result.final_greedy_return) &&
                        json_get_number(summary, "greedy_success_rate_last50", &result.greedy_success_rate) &&
                        json_get_number(summary, "explore_success_rate_last50", &result.explore_success_rate) &&
                        json_get_number(summary, "train_success_rate_last50", &result.train_success_rate) &&
                        json_get_number(summary, "first_greedy_success_episode", &first_success) &&
                        json_get_number(summary, "wall_seconds", &result.wall_seconds);
  if (!complete) {
    *problem = run.dir + "/summary.json lacks a field the table needs";
    return result;
  }
  result.first_success_episode = (int64_t)first_success;
  // The epsilon-0.05 return and the greedy distance to the goal of the last
  // episode are not in summary.json; the last metrics.csv row has them
  // (columns documented in cmd_run.cpp's header line).
  std::string metrics;
  if (!read_text_file(run.dir + "/metrics.csv", &metrics)) {
    *problem = "cannot read " + run.dir + "/metrics.csv";
    return result;
  }
  RunScores scores;
  if (!run_scores_from_metrics(std::move(metrics), run.dir + "/metrics.csv", &scores, problem)) return result;
  result.final_greedy_distance = scores.final_greedy_distance;
  result.final_explore_return = scores.final_explore_return;
  result.last50_return = scores.last50_return;
  result.last50_success = scores.last50_success;
  result.present = true;
  return result;
}

// ---------------------------------------------------------------------------
// Processes.

std::string self_binary() {
  char path[PATH_MAX];
  const ssize_t n = ::readlink("/proc/self/exe", path, sizeof(path) - 1);
  if (n <= 0) return "";
  path[n] = '\0';
  return path;
}

// Starts `binary args...` with stdin from /dev/null and stdout and stderr
// appended to log_path (a resumed run keeps the log of its first part).
Status spawn_run(const std::string& binary, const std::vector<std::string>& args, const std::string& log_path, pid_t* pid) {
  std::vector<std::string> full{binary};
  full.insert(full.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& arg : full) argv.push_back(arg.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  // MAORL_SWEEP_PID makes the run die with this process (harness/cli/main.cpp),
  // so a sweep killed by SIGKILL leaves no orphan writing into a folder
  // that its rerun resumes.
  std::vector<std::string> environment{"MAORL_SWEEP_PID=" + std::to_string((long long)::getpid())};
  for (char** e = environ; *e != nullptr; ++e) {
    if (std::strncmp(*e, "MAORL_SWEEP_PID=", 16) != 0) environment.push_back(*e);
  }
  std::vector<char*> envp;
  for (std::string& e : environment) envp.push_back(e.data());
  envp.push_back(nullptr);
  const int error = posix_spawn(pid, binary.c_str(), &actions, nullptr, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&actions);
  if (error != 0) return Status::error("cannot start '%s': %s", binary.c_str(), std::strerror(error));
  return Status::ok();
}

// Set by SIGINT/SIGTERM: the sweep stops its runs (they continue on the next
// sweep from their latest snapshot) instead of leaving them orphaned.
volatile std::sig_atomic_t g_stop_signal = 0;

void on_stop_signal(int signal_number) { g_stop_signal = signal_number; }

struct RunningRun {
  pid_t pid;
  size_t run;
  Clock::time_point started;
};

struct Progress {
  size_t total = 0;
  size_t done = 0;  // finished now or before (skipped), or failed
  size_t skipped = 0;
  size_t failed = 0;
  Clock::time_point started;
  ProgressReporter* reporter = nullptr;
};

// The sweep's status: counts, elapsed, and the ETA from the runs this
// sweep has completed (skipped ones took no time). With an event: when stderr
// is not a terminal, one line with the event at its end, as before; on a
// terminal the event is a line of its own above the status line.
void print_progress(const Progress& progress, size_t running, const char* event) {
  const double elapsed = std::chrono::duration<double>(Clock::now() - progress.started).count();
  char status[512];
  std::snprintf(status, sizeof(status), "maorl sweep: %zu/%zu done (%zu skipped), %zu running, %zu failed, elapsed %s, %s",
                progress.done, progress.total, progress.skipped, running, progress.failed, format_duration(elapsed).c_str(),
                eta_text(elapsed, (double)(progress.done - progress.skipped), (double)(progress.total - progress.done)).c_str());
  if (progress.reporter->terminal()) {
    const std::string text = status;
    if (event[0] != '\0') {
      progress.reporter->line(std::string("maorl sweep: ") + event, &text);
    } else {
      progress.reporter->status(text);
    }
  } else {
    progress.reporter->status(std::string(status) + (event[0] != '\0' ? "  " : "") + event);
  }
}

void sleep_milliseconds(long milliseconds) {
  timespec pause{milliseconds / 1000, (milliseconds % 1000) * 1000000L};
  while (::nanosleep(&pause, &pause) != 0 && errno == EINTR) {
  }
}

// Runs every unfinished run, at most options.jobs at a time. Returns the
// number of runs that failed (a failure does not stop the others).
// A run that failed because a write found the disk full (ENOSPC, or EFBIG
// under a file-size limit): its last log line, else empty.
std::string disk_full_line(const std::string& log_path) {
  FILE* f = std::fopen(log_path.c_str(), "rb");
  if (f == nullptr) return "";
  char line[1024];
  std::string found;
  while (std::fgets(line, sizeof(line), f) != nullptr) {
    if (std::strstr(line, "No space left on device") != nullptr || std::strstr(line, "File too large") != nullptr ||
        std::strstr(line, "disk full") != nullptr) {
      found = line;
    }
  }
  std::fclose(f);
  while (!found.empty() && (found.back() == '\n' || found.back() == '\r')) found.pop_back();
  return found;
}

size_t execute_runs(const SweepOptions& options, const std::vector<RunSpec>& runs, const std::vector<FolderInspection>& folders,
                    const std::string& binary, std::string* disk_full) {
  ProgressReporter reporter(stderr, ProgressReporter::stream_is_terminal(stderr));
  Progress progress;
  progress.total = runs.size();
  progress.started = Clock::now();
  progress.reporter = &reporter;
  // On a terminal the elapsed time ticks every second; a log gets a line every 30 s.
  const double report_every = reporter.terminal() ? 1.0 : 30.0;
  std::vector<size_t> queue;
  for (size_t i = 0; i < runs.size(); ++i) {
    if (folders[i].state == FolderState::kFinished) {
      ++progress.done;
      ++progress.skipped;
    } else {
      queue.push_back(i);
    }
  }
  std::vector<std::string> failures;
  std::vector<RunningRun> running;
  size_t next = 0;
  Clock::time_point last_report = Clock::now();
  Clock::time_point last_prune = Clock::now();
  print_progress(progress, 0, progress.skipped > 0 ? "(finished runs are skipped)" : "");
  std::signal(SIGINT, on_stop_signal);
  std::signal(SIGTERM, on_stop_signal);
  bool stopping = false;
  while (next < queue.size() || !running.empty()) {
    if (g_stop_signal != 0 && !stopping) {
      stopping = true;
      next = queue.size();
      for (const RunningRun& r : running) ::kill(r.pid, SIGTERM);
      char stop_line[160];
      std::snprintf(stop_line, sizeof(stop_line), "maorl sweep: stopping %zu runs (signal %d); rerun the sweep to continue them",
                    running.size(), (int)g_stop_signal);
      reporter.line(stop_line);
    }
    while (next < queue.size() && (int64_t)running.size() < options.jobs) {
      const size_t index = queue[next++];
      const RunSpec& run = runs[index];
      const FolderInspection& folder = folders[index];
      std::string event;
      std::vector<std::string> args;
      Status status = Status::ok();
      if (folder.state == FolderState::kResume) {
        args = {"resume", folder.latest_snapshot};
        event = "resume " + run.name + " from " + folder.latest_snapshot.substr(folder.latest_snapshot.find_last_of('/') + 1);
      } else {
        if (folder.state == FolderState::kRestart) {
          std::string moved_to;
          status = move_aside(run.dir, &moved_to);
          event = "restart " + run.name + " (no snapshot; partial run kept in " + moved_to + ")";
        } else {
          event = "start " + run.name;
        }
        args = run.args;
      }
      pid_t pid = -1;
      if (status.is_ok()) status = make_dirs(run.dir);
      if (status.is_ok()) status = spawn_run(binary, args, run.dir + "/log.txt", &pid);
      if (!status.is_ok()) {
        ++progress.done;
        ++progress.failed;
        failures.push_back(run.name + ": " + status.message());
        print_progress(progress, running.size(), ("FAILED to start " + run.name + ": " + status.message()).c_str());
        continue;
      }
      running.push_back({pid, index, Clock::now()});
      print_progress(progress, running.size(), event.c_str());
      last_report = Clock::now();
    }
    if (running.empty()) continue;
    int wait_status = 0;
    const pid_t pid = ::waitpid(-1, &wait_status, WNOHANG);
    if (pid == 0 || (pid < 0 && errno == EINTR)) {
      // Poll rather than block so the progress line keeps coming during long runs.
      sleep_milliseconds(100);
      if (std::chrono::duration<double>(Clock::now() - last_prune).count() >= 5.0) {
        for (const RunningRun& r : running) prune_snapshots(runs[r.run].dir, options.keep_snapshots);
        last_prune = Clock::now();
      }
      if (std::chrono::duration<double>(Clock::now() - last_report).count() >= report_every) {
        print_progress(progress, running.size(), "");
        last_report = Clock::now();
      }
      continue;
    }
    if (pid < 0) {
      // No children left although some are listed: nothing more will report.
      for (const RunningRun& lost : running) failures.push_back(runs[lost.run].name + ": lost track of its process");
      progress.failed += running.size();
      progress.done += running.size();
      running.clear();
      break;
    }
    size_t slot = 0;
    while (slot < running.size() && running[slot].pid != pid) ++slot;
    if (slot == running.size()) continue;  // not one of ours
    const RunningRun finished = running[slot];
    running.erase(running.begin() + (long)slot);
    const RunSpec& run = runs[finished.run];
    const double seconds = std::chrono::duration<double>(Clock::now() - finished.started).count();
    const FolderInspection after = inspect_run_folder(run.dir);
    char event[1024];
    ++progress.done;
    if (WIFEXITED(wait_status) && WEXITSTATUS(wait_status) == 0 && after.state == FolderState::kFinished) {
      prune_snapshots(run.dir, options.keep_snapshots);
      std::snprintf(event, sizeof(event), "finished %s in %.1fs, state_hash=%s", run.name.c_str(), seconds, after.state_hash.c_str());
    } else {
      ++progress.failed;
      char reason[64];
      if (WIFEXITED(wait_status) && WEXITSTATUS(wait_status) != 0) {
        std::snprintf(reason, sizeof(reason), "exit status %d", WEXITSTATUS(wait_status));
      } else if (WIFSIGNALED(wait_status)) {
        std::snprintf(reason, sizeof(reason), "killed by signal %d", WTERMSIG(wait_status));
      } else {
        std::snprintf(reason, sizeof(reason), "exit status 0 but no summary.json with a state hash");
      }
      std::snprintf(event, sizeof(event), "FAILED %s (%s); log: %s/log.txt", run.name.c_str(), reason, run.dir.c_str());
      failures.push_back(run.name + " (" + reason + "); log: " + run.dir + "/log.txt");
      // Every later write would fail the same way: start nothing more.
      const std::string full = disk_full_line(run.dir + "/log.txt");
      if (!full.empty() && disk_full->empty()) {
        *disk_full = run.name + ": " + full;
        next = queue.size();
      }
    }
    print_progress(progress, running.size(), event);
    last_report = Clock::now();
  }
  reporter.finish();
  for (const std::string& failure : failures) std::fprintf(stderr, "maorl sweep: failed run %s\n", failure.c_str());
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  return progress.failed;
}

// ---------------------------------------------------------------------------
// Aggregation: the report's §6.1.3 table with its spread over seeds, and the
// rliable statistics (harness/report/stats.h) of the per-run last-50 scores.

struct CellStatistics {
  size_t seeds = 0;
  size_t seeds_expected = 0;
  double final_return_mean = kUndefined;
  double final_return_std = kUndefined;  // sample standard deviation (n - 1)
  double success_rate = kUndefined;
  double explore_success_rate = kUndefined;
  double train_success_rate = kUndefined;
  size_t first_success_seeds = 0;
  double episodes_to_first_success_mean = kUndefined;
  double wall_seconds_mean = kUndefined;
  double final_explore_return_mean = kUndefined;
  double final_greedy_distance_mean = kUndefined;
  // The per-run scores of the runs present, in seed order, and their IQM
  // with its bootstrap interval.
  std::vector<double> last50_return;
  std::vector<double> last50_success;
  double iqm_last50_return = kUndefined;
  stats::Interval iqm_last50_return_ci{kUndefined, kUndefined};
  double iqm_last50_success = kUndefined;
  stats::Interval iqm_last50_success_ci{kUndefined, kUndefined};
};

// One row of a table: a cell of the grid, and the variant it belongs to
// (empty in a sweep without --variants).
struct TableCell {
  std::string variant;
  std::string env;  // the env label
  std::string agent;
  CellStatistics stats;
};

double mean_of(const std::vector<double>& values) {
  if (values.empty()) return kUndefined;
  double sum = 0.0;
  for (double v : values) sum += v;
  return sum / (double)values.size();
}

double sample_std_of(const std::vector<double>& values) {
  if (values.size() < 2) return kUndefined;
  const double mean = mean_of(values);
  double squares = 0.0;
  for (double v : values) squares += (v - mean) * (v - mean);
  return std::sqrt(squares / (double)(values.size() - 1));
}

CellStatistics cell_statistics(const std::vector<RunResult>& results) {
  CellStatistics cell;
  std::vector<double> final_return, success, explore, train, first_success, wall, explore_return, distance;
  for (const RunResult& r : results) {
    ++cell.seeds_expected;
    if (!r.present) continue;
    ++cell.seeds;
    final_return.push_back(r.final_greedy_return);
    success.push_back(r.greedy_success_rate);
    explore.push_back(r.explore_success_rate);
    train.push_back(r.train_success_rate);
    wall.push_back(r.wall_seconds);
    explore_return.push_back(r.final_explore_return);
    distance.push_back(r.final_greedy_distance);
    if (r.first_success_episode >= 1) first_success.push_back((double)r.first_success_episode);
    cell.last50_return.push_back(r.last50_return);
    cell.last50_success.push_back(r.last50_success);
  }
  cell.final_return_mean = mean_of(final_return);
  cell.final_return_std = sample_std_of(final_return);
  cell.success_rate = mean_of(success);
  cell.explore_success_rate = mean_of(explore);
  cell.train_success_rate = mean_of(train);
  cell.first_success_seeds = first_success.size();
  cell.episodes_to_first_success_mean = mean_of(first_success);
  cell.wall_seconds_mean = mean_of(wall);
  cell.final_explore_return_mean = mean_of(explore_return);
  cell.final_greedy_distance_mean = mean_of(distance);
  cell.iqm_last50_return = stats::iqm(cell.last50_return);
  cell.iqm_last50_return_ci =
      stats::bootstrap_iqm_interval(cell.last50_return, stats::kBootstrapResamples, stats::kBootstrapSeed, stats::kBootstrapStream);
  cell.iqm_last50_success = stats::iqm(cell.last50_success);
  cell.iqm_last50_success_ci =
      stats::bootstrap_iqm_interval(cell.last50_success, stats::kBootstrapResamples, stats::kBootstrapSeed, stats::kBootstrapStream);
  return cell;
}

// An undefined statistic (no seeds, or one seed for a spread) is an empty
// CSV cell, which spreadsheets and pandas read as missing.
std::string csv_number(double value, int decimals) {
  if (std::isnan(value)) return "";
  char text[64];
  std::snprintf(text, sizeof(text), "%.*f", decimals, value);
  return text;
}

std::string md_number(double value, int decimals) {
  if (std::isnan(value)) return "–";
  return csv_number(value, decimals);
}

// "IQM [low, high]" for table.md.
std::string md_estimate(double point, const stats::Interval& interval, int decimals) {
  if (std::isnan(point)) return "–";
  return md_number(point, decimals) + " [" + md_number(interval.low, decimals) + ", " + md_number(interval.high, decimals) + "]";
}

const ReportNumber* report_number(const std::string& env, const std::string& agent) {
  for (const ReportNumber& r : kReportNumbers) {
    if (env == r.env && agent == r.agent) return &r;
  }
  return nullptr;
}

// Reads every run of a (sub-)sweep and computes its cells, in the order
// --envs x --agents. Runs without a usable summary are counted in *missing_runs.
std::vector<TableCell> aggregate_cells(const SweepOptions& options, const std::vector<RunSpec>& runs, size_t* missing_runs) {
  std::vector<TableCell> cells;
  size_t index = 0;
  for (const std::string& env : options.envs) {
    for (const std::string& agent : options.agents) {
      std::vector<RunResult> results;
      for (size_t s = 0; s < options.seeds.size(); ++s, ++index) {
        std::string problem;
        results.push_back(read_run_result(runs[index], &problem));
        if (!problem.empty()) std::fprintf(stderr, "maorl sweep: warning: %s; run left out of the table\n", problem.c_str());
        if (!results.back().present) ++*missing_runs;
      }
      cells.push_back({"", env_label(env), agent, cell_statistics(results)});
    }
  }
  return cells;
}

const char* kCsvColumns =
    "env,agent,seeds,final_return_mean,final_return_std,success_rate,episodes_to_first_success_mean,wall_seconds_mean,"
    "explore_success_rate,train_success_rate,first_success_seeds,seeds_expected,final_explore_return_mean,"
    "final_greedy_distance_mean,report_final_return_mean,iqm_last50_return,iqm_last50_return_ci_low,iqm_last50_return_ci_high,"
    "iqm_last50_success,iqm_last50_success_ci_low,iqm_last50_success_ci_high";

std::string csv_row(const TableCell& row) {
  const CellStatistics& cell = row.stats;
  const ReportNumber* report = report_number(row.env, row.agent);
  const double report_value = report != nullptr ? report->final_return_mean : kUndefined;
  return row.env + "," + row.agent + "," + std::to_string(cell.seeds) + "," + csv_number(cell.final_return_mean, 6) + "," +
         csv_number(cell.final_return_std, 6) + "," + csv_number(cell.success_rate, 4) + "," +
         csv_number(cell.episodes_to_first_success_mean, 2) + "," + csv_number(cell.wall_seconds_mean, 3) + "," +
         csv_number(cell.explore_success_rate, 4) + "," + csv_number(cell.train_success_rate, 4) + "," +
         std::to_string(cell.first_success_seeds) + "," + std::to_string(cell.seeds_expected) + "," +
         csv_number(cell.final_explore_return_mean, 6) + "," + csv_number(cell.final_greedy_distance_mean, 3) + "," +
         csv_number(report_value, 3) + "," + csv_number(cell.iqm_last50_return, 6) + "," +
         csv_number(cell.iqm_last50_return_ci.low, 6) + "," + csv_number(cell.iqm_last50_return_ci.high, 6) + "," +
         csv_number(cell.iqm_last50_success, 6) + "," + csv_number(cell.iqm_last50_success_ci.low, 6) + "," +
         csv_number(cell.iqm_last50_success_ci.high, 6) + "\n";
}

const char* kMdColumns =
    "env | agent | seeds | final greedy return (mean ± sd) | report §6.1.3 | greedy success | ε=0.05 success | "
    "training success | episodes to first greedy success | final ε=0.05 return | final greedy distance | wall s | "
    "last-50 greedy return, IQM [95% CI] | last-50 greedy success, IQM [95% CI] |\n";
const char* kMdRule = "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";

std::string md_row(const TableCell& row) {
  const CellStatistics& cell = row.stats;
  const ReportNumber* report = report_number(row.env, row.agent);
  const double report_value = report != nullptr ? report->final_return_mean : kUndefined;
  const std::string spread = std::isnan(cell.final_return_std) ? "" : " ± " + md_number(cell.final_return_std, 3);
  const std::string first = cell.first_success_seeds == 0
                                ? "none"
                                : md_number(cell.episodes_to_first_success_mean, 1) + " (" + std::to_string(cell.first_success_seeds) +
                                      " of " + std::to_string(cell.seeds) + " seeds)";
  return "| " + (row.variant.empty() ? "" : row.variant + " | ") + row.env + " | " + row.agent + " | " + std::to_string(cell.seeds) +
         "/" + std::to_string(cell.seeds_expected) + " | " + md_number(cell.final_return_mean, 3) + spread + " | " +
         md_number(report_value, 3) + " | " + md_number(cell.success_rate, 2) + " | " + md_number(cell.explore_success_rate, 2) +
         " | " + md_number(cell.train_success_rate, 2) + " | " + first + " | " + md_number(cell.final_explore_return_mean, 3) +
         " | " + md_number(cell.final_greedy_distance_mean, 1) + " | " + md_number(cell.wall_seconds_mean, 2) + " | " +
         md_estimate(cell.iqm_last50_return, cell.iqm_last50_return_ci, 3) + " | " +
         md_estimate(cell.iqm_last50_success, cell.iqm_last50_success_ci, 2) + " |\n";
}

const char* kMdFootnote =
    "\nFinal greedy return: the greedy evaluation after the last training episode (summary.json `final_greedy_return`), "
    "mean and sample standard deviation over seeds. Success rates: the share of the last 50 evaluations (or all, in shorter "
    "runs) whose rollout reached the goal — greedy, epsilon-0.05, and the training episode itself — averaged over seeds. "
    "Episodes to first greedy success: averaged over the seeds that had one. Final greedy distance: Manhattan cells from the "
    "greedy rollout's last state to the goal. The report column is its §6.1.3 mean over 7 seeds, with its own layouts and "
    "settings (docs/decisions.md D42).\n\n"
    "IQM: the interquartile mean over seeds (25% trimmed mean, scipy.stats.trim_mean(x, 0.25): floor(n/4) seeds cut at each "
    "end) of each run's mean greedy return, or greedy goal share, over its last 50 evaluations (all, in shorter runs). "
    "The interval is the 95% percentile bootstrap over the cell's seeds; P(X > Y) is rliable's probability of improvement "
    "with its stratified bootstrap interval (improvement.csv). Definitions, resamples and random stream: docs/results.md, "
    "\"Statistics\".\n";

// The score a comparison in improvement.csv uses, by its column name.
struct ImprovementScore {
  const char* name;
  const std::vector<double> CellStatistics::*values;
};
constexpr ImprovementScore kImprovementScores[] = {
    {"last50_success", &CellStatistics::last50_success},
    {"last50_return", &CellStatistics::last50_return},
};

// P(X > Y) with its interval for one ordered pair of rows and one score.
struct Comparison {
  const TableCell* x;
  const TableCell* y;
  const ImprovementScore* score;
  double p;
  stats::Interval ci;
};

// Every ordered pair of rows in the same env, greedy success first, then
// return; env by env in the rows' order.
std::vector<Comparison> compare_rows(const std::vector<TableCell>& rows) {
  std::vector<Comparison> comparisons;
  std::vector<std::string> envs;
  for (const TableCell& row : rows) {
    if (std::find(envs.begin(), envs.end(), row.env) == envs.end()) envs.push_back(row.env);
  }
  for (const std::string& env : envs) {
    for (const ImprovementScore& score : kImprovementScores) {
      for (const TableCell& x : rows) {
        for (const TableCell& y : rows) {
          if (&x == &y || x.env != env || y.env != env) continue;
          const std::vector<double>& xs = x.stats.*score.values;
          const std::vector<double>& ys = y.stats.*score.values;
          comparisons.push_back({&x, &y, &score, stats::probability_of_improvement(xs, ys),
                                 stats::bootstrap_improvement_interval(xs, ys, stats::kBootstrapResamples, stats::kBootstrapSeed,
                                                                       stats::kBootstrapStream)});
        }
      }
    }
  }
  return comparisons;
}

// improvement.csv; with variants the rows carry theirs in variant_x and variant_y.
std::string improvement_csv(const std::vector<Comparison>& comparisons, bool with_variant) {
  std::string csv = with_variant ? "env,variant_x,agent_x,variant_y,agent_y,p_improve,ci_low,ci_high,score,seeds_x,seeds_y\n"
                                 : "env,agent_x,agent_y,p_improve,ci_low,ci_high,score,seeds_x,seeds_y\n";
  for (const Comparison& c : comparisons) {
    const TableCell& x = *c.x;
    const TableCell& y = *c.y;
    csv += x.env + "," + (with_variant ? x.variant + "," + x.agent + "," + y.variant + "," + y.agent : x.agent + "," + y.agent) + "," +
           csv_number(c.p, 6) + "," + csv_number(c.ci.low, 6) + "," + csv_number(c.ci.high, 6) + "," + c.score->name + "," +
           std::to_string((x.stats.*c.score->values).size()) + "," + std::to_string((y.stats.*c.score->values).size()) + "\n";
  }
  return csv;
}

// table.md's list of P(X > Y) in greedy success for the pairs `admit` lets through.
template <typename Admit>
std::string improvement_md(const std::vector<Comparison>& comparisons, bool with_variant, Admit admit) {
  std::string md = "\n## Probability of improvement, last-50 greedy success\n\n| env | X | Y | P(X > Y) [95% CI] |\n|---|---|---|---|\n";
  for (const Comparison& c : comparisons) {
    if (c.score != &kImprovementScores[0] || !admit(*c.x, *c.y)) continue;
    const std::string x_name = with_variant ? c.x->agent + " (" + c.x->variant + ")" : c.x->agent;
    const std::string y_name = with_variant ? c.y->agent + " (" + c.y->variant + ")" : c.y->agent;
    md += "| " + c.x->env + " | " + x_name + " | " + y_name + " | " + md_estimate(c.p, c.ci, 2) + " |\n";
  }
  return md;
}

// table.csv, table.md and improvement.csv of one sweep (or one variant's sub-sweep).
Status write_tables(const SweepOptions& options, const std::vector<TableCell>& cells) {
  std::string csv = std::string(kCsvColumns) + "\n";
  std::string md = "# Final performance (report §6.1.3)\n\nGenerated by `" + sweep_command_line(options, "maorl", false) + "`.\n\n";
  md += std::string("| ") + kMdColumns + kMdRule;
  for (const TableCell& cell : cells) {
    csv += csv_row(cell);
    md += md_row(cell);
  }
  md += kMdFootnote;
  const std::vector<Comparison> comparisons = compare_rows(cells);
  md += improvement_md(comparisons, false, [](const TableCell&, const TableCell&) { return true; });
  MAORL_TRY(write_text_file(options.out_dir + "/improvement.csv", improvement_csv(comparisons, false), 0644));
  MAORL_TRY(write_text_file(options.out_dir + "/table.csv", csv, 0644));
  return write_text_file(options.out_dir + "/table.md", md, 0644);
}

// The top-level tables of a --variants sweep: every variant's rows with a
// variant column, and improvement.csv over every (agent, variant) pair of an
// env. table.md lists only the ablation pairs (one agent, two variants).
Status write_variant_tables(const SweepOptions& options, const std::vector<TableCell>& cells) {
  std::string csv = std::string("variant,") + kCsvColumns + "\n";
  std::string md = "# Final performance by variant\n\nGenerated by `" + sweep_command_line(options, "maorl", false) +
                   "`; each variant's own table is in its folder.\n\n";
  md += std::string("| variant | ") + kMdColumns + "|---" + kMdRule;
  for (const TableCell& cell : cells) {
    csv += cell.variant + "," + csv_row(cell);
    md += md_row(cell);
  }
  md += kMdFootnote;
  const std::vector<Comparison> comparisons = compare_rows(cells);
  md += improvement_md(comparisons, true, [](const TableCell& x, const TableCell& y) { return x.agent == y.agent; });
  MAORL_TRY(write_text_file(options.out_dir + "/improvement.csv", improvement_csv(comparisons, true), 0644));
  MAORL_TRY(write_text_file(options.out_dir + "/table.csv", csv, 0644));
  return write_text_file(options.out_dir + "/table.md", md, 0644);
}

// ---------------------------------------------------------------------------
// Slurm.

// Single quotes keep every character literal in bash; a quote inside is
// closed, escaped and reopened.
std::string shell_quote(const std::string& text) {
  std::string out = "'";
  for (char c : text) {
    if (c == '\'') {
      out += "'\\''";
    } else {
      out.push_back(c);
    }
  }
  return out + "'";
}

std::string seed_list_text(const std::vector<int64_t>& seeds) {
  // Consecutive seeds collapse into ranges: 0,1,2,5 -> 0-2,5.
  std::string out;
  for (size_t i = 0; i < seeds.size();) {
    size_t j = i;
    while (j + 1 < seeds.size() && seeds[j + 1] == seeds[j] + 1) ++j;
    out += (out.empty() ? "" : ",") + std::to_string(seeds[i]) + (j > i ? "-" + std::to_string(seeds[j]) : "");
    i = j + 1;
  }
  return out;
}

std::string sweep_command_line(const SweepOptions& options, const char* binary, bool aggregate_only) {
  std::vector<std::string> args{binary,
                                "sweep",
                                "--envs",
                                join(options.envs, ","),
                                "--agents",
                                join(options.agents, ","),
                                "--seeds",
                                seed_list_text(options.seeds)};
  if (!options.episodes.empty()) args.insert(args.end(), {"--episodes", options.episodes});
  if (options.snapshot_every != kDefaultSnapshotEverySteps) {
    args.insert(args.end(), {"--snapshot-every", std::to_string(options.snapshot_every)});
  }
  if (options.keep_snapshots != kDefaultKeepSnapshots) {
    args.insert(args.end(), {"--keep-snapshots", std::to_string(options.keep_snapshots)});
  }
  for (const std::string& set : options.sets) args.insert(args.end(), {"--set", set});
  if (!options.config_path.empty()) args.insert(args.end(), {"--config", options.config_path});
  if (!options.variants_path.empty()) args.insert(args.end(), {"--variants", options.variants_path});
  args.insert(args.end(), {"--out", options.out_dir});
  if (aggregate_only) args.push_back("--aggregate-only");
  std::string line;
  for (const std::string& arg : args) {
    const bool plain = arg.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_.,/=+:") == std::string::npos;
    line += (line.empty() ? "" : " ") + (plain && !arg.empty() ? arg : shell_quote(arg));
  }
  return line;
}

std::string bash_array(const char* name, const std::vector<std::string>& items) {
  std::string out = std::string(name) + "=(\n";
  for (const std::string& item : items) out += "  " + shell_quote(item) + "\n";
  return out + ")\n";
}

Status emit_slurm(const SweepOptions& options, const std::vector<RunSpec>& runs, const std::string& binary) {
  const std::string slurm_logs = options.out_dir + "/slurm";
  MAORL_TRY(make_dirs(options.out_dir + "/runs"));
  MAORL_TRY(make_dirs(slurm_logs));
  std::vector<std::string> envs, agents, seeds, dirs;
  for (const RunSpec& run : runs) {
    envs.push_back(run.env);
    agents.push_back(run.agent);
    seeds.push_back(std::to_string(run.seed));
    dirs.push_back(run.dir);
  }
  const std::string throttle = options.jobs_given ? "%" + std::to_string(options.jobs) : "";
  std::string array = "#!/bin/bash\n";
  array += "#SBATCH --job-name=maorl-sweep\n";
  array += "#SBATCH --array=0-" + std::to_string(runs.size() - 1) + throttle + "\n";
  array += "#SBATCH --ntasks=1\n#SBATCH --cpus-per-task=1\n";
  array += "#SBATCH --output=" + slurm_logs + "/run-%A_%a.out\n";
  array +=
      "# Written by `maorl sweep --emit slurm`; one array task per (env, agent, seed). A run is single-threaded.\n"
      "# Partition, time limit and memory are site-specific: pass them to sbatch (see docs/scaling.md), e.g.\n"
      "#   bash submit.sh --partition=short --time=02:00:00 --mem=2G\n"
      "# Each task runs exactly what `maorl sweep` would run locally, in the same run folder, so local and\n"
      "# cluster runs mix freely. A task whose run already finished exits at once; an interrupted run (for\n"
      "# example after preemption or a time limit) continues from its latest snapshot when the task is rerun.\n"
      "set -euo pipefail\n\n";
  array += "MAORL=" + shell_quote(binary) + "\n";
  array += bash_array("RUN_DIRS", dirs) + bash_array("ENVS", envs) + bash_array("AGENTS", agents) + bash_array("SEEDS", seeds);
  array += bash_array("COMMON_FLAGS", common_run_flags(options));
  array += "KEEP_SNAPSHOTS=" + std::to_string(options.keep_snapshots) + "\n";
  array += "\nTASK=${SLURM_ARRAY_TASK_ID:?this script is a Slurm job array: submit it with sbatch (or set SLURM_ARRAY_TASK_ID)}\n";
  array += "if (( TASK < 0 || TASK >= " + std::to_string(runs.size()) + " )); then\n";
  array += "  echo \"maorl sweep: array task $TASK is outside 0-" + std::to_string(runs.size() - 1) + "\" >&2\n  exit 2\nfi\n";
  array +=
      "DIR=${RUN_DIRS[$TASK]}\n"
      "# Like the local sweep: after a successful run keep only the latest KEEP_SNAPSHOTS snapshots (0 = all).\n"
      "prune_snapshots() {\n"
      "  (( KEEP_SNAPSHOTS > 0 )) || return 0\n"
      "  shopt -s nullglob\n"
      "  local all=(\"$DIR\"/snapshots/step_????????????.snap)\n"
      "  shopt -u nullglob\n"
      "  local count=$(( ${#all[@]} - KEEP_SNAPSHOTS ))\n"
      "  if (( count > 0 )); then rm -f -- \"${all[@]:0:count}\"; fi\n"
      "}\n"
      "# The task's own output (DIR/slurm/run-<job>_<task>.out) ends with the run's state hash, as the local\n"
      "# sweep's progress line does.\n"
      "state_hash() { sed -n 's/.*\"state_hash\": *\"\\([^\"]*\\)\".*/\\1/p' \"$DIR/summary.json\"; }\n"
      "report_finished() { echo \"maorl sweep: finished $DIR, state_hash=$(state_hash)\"; }\n"
      "if [[ -f \"$DIR/summary.json\" ]] && grep -q '\"state_hash\"' \"$DIR/summary.json\"; then\n"
      "  echo \"maorl sweep: $DIR already finished, state_hash=$(state_hash)\"\n"
      "  exit 0\n"
      "fi\n"
      "if [[ -f \"$DIR/metrics.csv\" || -f \"$DIR/summary.json\" ]]; then\n"
      "  shopt -s nullglob\n"
      "  SNAPSHOTS=(\"$DIR\"/snapshots/step_????????????.snap)\n"
      "  shopt -u nullglob\n"
      "  if (( ${#SNAPSHOTS[@]} > 0 )); then\n"
      "    # Glob results are sorted and the step numbers zero-padded: the last one is the latest.\n"
      "    LATEST=${SNAPSHOTS[${#SNAPSHOTS[@]}-1]}\n"
      "    echo \"maorl sweep: resuming $DIR from $LATEST\"\n"
      "    \"$MAORL\" resume \"$LATEST\" >>\"$DIR/log.txt\" 2>&1\n"
      "    prune_snapshots\n"
      "    report_finished\n"
      "    exit 0\n"
      "  fi\n"
      "  # Interrupted before its first snapshot: keep the partial run, start again.\n"
      "  N=0\n"
      "  while [[ -e \"$DIR.partial-$N\" ]]; do N=$((N + 1)); done\n"
      "  mv \"$DIR\" \"$DIR.partial-$N\"\n"
      "fi\n"
      "mkdir -p \"$DIR\"\n"
      "echo \"maorl sweep: running $DIR\"\n"
      "\"$MAORL\" run --env \"${ENVS[$TASK]}\" --agent \"${AGENTS[$TASK]}\" --seed \"${SEEDS[$TASK]}\" \"${COMMON_FLAGS[@]}\" "
      "--out \"$DIR\" >>\"$DIR/log.txt\" 2>&1\n"
      "prune_snapshots\n"
      "report_finished\n";

  std::string aggregate = "#!/bin/bash\n";
  aggregate += "#SBATCH --job-name=maorl-aggregate\n#SBATCH --ntasks=1\n#SBATCH --cpus-per-task=1\n";
  aggregate += "#SBATCH --output=" + slurm_logs + "/aggregate-%j.out\n";
  aggregate +=
      "# Written by `maorl sweep --emit slurm`: submitted by submit.sh to start after every array task succeeded\n"
      "# (afterok); writes table.csv and table.md from the run folders.\n"
      "set -euo pipefail\n";
  aggregate += "exec " + sweep_command_line(options, binary.c_str(), true) + "\n";

  const std::string array_path = options.out_dir + "/sweep.sbatch";
  const std::string aggregate_path = options.out_dir + "/aggregate.sbatch";
  std::string submit = "#!/bin/bash\n";
  submit +=
      "# Submits the run array and the aggregation job that waits for it. Extra arguments go to both sbatch\n"
      "# calls (e.g. --partition=short --time=02:00:00 --account=myproject).\n"
      "set -euo pipefail\n";
  submit += "ARRAY_JOB_ID=$(sbatch --parsable \"$@\" " + shell_quote(array_path) + ")\n";
  submit += "ARRAY_JOB_ID=${ARRAY_JOB_ID%%;*}  # --parsable prints <id> or <id>;<cluster>\n";
  submit += "AGGREGATE_JOB_ID=$(sbatch --parsable --dependency=afterok:$ARRAY_JOB_ID \"$@\" " + shell_quote(aggregate_path) + ")\n";
  submit += "AGGREGATE_JOB_ID=${AGGREGATE_JOB_ID%%;*}\n";
  submit += "echo \"submitted run array $ARRAY_JOB_ID (" + std::to_string(runs.size()) +
            " tasks) and aggregation job $AGGREGATE_JOB_ID (after the array succeeds)\"\n";
  submit += "echo \"table: " + options.out_dir + "/table.md; per-task logs: " + slurm_logs + "\"\n";

  MAORL_TRY(write_text_file(array_path, array, 0755));
  MAORL_TRY(write_text_file(aggregate_path, aggregate, 0755));
  MAORL_TRY(write_text_file(options.out_dir + "/submit.sh", submit, 0755));
  std::printf("sbatch_script=%s\naggregate_script=%s\nsubmit_script=%s/submit.sh\nruns=%zu\n", array_path.c_str(),
              aggregate_path.c_str(), options.out_dir.c_str(), runs.size());
  return Status::ok();
}

}  // namespace

int cmd_sweep(int argc, char** argv) {
  SweepOptions options;
  Status status = parse_sweep_options(argc, argv, &options);
  if (!status.is_ok()) return cli_error(kExitUsage, status);
  if (options.emit_slurm) {
    // Cluster nodes start in another folder: every path the scripts hold is absolute.
    options.out_dir = absolute_path(options.out_dir);
    if (!options.config_path.empty()) options.config_path = absolute_path(options.config_path);
    for (std::string& env : options.envs) {
      if (is_regular_file(env)) env = absolute_path(env);
    }
  }
  // A map file that cannot be read would fail every one of its runs; say so once, now.
  for (const std::string& env : options.envs) {
    Layout* layout = new (std::nothrow) Layout();
    if (layout == nullptr) return cli_error(kExitRuntime, Status::error("out of memory"));
    status = load_layout(env.c_str(), layout);
    delete layout;
    if (!status.is_ok()) return cli_error(kExitUsage, status.with_context("--envs"));
  }
  // With --variants each variant is the sweep `--out OUT/<variant>` with the
  // variant's settings appended to --set: the same run folders, arguments
  // and tables, so a sub-sweep run by hand is picked up and resumed here.
  std::vector<SubSweep> subs;
  if (options.variants_path.empty()) {
    subs.push_back({"", options, 0, 0});
  } else {
    std::vector<SweepVariant> variants;
    status = load_sweep_variants(options.variants_path, &variants);
    if (!status.is_ok()) return cli_error(kExitUsage, status);
    for (const SweepVariant& variant : variants) {
      SubSweep sub{variant.name, options, 0, 0};
      sub.options.variants_path.clear();
      sub.options.sets.insert(sub.options.sets.end(), variant.sets.begin(), variant.sets.end());
      sub.options.out_dir = options.out_dir + "/" + variant.name;
      subs.push_back(sub);
    }
  }
  std::vector<RunSpec> runs;
  for (SubSweep& sub : subs) {
    const std::vector<RunSpec> sub_runs = make_runs(sub.options);
    sub.first_run = runs.size();
    sub.run_count = sub_runs.size();
    runs.insert(runs.end(), sub_runs.begin(), sub_runs.end());
  }
  for (size_t i = 0; i < runs.size(); ++i) {
    for (size_t j = 0; j < i; ++j) {
      if (runs[i].dir == runs[j].dir) {
        return cli_error(kExitUsage, Status::error("--envs '%s' and '%s' would share run folders named '%s'", runs[j].env.c_str(),
                                         runs[i].env.c_str(), runs[i].name.c_str()));
      }
    }
  }
  // Resolve every run's configuration now, as its process will: one bad
  // --set, --config, --env or variant setting is one error line before any
  // process starts, and the resolved configurations are what existing run
  // folders are checked against.
  std::vector<RunConfig> configs(runs.size());
  for (size_t i = 0; i < runs.size() && status.is_ok(); ++i) {
    status = resolve_run_config(runs[i], &configs[i]);
    if (!status.is_ok() && !options.variants_path.empty()) {
      for (const SubSweep& sub : subs) {
        if (i >= sub.first_run && i < sub.first_run + sub.run_count) status.with_context("variant '%s'", sub.variant.c_str());
      }
    }
  }
  if (!status.is_ok()) return cli_error(kExitUsage, status);
  const std::string binary = self_binary();
  if (binary.empty()) return cli_error(kExitRuntime, Status::error("cannot find this program's own path (/proc/self/exe)"));
  if (options.emit_slurm) {
    status = emit_slurm(options, runs, binary);
    return status.is_ok() ? 0 : cli_error(kExitRuntime, status);
  }

  std::vector<FolderInspection> folders;
  for (size_t i = 0; i < runs.size() && status.is_ok(); ++i) {
    folders.push_back(inspect_run_folder(runs[i].dir));
    if (folders.back().state == FolderState::kFinished || folders.back().state == FolderState::kResume) {
      status = check_folder_config(runs[i], configs[i]);
    }
  }
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  for (size_t s = 0; s < subs.size() && status.is_ok(); ++s) status = make_dirs(subs[s].options.out_dir + "/runs");
  if (!status.is_ok()) return cli_error(kExitRuntime, status);

  size_t failed = 0;
  if (!options.aggregate_only) {
    // Two sweeps starting the same run in one folder would interleave their
    // files; the locks are released when this process exits. A variants
    // sweep also takes each variant folder's lock, which is the lock a
    // sweep run by hand with --out OUT/<variant> takes.
    std::vector<std::string> lock_dirs{options.out_dir};
    if (!options.variants_path.empty()) {
      for (const SubSweep& sub : subs) lock_dirs.push_back(sub.options.out_dir);
    }
    for (const std::string& dir : lock_dirs) {
      const std::string lock_path = dir + "/.sweep.lock";
      const int lock = ::open(lock_path.c_str(), O_WRONLY | O_CREAT | O_CLOEXEC, 0644);
      if (lock < 0 || ::flock(lock, LOCK_EX | LOCK_NB) != 0) {
        return cli_error(kExitRuntime, Status::error("another maorl sweep is running in '%s' (lock file %s)", dir.c_str(), lock_path.c_str()));
      }
    }
    std::string disk_full;
    failed = execute_runs(options, runs, folders, binary, &disk_full);
    if (!disk_full.empty()) {
      // The table would be written onto the same full disk, and from runs
      // that did not finish; the old table (if any) is left as it was.
      return cli_error(kExitRuntime, Status::error("the disk is full (%s); the sweep stopped and did not write its table; free "
                                         "space and rerun the same command to continue from the snapshots",
                                         disk_full.c_str()));
    }
  }
  size_t missing = 0;
  std::vector<TableCell> all_cells;
  for (size_t s = 0; s < subs.size() && status.is_ok(); ++s) {
    const SubSweep& sub = subs[s];
    const std::vector<RunSpec> sub_runs(runs.begin() + (long)sub.first_run, runs.begin() + (long)(sub.first_run + sub.run_count));
    std::vector<TableCell> cells = aggregate_cells(sub.options, sub_runs, &missing);
    status = write_tables(sub.options, cells);
    for (TableCell& cell : cells) cell.variant = sub.variant;
    all_cells.insert(all_cells.end(), cells.begin(), cells.end());
  }
  if (status.is_ok() && !options.variants_path.empty()) status = write_variant_tables(options, all_cells);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  std::fprintf(stderr, "maorl sweep: table of %zu of %zu runs in %s/table.md and %s/table.csv\n", runs.size() - missing, runs.size(),
               options.out_dir.c_str(), options.out_dir.c_str());
  if (missing > 0 && options.aggregate_only) {
    std::fprintf(stderr, "maorl sweep: warning: %zu runs have no summary.json yet; their cells count fewer seeds\n", missing);
  }
  std::printf("table_csv=%s/table.csv\ntable_md=%s/table.md\nimprovement_csv=%s/improvement.csv\nruns=%zu\nfailed=%zu\n",
              options.out_dir.c_str(), options.out_dir.c_str(), options.out_dir.c_str(), runs.size(), failed);
  if (g_stop_signal != 0) return 128 + (int)g_stop_signal;  // the shell's convention for "stopped by a signal"
  return failed == 0 ? 0 : 1;
}

}  // namespace maorl
