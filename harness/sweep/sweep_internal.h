// The sweep room's own shared types and steps, for its files only (the
// public entry point is cmd_sweep.h). The room is cut along the command's
// sections:
//
//   options.cpp      the command line: flags into SweepOptions
//   run_folders.cpp  the grid as run specs, their folders, and what a folder holds
//   scheduler.cpp    the `maorl run`/`resume` processes, J at a time, and the progress line
//   table.cpp        the aggregation: table.csv, table.md, improvement.csv
//   slurm.cpp        --emit slurm, and the sweep's command line in canonical form
//   cmd_sweep.cpp    cmd_sweep: the steps above in order
//
// Everything here lives in maorl::sweep so that the names, which were local
// to one file before the cut, cannot meet another room's.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <sys/types.h>
#include <vector>

#include "core/status.h"
#include "harness/engine/run_config.h"

namespace maorl {
namespace sweep {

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
  // --datasets: names of the dataset suite (harness/io/dataset_names.h);
  // empty: the configuration's dataset. Each is a sub-sweep OUT/<name>.
  std::vector<std::string> datasets;
  // --model-cache DIR|none: the runs' sngp.model_cache (D88); empty until
  // the options are checked, then OUT/model-cache unless given.
  std::string model_cache;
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
  std::string dataset;  // empty without --datasets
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
  // summary.json's model.source: fit, cache, model_path, snapshot; empty
  // for an agent without a learned model.
  std::string model_source;
};

// ---------------------------------------------------------------------------
// options.cpp

// argv[0] is "sweep". Fills *out from the flags and checks how they combine;
// --jobs left out becomes the number of online cores.
Status parse_sweep_options(int argc, char** argv, SweepOptions* out);

// ---------------------------------------------------------------------------
// run_folders.cpp

// A built-in layout keeps its name; a map file is named by its file name
// without folder and extension, so the run folder name stays a plain word.
std::string env_label(const std::string& env);

// The flags every run of the sweep shares, in the order `maorl run` is given them.
std::vector<std::string> common_run_flags(const SweepOptions& options);

// With --variants one sub-sweep per variant, else the sweep itself; each
// sub-sweep's runs in *runs, --envs x --agents x --seeds. Refuses a variants
// file that cannot be loaded and two envs whose runs would share folders.
Status make_sub_sweeps(const SweepOptions& options, std::vector<SubSweep>* subs, std::vector<RunSpec>* runs);

// Resolves every run's configuration exactly as its `maorl run` process
// will; the first error names its variant.
Status resolve_run_configs(const SweepOptions& options, const std::vector<SubSweep>& subs, const std::vector<RunSpec>& runs,
                           std::vector<RunConfig>* configs);

FolderInspection inspect_run_folder(const std::string& dir);

// Inspects every run folder; a finished or resumable one must hold the
// configuration this sweep asks for.
Status inspect_run_folders(const std::vector<RunSpec>& runs, const std::vector<RunConfig>& configs,
                           std::vector<FolderInspection>* folders);

// Removes all but the latest `keep` snapshots of a run this sweep started.
void prune_snapshots(const std::string& dir, int64_t keep);

// Keeps the user's partial data: DIR/runs/E-A-seedS.partial-<n>.
Status move_aside(const std::string& dir, std::string* moved_to);

// A finished run's numbers; not present, with *problem saying why when it is
// not simply unfinished, when summary.json or metrics.csv cannot be used.
RunResult read_run_result(const RunSpec& run, std::string* problem);

// ---------------------------------------------------------------------------
// scheduler.cpp

// This program's own path, which every run is started with; empty if unknown.
std::string self_binary();

// Takes the sweep's lock in every folder it writes runs into; the locks are
// held until this process exits.
Status lock_sweep_folders(const SweepOptions& options, const std::vector<SubSweep>& subs);

// Runs every unfinished run, at most options.jobs at a time. Returns the
// number of runs that failed (a failure does not stop the others). A run
// that failed on a full disk stops the starting of more and is named in
// *disk_full.
size_t execute_runs(const SweepOptions& options, const std::vector<RunSpec>& runs, const std::vector<FolderInspection>& folders,
                    const std::string& binary, std::string* disk_full);

// The SIGINT/SIGTERM that stopped execute_runs, or 0.
int stop_signal();

// With --datasets: the suite's files of every --envs layout in
// OUT/datasets, written by one `maorl dataset suite` process before any run
// starts (its log: OUT/datasets/suite.log), so parallel runs never write one.
Status write_dataset_suite(const SweepOptions& options, const std::string& binary);
// Where a --datasets sweep keeps the suite's files.
std::string dataset_suite_dir(const SweepOptions& options);

// ---------------------------------------------------------------------------
// table.cpp

// Table and script files are rewritten whole on every sweep; temp + rename
// keeps a reader (or a crash) from ever seeing half a table.
Status write_text_file(const std::string& path, const std::string& text, mode_t mode);

// Every sub-sweep's tables in its folder and, with --variants, the tables of
// all variants in options.out_dir. Runs without a usable summary are counted
// in *missing_runs.
Status write_sweep_tables(const SweepOptions& options, const std::vector<SubSweep>& subs, const std::vector<RunSpec>& runs,
                          size_t* missing_runs);

// ---------------------------------------------------------------------------
// slurm.cpp

// The sweep command line in canonical form: the table records it, and the
// Slurm aggregation job runs it with --aggregate-only.
std::string sweep_command_line(const SweepOptions& options, const char* binary, bool aggregate_only);

// Writes sweep.sbatch, aggregate.sbatch and submit.sh into options.out_dir.
Status emit_slurm(const SweepOptions& options, const std::vector<RunSpec>& runs, const std::string& binary);

}  // namespace sweep
}  // namespace maorl
