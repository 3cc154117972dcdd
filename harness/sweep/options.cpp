// The command line of `maorl sweep` into SweepOptions. Every refusal is one
// sentence that names the flag, for cli_error's one line.
#include <cerrno>
#include <cinttypes>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>
#include <unistd.h>
#include <vector>

#include "harness/io/dataset_names.h"
#include "harness/sweep/sweep_internal.h"

namespace maorl {
namespace sweep {
namespace {

constexpr int64_t kMaxSeeds = 100000;
constexpr int kMaxSets = 64;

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

// --agents names only agents that `maorl run` knows.
Status check_agent_names(const std::vector<std::string>& agents) {
  for (const std::string& agent : agents) {
    bool found = false;
    std::string choices;
    for (int a = 0; a < kAgentCount; ++a) {
      found = found || agent == kAgentNames[a];
      choices += (a > 0 ? ", " : "") + std::string(kAgentNames[a]);
    }
    if (!found) return Status::error("--agents: unknown agent '%s' (choose from %s)", agent.c_str(), choices.c_str());
  }
  return Status::ok();
}

// The grid: --envs, --agents, --datasets, --seeds. *known is false when argv[*i] is none
// of them, and then nothing is consumed.
Status parse_grid_option(int argc, char** argv, int* i, SweepOptions* out, bool* known) {
  const char* value = nullptr;
  *known = true;
  if (take_value(argc, argv, i, "--envs", &value)) {
    if (value == nullptr) return Status::error("--envs needs a value like v0,v1");
    return parse_name_list("--envs", value, &out->envs);
  }
  if (take_value(argc, argv, i, "--agents", &value)) {
    if (value == nullptr) return Status::error("--agents needs a value like offline,gradalign,online");
    MAORL_TRY(parse_name_list("--agents", value, &out->agents));
    return check_agent_names(out->agents);
  }
  if (take_value(argc, argv, i, "--datasets", &value)) {
    if (value == nullptr) return Status::error("--datasets needs a value like expert,medium (%s)", dataset_suite_name_list().c_str());
    MAORL_TRY(parse_name_list("--datasets", value, &out->datasets));
    for (const std::string& name : out->datasets) {
      if (!dataset_suite_has(name.c_str())) {
        return Status::error("--datasets: '%s' is not a dataset of the suite; the names are: %s", name.c_str(),
                             dataset_suite_name_list().c_str());
      }
    }
    return Status::ok();
  }
  if (take_value(argc, argv, i, "--seeds", &value)) {
    if (value == nullptr) return Status::error("--seeds needs a value like 0-6, 0,2,5 or 0-2,7");
    return parse_seed_list(value, &out->seeds);
  }
  *known = false;
  return Status::ok();
}

// The counts: --episodes, --jobs, --snapshot-every, --keep-snapshots.
Status parse_count_option(int argc, char** argv, int* i, SweepOptions* out, bool* known) {
  const char* value = nullptr;
  *known = true;
  if (take_value(argc, argv, i, "--episodes", &value)) {
    int64_t episodes = 0;
    if (!parse_int64_text(value, &episodes) || episodes < 1 || episodes > INT32_MAX) {
      return Status::error("--episodes expects a positive integer, got '%s'", value == nullptr ? "" : value);
    }
    out->episodes = value;
  } else if (take_value(argc, argv, i, "--jobs", &value)) {
    if (!parse_int64_text(value, &out->jobs) || out->jobs < 1 || out->jobs > 4096) {
      return Status::error("--jobs expects an integer from 1 to 4096, got '%s'", value == nullptr ? "" : value);
    }
    out->jobs_given = true;
  } else if (take_value(argc, argv, i, "--snapshot-every", &value)) {
    if (!parse_int64_text(value, &out->snapshot_every) || out->snapshot_every < 0) {
      return Status::error("--snapshot-every expects a number of steps (0 = only the final snapshot), got '%s'",
                           value == nullptr ? "" : value);
    }
  } else if (take_value(argc, argv, i, "--keep-snapshots", &value)) {
    if (!parse_int64_text(value, &out->keep_snapshots) || out->keep_snapshots < 0) {
      return Status::error("--keep-snapshots expects how many of a run's latest snapshots to keep (0 = all), got '%s'",
                           value == nullptr ? "" : value);
    }
  } else {
    *known = false;
  }
  return Status::ok();
}

// The settings and places: --set, --config, --out, --variants, --emit.
Status parse_setting_option(int argc, char** argv, int* i, SweepOptions* out, bool* known) {
  const char* value = nullptr;
  *known = true;
  if (take_value(argc, argv, i, "--set", &value)) {
    if (value == nullptr) return Status::error("--set needs a value like table.key=value");
    if ((int)out->sets.size() == kMaxSets) return Status::error("too many --set options (at most %d)", kMaxSets);
    out->sets.push_back(value);
  } else if (take_value(argc, argv, i, "--config", &value)) {
    if (value == nullptr) return Status::error("--config needs a TOML file");
    out->config_path = value;
  } else if (take_value(argc, argv, i, "--out", &value)) {
    if (value == nullptr || *value == '\0') return Status::error("--out needs a folder");
    out->out_dir = value;
    while (out->out_dir.size() > 1 && out->out_dir.back() == '/') out->out_dir.pop_back();
  } else if (take_value(argc, argv, i, "--model-cache", &value)) {
    if (value == nullptr || *value == '\0') return Status::error("--model-cache needs a folder, or none");
    out->model_cache = value;
  } else if (take_value(argc, argv, i, "--variants", &value)) {
    if (value == nullptr || *value == '\0') return Status::error("--variants needs a TOML file of [variant.NAME] tables");
    out->variants_path = value;
  } else if (take_value(argc, argv, i, "--emit", &value)) {
    if (value == nullptr || std::strcmp(value, "slurm") != 0) {
      return Status::error("--emit knows only 'slurm', got '%s'", value == nullptr ? "" : value);
    }
    out->emit_slurm = true;
  } else {
    *known = false;
  }
  return Status::ok();
}

// What the flags must be together, once all are read.
Status check_option_combination(SweepOptions* out) {
  if (out->out_dir.empty()) return Status::error("'maorl sweep' needs --out DIR for the run folders and the table");
  if (out->emit_slurm && out->aggregate_only) return Status::error("--emit slurm and --aggregate-only exclude each other");
  if (out->emit_slurm && !out->variants_path.empty()) {
    return Status::error("--emit slurm does not support --variants; emit one array per variant with --out OUT/<variant> and its --set options");
  }
  if (out->emit_slurm && !out->datasets.empty()) {
    return Status::error("--emit slurm does not support --datasets; emit one array per dataset with --out OUT/<dataset> and "
                         "--set dataset.name=<dataset>");
  }
  // One cache for the whole sweep, whatever its variants and datasets, so
  // every run of a seed and model configuration reads the first one's fit.
  if (out->model_cache.empty()) out->model_cache = out->out_dir + "/model-cache";
  if (out->jobs == 0) {
    const long cores = ::sysconf(_SC_NPROCESSORS_ONLN);
    out->jobs = cores > 0 ? cores : 1;
  }
  return Status::ok();
}

}  // namespace

Status parse_sweep_options(int argc, char** argv, SweepOptions* out) {
  for (int i = 1; i < argc; ++i) {
    const char* flag = argv[i];
    if (std::strcmp(flag, "--aggregate-only") == 0) {
      out->aggregate_only = true;
      continue;
    }
    bool known = false;
    MAORL_TRY(parse_grid_option(argc, argv, &i, out, &known));
    if (!known) MAORL_TRY(parse_count_option(argc, argv, &i, out, &known));
    if (!known) MAORL_TRY(parse_setting_option(argc, argv, &i, out, &known));
    if (!known) {
      if (flag[0] == '-') return Status::error("'maorl sweep' does not know the option '%s' (see maorl help)", flag);
      return Status::error("'maorl sweep' takes no positional argument '%s'", flag);
    }
  }
  return check_option_combination(out);
}

}  // namespace sweep
}  // namespace maorl
