#include "harness/sweep/sweep_variants.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string_view>

#include "core/toml.h"

#include "harness/io/files.h"

namespace maorl {
namespace {

// The shortest decimal text that reads back as the same double, so the
// command line and table.md show 0.1 rather than 0.10000000000000001. A
// floating-point TOML value keeps a '.' (or exponent) so an integer key
// given 1.0 is refused as the file would refuse it.
std::string double_text(double value) {
  char text[64];
  for (int digits = 1; digits <= 17; ++digits) {
    std::snprintf(text, sizeof(text), "%.*g", digits, value);
    if (std::strtod(text, nullptr) == value) break;
  }
  std::string out = text;
  if (out.find_first_of(".eEni") == std::string::npos) out += ".0";
  return out;
}

// The --set value text of a TOML scalar; false for arrays, tables and dates.
bool value_text(const toml::node& node, std::string* out) {
  if (const auto* v = node.as_boolean()) {
    *out = v->get() ? "true" : "false";
  } else if (const auto* i = node.as_integer()) {
    *out = std::to_string(i->get());
  } else if (const auto* d = node.as_floating_point()) {
    *out = double_text(d->get());
  } else if (const auto* s = node.as_string()) {
    *out = s->get();
  } else {
    return false;
  }
  return true;
}

std::string where(const std::string& path, const toml::source_region& region) {
  return path + ": line " + std::to_string(region.begin.line) + ", column " + std::to_string(region.begin.column);
}

// Flattens a variant's (possibly nested, for dotted keys) table into
// "table.key=value" settings.
Status collect_sets(const std::string& path, const std::string& variant, const std::string& prefix, const toml::table& table,
                    std::vector<std::pair<toml::source_position, std::string>>* sets) {
  for (auto&& [key, node] : table) {
    const std::string name = prefix.empty() ? std::string(key.str()) : prefix + "." + std::string(key.str());
    if (const toml::table* nested = node.as_table()) {
      MAORL_TRY(collect_sets(path, variant, name, *nested, sets));
      continue;
    }
    std::string value;
    if (!value_text(node, &value)) {
      return Status::error("--variants: %s: variant '%s': '%s' must be a number, true/false or a string", where(path, node.source()).c_str(),
                           variant.c_str(), name.c_str());
    }
    if (value.find('\0') != std::string::npos || value.find('\n') != std::string::npos) {
      return Status::error("--variants: %s: variant '%s': '%s' holds a NUL or newline character", where(path, node.source()).c_str(),
                           variant.c_str(), name.c_str());
    }
    sets->push_back({node.source().begin, name + "=" + value});
  }
  return Status::ok();
}

bool before(const toml::source_position& a, const toml::source_position& b) {
  return a.line != b.line ? a.line < b.line : a.column < b.column;
}

}  // namespace

bool valid_variant_name(const std::string& name) {
  if (name.empty() || name == "." || name == "..") return false;
  for (char c : name) {
    const bool ok = (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '.' || c == '-';
    if (!ok) return false;
  }
  return true;
}

Status load_sweep_variants(const std::string& path, std::vector<SweepVariant>* variants) {
  variants->clear();
  std::string text;
  if (!read_text_file(path, &text)) return Status::error("--variants: cannot read '%s'", path.c_str());
  if (text.size() > (1u << 20)) return Status::error("--variants: '%s' is larger than 1 MiB", path.c_str());
  // toml++ 3.3.0 can reach undefined behaviour on some non-ASCII bytes
  // (core/config.cpp explains where); a variants file needs none.
  for (size_t i = 0; i < text.size(); ++i) {
    if ((unsigned char)text[i] >= 0x80) {
      return Status::error("--variants: '%s' has a non-ASCII byte at offset %zu; variant files must be ASCII", path.c_str(), i);
    }
  }
  toml::parse_result result = toml::parse(std::string_view(text), std::string_view(path));
  if (!result) {
    const std::string_view description = result.error().description();
    return Status::error("--variants: %s: invalid TOML: %.*s", where(path, result.error().source()).c_str(), (int)description.size(),
                         description.data());
  }
  const toml::table& root = result.table();
  for (auto&& [key, node] : root) {
    if (key.str() != "variant" || !node.is_table()) {
      return Status::error("--variants: %s: '%.*s' is not a [variant.NAME] table; the file holds only those",
                           where(path, node.source()).c_str(), (int)key.str().size(), key.str().data());
    }
  }
  const toml::table* tables = root["variant"].as_table();
  if (tables == nullptr || tables->empty()) {
    return Status::error("--variants: '%s' defines no variant; write one [variant.NAME] table per variant", path.c_str());
  }
  // toml++ keeps keys sorted; the tables keep the file's order by their position.
  std::vector<std::pair<toml::source_position, SweepVariant>> ordered;
  for (auto&& [key, node] : *tables) {
    const std::string name(key.str());
    if (!valid_variant_name(name)) {
      return Status::error("--variants: %s: variant name '%s' must be letters, digits, '_', '.' and '-' (and not '.' or '..')",
                           where(path, node.source()).c_str(), name.c_str());
    }
    const toml::table* table = node.as_table();
    if (table == nullptr) {
      return Status::error("--variants: %s: variant.%s must be a table like [variant.%s]", where(path, node.source()).c_str(),
                           name.c_str(), name.c_str());
    }
    std::vector<std::pair<toml::source_position, std::string>> sets;
    MAORL_TRY(collect_sets(path, name, "", *table, &sets));
    std::stable_sort(sets.begin(), sets.end(), [](const auto& a, const auto& b) { return before(a.first, b.first); });
    SweepVariant variant;
    variant.name = name;
    for (auto& set : sets) variant.sets.push_back(std::move(set.second));
    ordered.push_back({node.source().begin, std::move(variant)});
  }
  std::stable_sort(ordered.begin(), ordered.end(), [](const auto& a, const auto& b) { return before(a.first, b.first); });
  for (auto& entry : ordered) variants->push_back(std::move(entry.second));
  return Status::ok();
}

}  // namespace maorl
