// The names of the dataset suite and where each lives (docs/dataset_format.md
// "The dataset suite", docs/decisions.md D85). The suite's content is made by
// harness/cli/dataset_suite.cpp; the engine reads a named dataset from its
// folder, so the naming rule is here, below both.
#pragma once

#include <string>

namespace maorl {

// The names, then nullptr. exhaustive is the dataset the engine generates
// itself; the others are files of the suite.
inline constexpr const char* kDatasetSuiteNames[] = {"exhaustive", "expert", "medium", "random", "mixed", "replay", nullptr};
bool dataset_suite_has(const char* name);
// True for a name whose data a run reads from the suite's folder (all but
// exhaustive; false for an empty name).
bool dataset_name_is_file(const char* name);
// "exhaustive, expert, medium, random, mixed, replay": what a refusal lists.
std::string dataset_suite_name_list();

// "v0", "v1", or a map file's name without folder and extension.
std::string dataset_suite_layout_label(const char* env);
// "gridworld-<layout>/<name>-v0", a Minari dataset id (namespace/name-version).
std::string dataset_suite_id(const char* env, const char* name);
// <suite>/<dataset id>: the dataset's Minari folder.
std::string dataset_suite_folder(const char* suite, const char* env, const char* name);

}  // namespace maorl
