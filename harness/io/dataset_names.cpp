#include "harness/io/dataset_names.h"

#include <cstring>

namespace maorl {

bool dataset_suite_has(const char* name) {
  for (const char* const* n = kDatasetSuiteNames; *n != nullptr; ++n) {
    if (std::strcmp(*n, name) == 0) return true;
  }
  return false;
}

bool dataset_name_is_file(const char* name) { return dataset_suite_has(name) && std::strcmp(name, "exhaustive") != 0; }

std::string dataset_suite_name_list() {
  std::string list;
  for (const char* const* n = kDatasetSuiteNames; *n != nullptr; ++n) list += (list.empty() ? "" : ", ") + std::string(*n);
  return list;
}

std::string dataset_suite_layout_label(const char* env) {
  std::string label = env;
  const size_t slash = label.find_last_of('/');
  if (slash != std::string::npos) label = label.substr(slash + 1);
  const size_t dot = label.find_last_of('.');
  if (dot != std::string::npos && dot > 0) label = label.substr(0, dot);
  return label;
}

std::string dataset_suite_id(const char* env, const char* name) {
  return "gridworld-" + dataset_suite_layout_label(env) + "/" + name + "-v0";
}

std::string dataset_suite_folder(const char* suite, const char* env, const char* name) {
  return std::string(suite) + "/" + dataset_suite_id(env, name);
}

}  // namespace maorl
