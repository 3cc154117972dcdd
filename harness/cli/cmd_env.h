// maorl env and maorl dataset: inspect a GridWorld layout and its one-step
// transition table, and export or inspect the offline dataset. Other tools
// parse this output; the formats are documented in docs/environment.md and
// docs/dataset_format.md.
//
//   maorl env show [--env v0|v1|FILE]
//   maorl env transitions [--env ...] [--reward-mode small|large] [--step-penalty X] [--wall-penalty X]
//   maorl dataset export [--env ...] [--n-step N] [--include-lava-actions] [--exclude-lava-neighbours]
//                        [--no-deduplicate] [--gamma G] [--reward-mode ...] [--step-penalty X]
//                        [--wall-penalty X] [--format csv] --out FILE
//   maorl dataset info FILE
//
// argv[0] is the subcommand word ("show", "transitions", "export", "info");
// a leading "env" or "dataset" (as the dispatcher in main.cpp passes it) is
// skipped. Returns the exit status: 0 success, 1 runtime error (files, maps,
// data), 2 usage error; every error is one line "maorl: error: ..." on stderr.
#pragma once

namespace maorl {

int cmd_env(int argc, char** argv);
int cmd_dataset(int argc, char** argv);

}  // namespace maorl
