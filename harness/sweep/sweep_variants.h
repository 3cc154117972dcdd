// The variants file of `maorl sweep --variants FILE.toml`: one table per
// variant, each key a configuration setting that the variant's runs get as
// `--set key=value` after the sweep's own --set options.
//
//   [variant.default]
//   [variant.threshold_1]
//   "sngp.halt_threshold" = 1.0
//   [variant.terminal_halt]
//   sngp.halt_ends_episode = true    # dotted keys work too
//
// Only the file's shape is checked here; whether a key exists and its value
// fits is decided by `maorl run`'s own configuration resolution, which the
// sweep runs for every run before anything starts.
#pragma once

#include <string>
#include <vector>

#include "core/status.h"

namespace maorl {

struct SweepVariant {
  std::string name;               // [A-Za-z0-9_.-]+, the sub-sweep's folder name
  std::vector<std::string> sets;  // "table.key=value", in file order
};

// A variant name is a folder name of those characters, not "." or "..".
bool valid_variant_name(const std::string& name);

// Reads the variants in file order. Refuses an empty file, a top-level key
// other than [variant.*], a bad name, and values that are arrays or dates.
Status load_sweep_variants(const std::string& path, std::vector<SweepVariant>* variants);

}  // namespace maorl
