// maorl sweep: the report's final-performance experiment (§6.1.3) as a grid
// of independent runs. Each (env, agent, seed) is its own `maorl run`
// process of this same binary, so a run inside a sweep is byte-for-byte the
// run a user would start by hand, and a crash of one run cannot touch the
// others. The sweep only schedules processes, inspects run folders and
// aggregates their summary.json files; it never links a run's engine state.
//
// This file is the command's order of steps; each step lives in its own file
// of the room (sweep_internal.h lists them).
#include "harness/sweep/cmd_sweep.h"

#include <climits>
#include <cstdio>
#include <new>
#include <string>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

#include "env/layout.h"
#include "harness/io/cli.h"
#include "harness/io/files.h"
#include "harness/sweep/sweep_internal.h"

namespace maorl {
namespace sweep {
namespace {

bool is_regular_file(const std::string& path) {
  struct stat info;
  return ::stat(path.c_str(), &info) == 0 && S_ISREG(info.st_mode);
}

std::string absolute_path(const std::string& path) {
  if (!path.empty() && path[0] == '/') return path;
  char cwd[PATH_MAX];
  if (::getcwd(cwd, sizeof(cwd)) == nullptr) return path;
  return std::string(cwd) + "/" + path;
}

// Cluster nodes start in another folder: every path the Slurm scripts hold is absolute.
void make_paths_absolute(SweepOptions* options) {
  options->out_dir = absolute_path(options->out_dir);
  if (!options->config_path.empty()) options->config_path = absolute_path(options->config_path);
  if (options->model_cache != "none") options->model_cache = absolute_path(options->model_cache);
  for (std::string& env : options->envs) {
    if (is_regular_file(env)) env = absolute_path(env);
  }
}

// A map file that cannot be read would fail every one of its runs; say so
// once, now. Returns 0 or the exit status of the error line it printed.
int check_layouts(const SweepOptions& options) {
  for (const std::string& env : options.envs) {
    Layout* layout = new (std::nothrow) Layout();
    if (layout == nullptr) return cli_error(kExitRuntime, Status::error("out of memory"));
    Status status = load_layout(env.c_str(), layout);
    delete layout;
    if (!status.is_ok()) return cli_error(kExitUsage, status.with_context("--envs"));
  }
  return 0;
}

// Runs the grid unless --aggregate-only; *failed is the number of runs that
// failed. A full disk is an error: the table would be written onto the same
// full disk, and from runs that did not finish, so the old table (if any) is
// left as it was.
Status run_grid(const SweepOptions& options, const std::vector<SubSweep>& subs, const std::vector<RunSpec>& runs,
                const std::vector<FolderInspection>& folders, const std::string& binary, size_t* failed) {
  if (options.aggregate_only) return Status::ok();
  MAORL_TRY(lock_sweep_folders(options, subs));
  std::string disk_full;
  *failed = execute_runs(options, runs, folders, binary, &disk_full);
  if (!disk_full.empty()) {
    return Status::error("the disk is full (%s); the sweep stopped and did not write its table; free "
                         "space and rerun the same command to continue from the snapshots",
                         disk_full.c_str());
  }
  return Status::ok();
}

// How the sweep's finished runs got their learned model (D88): fitted, read
// from the model cache, or otherwise (a model file, or restored from a
// snapshot by a resumed run, which does not say how its first part got it).
struct ModelSources {
  size_t fits = 0;
  size_t cache_reads = 0;
  size_t other = 0;
};

ModelSources count_model_sources(const std::vector<RunSpec>& runs) {
  ModelSources counts;
  for (const RunSpec& run : runs) {
    std::string problem;
    const RunResult result = read_run_result(run, &problem);
    if (result.model_source == "fit") {
      ++counts.fits;
    } else if (result.model_source == "cache") {
      ++counts.cache_reads;
    } else if (!result.model_source.empty()) {
      ++counts.other;
    }
  }
  return counts;
}

// The closing lines: where the tables are (stderr) and the key=value lines a
// script reads (stdout); the exit status says whether every run finished.
int report_tables(const SweepOptions& options, const std::vector<RunSpec>& runs, size_t missing, size_t failed) {
  const size_t run_count = runs.size();
  const ModelSources models = count_model_sources(runs);
  if (models.fits + models.cache_reads + models.other > 0) {
    std::fprintf(stderr, "maorl sweep: learned models: %zu fitted, %zu read from the model cache%s, %zu otherwise (model file or snapshot)\n",
                 models.fits, models.cache_reads,
                 options.model_cache == "none" ? "" : (" " + options.model_cache).c_str(), models.other);
  }
  std::fprintf(stderr, "maorl sweep: table of %zu of %zu runs in %s/table.md and %s/table.csv\n", run_count - missing, run_count,
               options.out_dir.c_str(), options.out_dir.c_str());
  if (missing > 0 && options.aggregate_only) {
    std::fprintf(stderr, "maorl sweep: warning: %zu runs have no summary.json yet; their cells count fewer seeds\n", missing);
  }
  std::printf("table_csv=%s/table.csv\ntable_md=%s/table.md\nimprovement_csv=%s/improvement.csv\nruns=%zu\nfailed=%zu\n"
              "model_fits=%zu\nmodel_cache_reads=%zu\n",
              options.out_dir.c_str(), options.out_dir.c_str(), options.out_dir.c_str(), run_count, failed, models.fits,
              models.cache_reads);
  if (stop_signal() != 0) return 128 + stop_signal();  // the shell's convention for "stopped by a signal"
  return failed == 0 ? 0 : 1;
}

}  // namespace
}  // namespace sweep

int cmd_sweep(int argc, char** argv) {
  using namespace sweep;
  SweepOptions options;
  Status status = parse_sweep_options(argc, argv, &options);
  if (!status.is_ok()) return cli_error(kExitUsage, status);
  if (options.emit_slurm) make_paths_absolute(&options);
  if (const int exit_status = check_layouts(options); exit_status != 0) return exit_status;
  std::vector<SubSweep> subs;
  std::vector<RunSpec> runs;
  status = make_sub_sweeps(options, &subs, &runs);
  if (!status.is_ok()) return cli_error(kExitUsage, status);
  // Resolve every run's configuration now, as its process will: one bad
  // --set, --config, --env or variant setting is one error line before any
  // process starts, and the resolved configurations are what existing run
  // folders are checked against.
  std::vector<RunConfig> configs;
  status = resolve_run_configs(options, subs, runs, &configs);
  if (!status.is_ok()) return cli_error(kExitUsage, status);
  const std::string binary = self_binary();
  if (binary.empty()) return cli_error(kExitRuntime, Status::error("cannot find this program's own path (/proc/self/exe)"));
  // The suite's files first, by one process: the runs only read them.
  if (!options.aggregate_only) {
    status = write_dataset_suite(options, binary);
    if (!status.is_ok()) return cli_error(kExitRuntime, status);
  }
  if (options.emit_slurm) {
    status = emit_slurm(options, runs, binary);
    return status.is_ok() ? 0 : cli_error(kExitRuntime, status);
  }
  std::vector<FolderInspection> folders;
  status = inspect_run_folders(runs, configs, &folders);
  for (size_t s = 0; s < subs.size() && status.is_ok(); ++s) status = make_dirs(subs[s].options.out_dir + "/runs");
  size_t failed = 0;
  if (status.is_ok()) status = run_grid(options, subs, runs, folders, binary, &failed);
  size_t missing = 0;
  if (status.is_ok()) status = write_sweep_tables(options, subs, runs, &missing);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  return report_tables(options, runs, missing, failed);
}

}  // namespace maorl
