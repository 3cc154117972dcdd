// Subcommands of the maorl binary that run the engine. Each takes argv with
// argv[0] = the subcommand name and returns the process exit status
// (0 success, 1 runtime error, 2 usage error).
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "align/aligner.h"
#include "core/status.h"
#include "harness/engine/engine.h"
#include "harness/engine/run_config.h"

namespace maorl {

int cmd_run(int argc, char** argv);
int cmd_resume(int argc, char** argv);
int cmd_verify(int argc, char** argv);
int cmd_plan(int argc, char** argv);
// Prints the resolved configuration (TOML), or with --reference the key table.
int cmd_config(int argc, char** argv);

// The code paths of those commands as functions, for callers other than the
// binary (the Python module). cmd_run / cmd_resume / cmd_verify are thin
// wrappers around them, so the files written and the hashes are the same.
// `maorl run --profile`: wall time by phase of one whole run, from the
// engine's RunPhaseHook and the aligner's AlignPhaseHook. The clock is read
// only in those hooks (cmd_run.cpp); the run's state hash is the same with
// and without profiling.
struct RunProfile {
  double seconds[(int)RunPhase::kCount] = {};
  int64_t calls[(int)RunPhase::kCount] = {};
  double align_seconds[(int)AlignPhase::kCount] = {};
  int64_t align_calls[(int)AlignPhase::kCount] = {};
  double wall_seconds = 0.0;  // engine_init to summary.json
  int64_t steps = 0;
  int64_t episodes = 0;
  int64_t model_table_hits = 0;     // learned-model steps answered by the table
  int64_t model_live_queries = 0;   // learned-model steps that ran the SNGP
};
// The table `maorl run --profile` prints (one phase per line, seconds,
// share of the wall time, microseconds per call).
std::string format_run_profile(const RunProfile& profile);

struct RunControl {
  // Polled once per engine step; returning true stops the run after that
  // step: a snapshot of the stopped state is written (atomically, so the
  // previous snapshots stay intact) and no summary.json. Must not throw.
  bool (*should_stop)(void* context) = nullptr;
  void* context = nullptr;
  bool progress = true;  // the progress line on stderr
  RunProfile* profile = nullptr;  // when set, run_to_folder times every phase into it
};
struct RunOutcome {
  std::string dir;
  uint64_t state_hash = 0;
  double wall_seconds = 0.0;
  bool stopped = false;       // should_stop ended the run early
  std::string last_snapshot;  // the snapshot written last
};
// `maorl run`: a fresh run of `config` into `dir` (empty: the default
// runs/<env>-<agent>-seed<N>); refuses a folder that already holds a run.
Status run_to_folder(const RunConfig& config, const std::string& dir, const RunControl& control, RunOutcome* outcome);
// `maorl resume SNAPSHOT [--out DIR]`: continues to the configured end,
// in the snapshot's run folder when out_dir is empty.
Status resume_from_snapshot(const char* snapshot, const std::string& out_dir, const RunControl& control,
                            RunOutcome* outcome);
// `maorl verify RUN_DIR`: one line per snapshot into *lines (and to `echo`
// as it goes, when not null); *mismatches counts hash mismatches (errors
// are a Status).
Status verify_run_folder(const std::string& dir, FILE* echo, std::vector<std::string>* lines, int* verified,
                         int* mismatches);

}  // namespace maorl
