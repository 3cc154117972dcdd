// --emit slurm: the sweep as a Slurm job array (sweep.sbatch), the job that
// aggregates its runs into the table once all succeeded (aggregate.sbatch)
// and the script that submits both (submit.sh); docs/scaling.md. Also the
// sweep's command line in canonical form, which the aggregation job runs.
#include <cstdio>
#include <string>
#include <vector>

#include "harness/io/files.h"
#include "harness/sweep/sweep_internal.h"

namespace maorl {
namespace sweep {
namespace {

std::string join(const std::vector<std::string>& items, const char* separator) {
  std::string out;
  for (size_t i = 0; i < items.size(); ++i) out += (i == 0 ? "" : separator) + items[i];
  return out;
}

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
    // Appended piece by piece: GCC 12 reports a false -Wrestrict on
    // `"-" + std::to_string(...)` once this is inlined into its caller here.
    if (!out.empty()) out += ',';
    out += std::to_string(seeds[i]);
    if (j > i) out += '-' + std::to_string(seeds[j]);
    i = j + 1;
  }
  return out;
}

std::string bash_array(const char* name, const std::vector<std::string>& items) {
  std::string out = std::string(name) + "=(\n";
  for (const std::string& item : items) out += "  " + shell_quote(item) + "\n";
  return out + ")\n";
}

// What every array task does with its run folder once it knows which one it
// is: exactly what the local sweep would do (skip a finished run, resume from
// the latest snapshot, restart one without a snapshot, else run).
constexpr const char kArrayTaskBody[] =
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

std::string array_script(const SweepOptions& options, const std::vector<RunSpec>& runs, const std::string& binary,
                         const std::string& slurm_logs) {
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
  return array + kArrayTaskBody;
}

std::string aggregate_script(const SweepOptions& options, const std::string& binary, const std::string& slurm_logs) {
  std::string aggregate = "#!/bin/bash\n";
  aggregate += "#SBATCH --job-name=maorl-aggregate\n#SBATCH --ntasks=1\n#SBATCH --cpus-per-task=1\n";
  aggregate += "#SBATCH --output=" + slurm_logs + "/aggregate-%j.out\n";
  aggregate +=
      "# Written by `maorl sweep --emit slurm`: submitted by submit.sh to start after every array task succeeded\n"
      "# (afterok); writes table.csv and table.md from the run folders.\n"
      "set -euo pipefail\n";
  aggregate += "exec " + sweep_command_line(options, binary.c_str(), true) + "\n";
  return aggregate;
}

std::string submit_script(const SweepOptions& options, size_t run_count, const std::string& array_path,
                          const std::string& aggregate_path, const std::string& slurm_logs) {
  std::string submit = "#!/bin/bash\n";
  submit +=
      "# Submits the run array and the aggregation job that waits for it. Extra arguments go to both sbatch\n"
      "# calls (e.g. --partition=short --time=02:00:00 --account=myproject).\n"
      "set -euo pipefail\n";
  submit += "ARRAY_JOB_ID=$(sbatch --parsable \"$@\" " + shell_quote(array_path) + ")\n";
  submit += "ARRAY_JOB_ID=${ARRAY_JOB_ID%%;*}  # --parsable prints <id> or <id>;<cluster>\n";
  submit += "AGGREGATE_JOB_ID=$(sbatch --parsable --dependency=afterok:$ARRAY_JOB_ID \"$@\" " + shell_quote(aggregate_path) + ")\n";
  submit += "AGGREGATE_JOB_ID=${AGGREGATE_JOB_ID%%;*}\n";
  submit += "echo \"submitted run array $ARRAY_JOB_ID (" + std::to_string(run_count) +
            " tasks) and aggregation job $AGGREGATE_JOB_ID (after the array succeeds)\"\n";
  submit += "echo \"table: " + options.out_dir + "/table.md; per-task logs: " + slurm_logs + "\"\n";
  return submit;
}

}  // namespace

std::string sweep_command_line(const SweepOptions& options, const char* binary, bool aggregate_only) {
  std::vector<std::string> args{binary,
                                "sweep",
                                "--envs",
                                join(options.envs, ","),
                                "--agents",
                                join(options.agents, ","),
                                "--seeds",
                                seed_list_text(options.seeds)};
  if (!options.datasets.empty()) args.insert(args.end(), {"--datasets", join(options.datasets, ",")});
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

Status emit_slurm(const SweepOptions& options, const std::vector<RunSpec>& runs, const std::string& binary) {
  const std::string slurm_logs = options.out_dir + "/slurm";
  MAORL_TRY(make_dirs(options.out_dir + "/runs"));
  MAORL_TRY(make_dirs(slurm_logs));
  const std::string array_path = options.out_dir + "/sweep.sbatch";
  const std::string aggregate_path = options.out_dir + "/aggregate.sbatch";
  MAORL_TRY(write_text_file(array_path, array_script(options, runs, binary, slurm_logs), 0755));
  MAORL_TRY(write_text_file(aggregate_path, aggregate_script(options, binary, slurm_logs), 0755));
  MAORL_TRY(write_text_file(options.out_dir + "/submit.sh", submit_script(options, runs.size(), array_path, aggregate_path, slurm_logs),
                            0755));
  std::printf("sbatch_script=%s\naggregate_script=%s\nsubmit_script=%s/submit.sh\nruns=%zu\n", array_path.c_str(),
              aggregate_path.c_str(), options.out_dir.c_str(), runs.size());
  return Status::ok();
}

}  // namespace sweep
}  // namespace maorl
