// The grid as run specs and their folders: names, `maorl run` arguments,
// the configuration each run resolves to, and what an existing folder holds
// (finished, resumable, to restart) and whether it was made with the same
// configuration.
#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <dirent.h>
#include <new>
#include <string>
#include <vector>

#include "harness/io/files.h"
#include "harness/io/json_io.h"
#include "harness/report/run_scores.h"
#include "harness/io/dataset_names.h"
#include "harness/sweep/sweep_internal.h"
#include "harness/sweep/sweep_variants.h"

namespace maorl {
namespace sweep {

// A built-in layout keeps its name; a map file is named by its file name
// without folder and extension, so the run folder name stays a plain word
// (the rule the dataset suite names a layout by, too).
std::string env_label(const std::string& env) { return dataset_suite_layout_label(env.c_str()); }

// The flags every run of the sweep shares, in the order `maorl run` is given them.
std::vector<std::string> common_run_flags(const SweepOptions& options) {
  std::vector<std::string> flags;
  if (!options.config_path.empty()) flags.insert(flags.end(), {"--config", options.config_path});
  if (!options.episodes.empty()) flags.insert(flags.end(), {"--episodes", options.episodes});
  flags.insert(flags.end(), {"--snapshot-every", std::to_string(options.snapshot_every)});
  for (const std::string& set : options.sets) flags.insert(flags.end(), {"--set", set});
  if (!options.model_cache.empty() && options.model_cache != "none") flags.insert(flags.end(), {"--model-cache", options.model_cache});
  return flags;
}

namespace {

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

}  // namespace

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

namespace {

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

}  // namespace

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
  if (summary.contains("model") && summary["model"].is_object()) json_get_string(summary["model"], "source", &result.model_source);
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

Status make_sub_sweeps(const SweepOptions& options, std::vector<SubSweep>* subs, std::vector<RunSpec>* runs) {
  // With --variants each variant is the sweep `--out OUT/<variant>` with the
  // variant's settings appended to --set: the same run folders, arguments
  // and tables, so a sub-sweep run by hand is picked up and resumed here.
  // With --datasets each dataset is likewise `--out OUT/<dataset>` with
  // dataset.name and the sweep's suite folder set, its variants inside it.
  std::vector<SweepVariant> variants{{"", {}}};
  if (!options.variants_path.empty()) {
    variants.clear();
    MAORL_TRY(load_sweep_variants(options.variants_path, &variants));
  }
  const std::vector<std::string> datasets = options.datasets.empty() ? std::vector<std::string>{""} : options.datasets;
  for (const std::string& dataset : datasets) {
    for (const SweepVariant& variant : variants) {
      SubSweep sub{dataset, variant.name, options, 0, 0};
      sub.options.variants_path.clear();
      sub.options.datasets.clear();
      if (!dataset.empty()) {
        sub.options.sets.push_back("dataset.name=" + dataset);
        sub.options.sets.push_back("dataset.suite=" + dataset_suite_dir(options));
        sub.options.out_dir += "/" + dataset;
      }
      sub.options.sets.insert(sub.options.sets.end(), variant.sets.begin(), variant.sets.end());
      if (!variant.name.empty()) sub.options.out_dir += "/" + variant.name;
      subs->push_back(sub);
    }
  }
  for (SubSweep& sub : *subs) {
    const std::vector<RunSpec> sub_runs = make_runs(sub.options);
    sub.first_run = runs->size();
    sub.run_count = sub_runs.size();
    runs->insert(runs->end(), sub_runs.begin(), sub_runs.end());
  }
  for (size_t i = 0; i < runs->size(); ++i) {
    for (size_t j = 0; j < i; ++j) {
      if ((*runs)[i].dir == (*runs)[j].dir) {
        return Status::error("--envs '%s' and '%s' would share run folders named '%s'", (*runs)[j].env.c_str(),
                             (*runs)[i].env.c_str(), (*runs)[i].name.c_str());
      }
    }
  }
  return Status::ok();
}

Status resolve_run_configs(const SweepOptions& options, const std::vector<SubSweep>& subs, const std::vector<RunSpec>& runs,
                           std::vector<RunConfig>* configs) {
  configs->resize(runs.size());
  Status status = Status::ok();
  for (size_t i = 0; i < runs.size() && status.is_ok(); ++i) {
    status = resolve_run_config(runs[i], &(*configs)[i]);
    if (!status.is_ok() && (!options.variants_path.empty() || !options.datasets.empty())) {
      for (const SubSweep& sub : subs) {
        if (i < sub.first_run || i >= sub.first_run + sub.run_count) continue;
        if (!sub.variant.empty()) status.with_context("variant '%s'", sub.variant.c_str());
        if (!sub.dataset.empty()) status.with_context("dataset '%s'", sub.dataset.c_str());
      }
    }
  }
  return status;
}

Status inspect_run_folders(const std::vector<RunSpec>& runs, const std::vector<RunConfig>& configs,
                           std::vector<FolderInspection>* folders) {
  Status status = Status::ok();
  for (size_t i = 0; i < runs.size() && status.is_ok(); ++i) {
    folders->push_back(inspect_run_folder(runs[i].dir));
    if (folders->back().state == FolderState::kFinished || folders->back().state == FolderState::kResume) {
      status = check_folder_config(runs[i], configs[i]);
    }
  }
  return status;
}

}  // namespace sweep
}  // namespace maorl
