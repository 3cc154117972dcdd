// maorl: the harness binary. Dispatches to the subcommands; every error is
// one line "maorl: error: ..." on stderr and a non-zero exit status.
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sys/prctl.h>
#include <unistd.h>

#include "core/determinism.h"
#include "harness/cli/commands.h"
#include "harness/io/cli.h"

namespace {

void print_help() {
  std::puts(
      "maorl - Model Aligned Offline Reinforcement Learning engine\n"
      "\n"
      "usage: maorl <command> [options]\n"
      "\n"
      "  run      [--env v0|v1|FILE] [--agent online|offline|gradalign|nsa|mborl|cql|bcq] [--seed N] [--episodes N]\n"
      "           [--learner auto|dqn|cql|bcq] [--config FILE] [--out DIR] [--snapshot-every STEPS] [--rollout-mdp learned|true]\n"
      "           [--set table.key=value ...] [--profile] [--memory-limit MIB]\n"
      "                                           run an experiment (default: v0, gradalign, seed 0);\n"
      "                                           --profile adds wall time by phase of the whole run\n"
      "  resume   SNAPSHOT [--out DIR]            continue a run from a snapshot to its configured end\n"
      "  verify   RUN_DIR                         replay every snapshot interval and compare state hashes\n"
      "  plan     [run options]                   print the memory plan (bytes per component)\n"
      "  config   [--reference] [run options]     print the resolved configuration (or the key table)\n"
      "  env      show|transitions --env ...      print a layout or its one-step transition table\n"
      "  dataset  export|collect|import|info|suite ... write, collect (random|medium|expert), import or inspect\n"
      "                                           a dataset (the CSV, or Minari HDF5 with --format minari), or\n"
      "                                           write the named suite (exhaustive, expert, medium, random, mixed, replay)\n"
      "  model    train --env ... --out DIR       train the SNGP dynamics model and report HALT quality\n"
      "  align    --dataset F --rollout F ...     run PGD alignment on files and print the MMD\n"
      "  figures  DIR [--format svg,png|svg|png]  SVG figures and a PNG beside each (DIR/figures)\n"
      "  profile  [run options] [--steps N]       per-phase cost of the alignment step\n"
      "  sweep    --envs v0,v1 --agents A,B --seeds 0-6 [--datasets D,E] [--episodes N] [--jobs J] [--set ...] [--config F] --out DIR\n"
      "           [--variants FILE.toml] [--aggregate-only | --emit slurm]  every (env, agent, seed) as a resumable run;\n"
      "                                           table.md/table.csv with IQM [95% CI], improvement.csv with P(X > Y)\n"
      "  help                                     this text\n"
      "\n"
      "See README.md and docs/ for details.");
  std::printf("\nbuilt for %s (golden state hashes are pinned per instruction-set level)\n", maorl::build_isa_name());
}

}  // namespace

// A run started by `maorl sweep` (which sets MAORL_SWEEP_PID) dies with the
// sweep, even when the sweep is killed by SIGKILL: an orphan would go on
// writing into a folder that the rerun of the sweep resumes (issue 16).
static bool follow_sweep_parent() {
  const char* parent = std::getenv("MAORL_SWEEP_PID");
  if (parent == nullptr) return true;
  const long long parent_pid = std::atoll(parent);
  unsetenv("MAORL_SWEEP_PID");
  prctl(PR_SET_PDEATHSIG, SIGKILL);
  return (long long)getppid() == parent_pid;  // false: the sweep died before prctl
}

int main(int argc, char** argv) {
  if (!follow_sweep_parent()) {
    return maorl::cli_errorf(maorl::kExitRuntime, "the sweep that started this run has already exited");
  }
  const maorl::Status isa = maorl::check_cpu_supports_build_isa();
  if (!isa.is_ok()) {
    return maorl::cli_error(maorl::kExitUsage, isa);
  }
  if (argc < 2) {
    // No arguments: the embedded default experiment (README quick start).
    char program[] = "run";
    char* run_argv[] = {program, nullptr};
    return maorl::cmd_run(1, run_argv);
  }
  const char* command = argv[1];
  if (std::strcmp(command, "help") == 0 || std::strcmp(command, "--help") == 0 || std::strcmp(command, "-h") == 0) {
    print_help();
    return 0;
  }
  for (const maorl::Command& c : maorl::kCommands) {
    if (c.name != nullptr && std::strcmp(c.name, command) == 0) return c.run(argc - 1, argv + 1);
  }
  return maorl::cli_errorf(maorl::kExitUsage, "unknown command '%s' (try 'maorl help')", command);
}
