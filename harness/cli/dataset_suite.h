// The named dataset suite (docs/dataset_format.md "The dataset suite",
// docs/decisions.md D85): for each layout, six datasets in the manner of
// D4RL's and Minari's names, each made from a fixed seed and episode count,
// so that a user types a name and everyone gets the same bytes.
//
//   exhaustive  every transition of the true GridWorld with the penalised lava
//               moves (the offline agents' generated dataset), 2-step rows
//   expert      100 episodes of the shortest-path policy, epsilon 0.1, seed 0
//   medium      100 episodes of the same policy with epsilon 0.5, seed 0
//   random      100 episodes of the uniform policy, seed 0
//   mixed       random's 100 episodes, then expert's 100 (D4RL's medium-expert
//               is such a concatenation)
//   replay      the FIFO replay of an online run (D4RL's medium-replay): the
//               last dqn.replay_capacity steps that online DQN of seed 0 took in
//               its 300 training episodes, at the layout's defaults
//
// Each is a Minari folder <suite>/gridworld-<layout>/<name>-v0 whose
// dataset_id is "gridworld-<layout>/<name>-v0" (a map file's layout is its
// file name without folder and extension; harness/io/dataset_names.h).
#pragma once

#include <string>

#include "core/status.h"
#include "harness/engine/run_config.h"
#include "harness/io/dataset_names.h"

namespace maorl {

// Writes the named dataset of the layout `env` into `folder` (a Minari
// folder); refuses a folder that already holds a dataset file.
Status dataset_suite_write(const char* env, const char* name, const std::string& folder);

// The named dataset's folder under `suite`, written first when it is not
// there (*written says so); an existing file must carry the name's
// dataset_id, or it is refused in one line naming the file.
Status dataset_suite_ensure(const char* env, const char* name, const std::string& suite, std::string* folder, bool* written);

// Before a run, plan or profile: the file of a named dataset (dataset.name)
// under dataset.suite, written when missing (a line on stderr says so).
Status ensure_named_dataset(const RunConfig& config);

// `maorl dataset suite [--envs v0,v1] [--names a,b] --out DIR`: argv[0] is "suite".
int cmd_dataset_suite(int argc, char** argv);

}  // namespace maorl
