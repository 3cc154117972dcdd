// Configuration binding: one TOML file (toml++, no-exceptions mode) applied
// to a table of bindings, each naming a [table] key, its type, its range and
// the variable it sets. Unknown tables and keys, wrong types and
// out-of-range values are refused with the key name and "line L, column C".
// The same binding table writes the resolved configuration back as TOML, so
// the file in a run folder is exactly what the run used and can be fed back.
#pragma once

#include <cstddef>
#include <cstdint>

#include "core/status.h"

namespace maorl {

enum class ConfigType : uint8_t { Int32, Int64, Double, Float, Bool, String, Choice };

// How a key enters a configuration's identity hash (docs/decisions.md D69).
// Always: every key the engine had when run identities were fixed.
// UnlessDefault: a key added later, whose default reproduces the behaviour
// from before it existed; at that value it stays out of the hash, so adding
// a setting never changes an existing run's identity or refuses its
// snapshots. Never: a key that names where something is, not what it is.
enum class ConfigHashRule : uint8_t { Always, UnlessDefault, Never };

struct ConfigBinding {
  const char* table;  // TOML table ("env", "dqn", ...)
  const char* key;
  ConfigType type;
  void* target;
  double min_value;  // inclusive range for numbers
  double max_value;
  const char* const* choices;  // nullptr-terminated list for Choice
  int string_capacity;         // for String and Choice (char array size)
  const char* doc;
  ConfigHashRule hash_rule = ConfigHashRule::Always;
};

// Parses `text` as TOML and applies it to the bindings. `source_name` names the
// file in messages.
Status config_apply_toml(const char* text, size_t length, const char* source_name, const ConfigBinding* bindings,
                         int binding_count);
Status config_apply_file(const char* path, const ConfigBinding* bindings, int binding_count);

// Sets one binding from a command-line string ("--set table.key=value" and
// the named flags use this), validating type and range like the file does.
Status config_set_from_string(const ConfigBinding* bindings, int binding_count, const char* table, const char* key,
                              const char* value);

// Writes every binding as TOML, grouped by table in binding order. Returns
// the number of bytes written (excluding the terminator), or -1 if the
// output did not fit.
int64_t config_write_toml(const ConfigBinding* bindings, int binding_count, char* out, size_t capacity);

// Hash of the resolved configuration text: the identity a snapshot carries.
uint64_t config_hash(const ConfigBinding* bindings, int binding_count);

}  // namespace maorl
