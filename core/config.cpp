#include "core/config.h"

#include <algorithm>
#include <cerrno>
#include <cstdarg>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "core/toml.h"
#include "core/hash.h"

namespace maorl {
namespace {

const ConfigBinding* find_binding(const ConfigBinding* bindings, int count, const char* table, const char* key) {
  for (int i = 0; i < count; ++i) {
    if (std::strcmp(bindings[i].table, table) == 0 && std::strcmp(bindings[i].key, key) == 0) return &bindings[i];
  }
  return nullptr;
}

bool table_known(const ConfigBinding* bindings, int count, const char* table) {
  for (int i = 0; i < count; ++i) {
    if (std::strcmp(bindings[i].table, table) == 0) return true;
  }
  return false;
}

const char* type_name(ConfigType type) {
  switch (type) {
    case ConfigType::Int32:
    case ConfigType::Int64: return "an integer";
    case ConfigType::Double:
    case ConfigType::Float: return "a number";
    case ConfigType::Bool: return "true or false";
    case ConfigType::String: return "a string";
    case ConfigType::Choice: return "one of the listed names";
  }
  return "?";
}

Status check_range(const ConfigBinding& b, double value, const char* where) {
  if (!(value >= b.min_value && value <= b.max_value)) {
    return Status::error("%s%s.%s = %.17g is out of range [%.17g, %.17g]", where, b.table, b.key, value, b.min_value,
                         b.max_value);
  }
  return Status::ok();
}

// Length of the well-formed UTF-8 sequence at text[0] (RFC 3629: no
// overlong forms, no surrogates, at most U+10FFFF), or 0 if it is not one.
size_t utf8_sequence_length(const unsigned char* text, size_t available) {
  const unsigned char c = text[0];
  if (c < 0x80) return 1;
  size_t length = 0;
  unsigned char lowest = 0x80, highest = 0xBF;  // the allowed range of the second byte
  if (c >= 0xC2 && c <= 0xDF) {
    length = 2;
  } else if (c >= 0xE0 && c <= 0xEF) {
    length = 3;
    if (c == 0xE0) lowest = 0xA0;
    if (c == 0xED) highest = 0x9F;
  } else if (c >= 0xF0 && c <= 0xF4) {
    length = 4;
    if (c == 0xF0) lowest = 0x90;
    if (c == 0xF4) highest = 0x8F;
  } else {
    return 0;
  }
  if (available < length || text[1] < lowest || text[1] > highest) return 0;
  for (size_t i = 2; i < length; ++i) {
    if ((text[i] & 0xC0) != 0x80) return 0;
  }
  return length;
}

// Offset of the first byte that does not start well-formed UTF-8, or length.
size_t first_invalid_utf8(const char* text, size_t length) {
  size_t i = 0;
  while (i < length) {
    const size_t n = utf8_sequence_length((const unsigned char*)text + i, length - i);
    if (n == 0) return i;
    i += n;
  }
  return length;
}

// TOML is UTF-8 and toml++ refuses anything else, so a value that is not
// could be used once but never read back from config.toml or a snapshot.
// Refused here, naming the key (and, in a file, the line and column), before
// the parser's own message, which names neither key nor table.
Status refuse_invalid_utf8(const char* text, size_t length, const char* source) {
  const size_t bad = first_invalid_utf8(text, length);
  if (bad == length) return Status::ok();
  unsigned line = 1;
  size_t line_start = 0;
  char table[64] = "";
  for (size_t i = 0; i < bad; ++i) {
    if (text[i] != '\n') continue;
    ++line;
    line_start = i + 1;
    size_t j = line_start;
    while (j < bad && (text[j] == ' ' || text[j] == '\t')) ++j;
    if (j < bad && text[j] == '[') {
      size_t n = 0;
      for (++j; j < bad && text[j] != ']' && text[j] != '\n' && n + 1 < sizeof(table); ++j) {
        if (text[j] != ' ' && text[j] != '\t') table[n++] = text[j];
      }
      table[n] = '\0';
    }
  }
  const unsigned column = (unsigned)(bad - line_start + 1);
  const char* equals = (const char*)std::memchr(text + line_start, '=', bad - line_start);
  if (equals == nullptr) {
    return Status::error("%s: line %u, column %u: the text is not valid UTF-8", source, line, column);
  }
  size_t key_begin = line_start, key_end = (size_t)(equals - text);
  while (key_begin < key_end && (text[key_begin] == ' ' || text[key_begin] == '\t')) ++key_begin;
  while (key_end > key_begin && (text[key_end - 1] == ' ' || text[key_end - 1] == '\t')) --key_end;
  const int key_length = (int)std::min<size_t>(key_end - key_begin, 64);
  return Status::error("%s: line %u, column %u: the value of %s%s%.*s is not valid UTF-8", source, line, column, table,
                       table[0] != '\0' ? "." : "", key_length, text + key_begin);
}

Status set_string(const ConfigBinding& b, const char* text, const char* where) {
  const size_t length = std::strlen(text);
  if (first_invalid_utf8(text, length) != length) {
    return Status::error("%s%s.%s is not valid UTF-8 (byte %zu of the value); configuration text must be UTF-8", where,
                         b.table, b.key, first_invalid_utf8(text, length) + 1);
  }
  if ((int)length >= b.string_capacity) {
    return Status::error("%s%s.%s is too long (%zu characters, at most %d)", where, b.table, b.key, length,
                         b.string_capacity - 1);
  }
  if (b.type == ConfigType::Choice) {
    bool found = false;
    char allowed[256] = {0};
    size_t used = 0;
    for (const char* const* c = b.choices; *c != nullptr; ++c) {
      if (std::strcmp(*c, text) == 0) found = true;
      used += (size_t)std::snprintf(allowed + used, sizeof(allowed) - used, "%s%s", c == b.choices ? "" : ", ", *c);
      if (used >= sizeof(allowed)) used = sizeof(allowed) - 1;
    }
    if (!found) return Status::error("%s%s.%s = \"%s\" is not one of: %s", where, b.table, b.key, text, allowed);
  }
  std::memcpy(b.target, text, length + 1);
  return Status::ok();
}

Status set_number(const ConfigBinding& b, double value, bool is_integer, const char* where) {
  switch (b.type) {
    case ConfigType::Int32:
    case ConfigType::Int64: {
      if (!is_integer) return Status::error("%s%s.%s must be an integer", where, b.table, b.key);
      MAORL_TRY(check_range(b, value, where));
      if (b.type == ConfigType::Int32) {
        *static_cast<int32_t*>(b.target) = (int32_t)value;
      } else {
        *static_cast<int64_t*>(b.target) = (int64_t)value;
      }
      return Status::ok();
    }
    case ConfigType::Double:
    case ConfigType::Float:
      if (!std::isfinite(value)) return Status::error("%s%s.%s must be a finite number", where, b.table, b.key);
      MAORL_TRY(check_range(b, value, where));
      if (b.type == ConfigType::Double) {
        *static_cast<double*>(b.target) = value;
      } else {
        *static_cast<float*>(b.target) = (float)value;
      }
      return Status::ok();
    default: return Status::error("%s%s.%s must be %s", where, b.table, b.key, type_name(b.type));
  }
}

Status apply_node(const ConfigBinding& b, const toml::node& node, const char* where) {
  switch (b.type) {
    case ConfigType::Int32:
    case ConfigType::Int64:
      if (!node.is_integer()) return Status::error("%s%s.%s must be %s", where, b.table, b.key, type_name(b.type));
      {
        const int64_t v = node.as_integer()->get();
        if ((double)v < b.min_value || (double)v > b.max_value) {
          return Status::error("%s%s.%s = %lld is out of range [%.17g, %.17g]", where, b.table, b.key, (long long)v,
                               b.min_value, b.max_value);
        }
        if (b.type == ConfigType::Int32) {
          *static_cast<int32_t*>(b.target) = (int32_t)v;
        } else {
          *static_cast<int64_t*>(b.target) = v;
        }
      }
      return Status::ok();
    case ConfigType::Double:
    case ConfigType::Float:
      if (node.is_integer()) return set_number(b, (double)node.as_integer()->get(), true, where);
      if (!node.is_floating_point()) return Status::error("%s%s.%s must be %s", where, b.table, b.key, type_name(b.type));
      return set_number(b, node.as_floating_point()->get(), false, where);
    case ConfigType::Bool:
      if (!node.is_boolean()) return Status::error("%s%s.%s must be %s", where, b.table, b.key, type_name(b.type));
      *static_cast<bool*>(b.target) = node.as_boolean()->get();
      return Status::ok();
    case ConfigType::String:
    case ConfigType::Choice: {
      if (!node.is_string()) return Status::error("%s%s.%s must be a string", where, b.table, b.key);
      const std::string& text = node.as_string()->get();
      if (std::memchr(text.data(), '\0', text.size()) != nullptr) {
        return Status::error("%s%s.%s contains a NUL character", where, b.table, b.key);
      }
      return set_string(b, text.c_str(), where);
    }
  }
  return Status::error("internal: unknown config type");
}

void format_where(char* out, size_t capacity, const char* source, const toml::source_region& region) {
  std::snprintf(out, capacity, "%s: line %u, column %u: ", source, (unsigned)region.begin.line,
                (unsigned)region.begin.column);
}

// toml++ 3.3.0 (the Debian 12 package) reaches __builtin_unreachable() when
// it asks whether some non-ASCII characters are whitespace (upstream
// marzer/tomlplusplus#190 and #295, found here by tests/fuzz/fuzz_config).
// It asks that of every character outside strings and comments, of every
// character of an unquoted value up to its terminator (quotes and '=' do not
// end one: `6"…"`), of the byte after a backslash in a string, and of the
// first character after a line-ending backslash in a """ string. So a
// non-ASCII byte is refused in all of those places before the parser sees
// the text. Only the last case is ever valid TOML, and it only matters for
// non-ASCII there.
// The lexer of refuse_unsafe_non_ascii: just enough of TOML to know, for
// every byte, whether toml++ would classify it as whitespace or not.
struct NonAsciiScan {
  enum class Lex { Between, Bare, Comment, Basic, Literal, MultiBasic, MultiLiteral };
  const char* text;
  size_t length;
  const char* source;
  Lex lex = Lex::Between;
  bool in_value = false;      // after '=' on this line (a key otherwise)
  unsigned char last = '\n';  // the last non-blank byte outside strings and comments
  unsigned line = 1;
  size_t line_start = 0;

  bool at(size_t i, char c) const { return i < length && text[i] == c; }
  static bool blank(unsigned char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }
  Status refuse(const char* what, size_t i) const {
    return Status::error("%s: line %u, column %u: %s", source, line, (unsigned)(i - line_start + 1), what);
  }

  // Escapes are ASCII, and the parser classifies the byte after a backslash
  // (after any spaces) before it knows whether the escape is valid.
  Status refuse_after_backslash(size_t backslash) const {
    size_t j = backslash + 1;
    while (j < length && (text[j] == ' ' || text[j] == '\t')) ++j;
    if (j < length && (unsigned char)text[j] >= 0x80) return refuse("non-ASCII character after a backslash", j);
    return Status::ok();
  }

  // Outside strings and comments (Bare: inside an unquoted key or value).
  void between(size_t& i, unsigned char c) {
    if (lex == Lex::Bare) {
      // A key ends at '=', '.' and blanks; a value only at a terminator.
      if (blank(c) || c == ']' || c == '}' || c == ',' || c == '#' || (!in_value && (c == '=' || c == '.'))) {
        lex = Lex::Between;
      } else {
        last = c;
        return;
      }
    }
    if (c == '\n') in_value = false;
    if (blank(c)) return;
    if (c == '#') {
      lex = Lex::Comment;
    } else if ((c == '"' || c == '\'') && (!in_value || std::strchr("=[,{", (char)last) != nullptr)) {
      const bool multi = at(i + 1, (char)c) && at(i + 2, (char)c);
      lex = c == '"' ? (multi ? Lex::MultiBasic : Lex::Basic) : (multi ? Lex::MultiLiteral : Lex::Literal);
      if (multi) i += 2;
      last = '"';
    } else if (c == '=' || c == '[' || c == ']' || c == '{' || c == '}' || c == ',' || c == '.') {
      if (c == '=') in_value = true;
      last = c;
    } else {
      lex = Lex::Bare;  // also a quote where no string can start
      last = c;
    }
  }

  // A single-line string or a comment ends at its quote or the newline.
  Status single_line(size_t& i, unsigned char c) {
    if (lex == Lex::Comment) {
      if (c == '\n') {
        lex = Lex::Between;
        in_value = false;
        last = '\n';
      }
      return Status::ok();
    }
    if (lex == Lex::Basic && c == '\\') MAORL_TRY(refuse_after_backslash(i));
    if (lex == Lex::Basic && c == '\\' && !at(i + 1, '\n')) {
      ++i;  // an escaped character, possibly a quote
    } else if (c == (lex == Lex::Basic ? '"' : '\'') || c == '\n') {
      lex = Lex::Between;
      if (c == '\n') in_value = false;
    }
    return Status::ok();
  }

  // A backslash in a multi-line basic string: an escape, or a line-ending
  // backslash after which the parser skips the blanks and classifies the
  // first other byte.
  Status multi_basic_backslash(size_t& i) {
    MAORL_TRY(refuse_after_backslash(i));
    size_t j = i + 1;
    while (j < length && (text[j] == ' ' || text[j] == '\t')) ++j;
    if (at(j, '\r')) ++j;
    if (!at(j, '\n')) {
      ++i;  // an escaped character
      return Status::ok();
    }
    while (j < length && blank((unsigned char)text[j])) {
      if (text[j] == '\n') {
        ++line;
        line_start = j + 1;
      }
      ++j;
    }
    if (j < length && (unsigned char)text[j] >= 0x80) {
      return refuse("non-ASCII character right after a line-ending backslash", j);
    }
    i = j - 1;
    return Status::ok();
  }

  // A multi-line string ends at three of its quotes; up to two more quotes
  // belong to the string (TOML 1.0).
  Status multi_line(size_t& i, unsigned char c) {
    const char quote = lex == Lex::MultiBasic ? '"' : '\'';
    if (lex == Lex::MultiBasic && c == '\\') return multi_basic_backslash(i);
    if (c == (unsigned char)quote && at(i + 1, quote) && at(i + 2, quote)) {
      i += 2;
      for (int extra = 0; extra < 2 && at(i + 1, quote); ++extra) ++i;
      lex = Lex::Between;
    }
    return Status::ok();
  }

  Status run() {
    for (size_t i = 0; i < length; ++i) {
      const unsigned char c = (unsigned char)text[i];
      if ((lex == Lex::Between || lex == Lex::Bare) && c >= 0x80) {
        return refuse("non-ASCII character outside a string or comment", i);
      }
      if (c == '\n') {
        ++line;
        line_start = i + 1;
      }
      switch (lex) {
        case Lex::Between:
        case Lex::Bare: between(i, c); break;
        case Lex::Comment:
        case Lex::Basic:
        case Lex::Literal: MAORL_TRY(single_line(i, c)); break;
        case Lex::MultiBasic:
        case Lex::MultiLiteral: MAORL_TRY(multi_line(i, c)); break;
      }
    }
    return Status::ok();
  }
};

Status refuse_unsafe_non_ascii(const char* text, size_t length, const char* source) {
  NonAsciiScan scan{text, length, source};
  return scan.run();
}

// Appends printf-formatted text to a fixed buffer, remembering overflow.
struct TextSink {
  char* out;
  size_t capacity;
  size_t used;
  [[gnu::format(printf, 2, 3)]] void append(const char* fmt, ...) {
    if (used >= capacity) return;
    va_list args;
    va_start(args, fmt);
    const int n = std::vsnprintf(out + used, capacity - used, fmt, args);
    va_end(args);
    used += (n < 0) ? capacity : (size_t)n;
  }
};

}  // namespace

Status config_apply_toml(const char* text, size_t length, const char* source_name, const ConfigBinding* bindings,
                         int binding_count) {
  MAORL_TRY(refuse_invalid_utf8(text, length, source_name));
  MAORL_TRY(refuse_unsafe_non_ascii(text, length, source_name));
  toml::parse_result result = toml::parse(std::string_view(text, length), std::string_view(source_name));
  if (!result) {
    const toml::parse_error& error = result.error();
    char where[512];
    format_where(where, sizeof(where), source_name, error.source());
    std::string_view description = error.description();
    return Status::error("%sinvalid TOML: %.*s", where, (int)description.size(), description.data());
  }
  const toml::table& root = result.table();
  for (auto&& [table_key, table_node] : root) {
    char where[512];
    format_where(where, sizeof(where), source_name, table_node.source());
    const std::string table_name(table_key.str());
    if (!table_node.is_table()) {
      return Status::error("%s'%s' must be a table like [%s]; every setting lives in a table", where, table_name.c_str(),
                           table_name.c_str());
    }
    if (!table_known(bindings, binding_count, table_name.c_str())) {
      return Status::error("%sunknown table [%s]", where, table_name.c_str());
    }
    for (auto&& [key, node] : *table_node.as_table()) {
      format_where(where, sizeof(where), source_name, node.source());
      const std::string key_name(key.str());
      const ConfigBinding* b = find_binding(bindings, binding_count, table_name.c_str(), key_name.c_str());
      if (b == nullptr) return Status::error("%sunknown key %s.%s", where, table_name.c_str(), key_name.c_str());
      MAORL_TRY(apply_node(*b, node, where));
    }
  }
  return Status::ok();
}

Status config_apply_file(const char* path, const ConfigBinding* bindings, int binding_count) {
  FILE* file = std::fopen(path, "rb");
  if (file == nullptr) return Status::error("cannot open configuration file '%s': %s", path, std::strerror(errno));
  std::string text;
  char chunk[4096];
  size_t n = 0;
  while ((n = std::fread(chunk, 1, sizeof(chunk), file)) > 0) {
    text.append(chunk, n);
    if (text.size() > (1u << 20)) {
      std::fclose(file);
      return Status::error("configuration file '%s' is larger than 1 MiB", path);
    }
  }
  const bool failed = std::ferror(file) != 0;
  std::fclose(file);
  if (failed) return Status::error("cannot read configuration file '%s'", path);
  return config_apply_toml(text.data(), text.size(), path, bindings, binding_count);
}

Status config_set_from_string(const ConfigBinding* bindings, int binding_count, const char* table, const char* key,
                              const char* value) {
  const ConfigBinding* b = find_binding(bindings, binding_count, table, key);
  if (b == nullptr) return Status::error("unknown setting %s.%s", table, key);
  const char* where = "";
  switch (b->type) {
    case ConfigType::Int32:
    case ConfigType::Int64: {
      errno = 0;
      char* end = nullptr;
      const long long v = std::strtoll(value, &end, 10);
      if (errno != 0 || end == value || *end != '\0') return Status::error("%s.%s expects an integer, got '%s'", table, key, value);
      return set_number(*b, (double)v, true, where);
    }
    case ConfigType::Double:
    case ConfigType::Float: {
      errno = 0;
      char* end = nullptr;
      const double v = std::strtod(value, &end);
      if (end == value || *end != '\0') return Status::error("%s.%s expects a number, got '%s'", table, key, value);
      // strtod reports ERANGE for an underflow too (a subnormal such as
      // 4.9e-324, or 1e-400 -> 0): that is the nearest double and is taken
      // like the TOML reader takes it (found by the config fuzzer). An
      // overflow is out of every range.
      if (errno == ERANGE && std::fabs(v) > 1.0) {
        return Status::error("%s.%s = %s is out of range [%.17g, %.17g]", table, key, value, b->min_value, b->max_value);
      }
      return set_number(*b, v, false, where);
    }
    case ConfigType::Bool:
      if (std::strcmp(value, "true") == 0) {
        *static_cast<bool*>(b->target) = true;
      } else if (std::strcmp(value, "false") == 0) {
        *static_cast<bool*>(b->target) = false;
      } else {
        return Status::error("%s.%s expects true or false, got '%s'", table, key, value);
      }
      return Status::ok();
    case ConfigType::String:
    case ConfigType::Choice: return set_string(*b, value, where);
  }
  return Status::error("internal: unknown config type");
}

int64_t config_write_toml(const ConfigBinding* bindings, int binding_count, char* out, size_t capacity) {
  TextSink sink{out, capacity, 0};
  auto& used = sink.used;

  // Tables appear in the order of their first binding; keys in binding order.
  int tables_written = 0;
  for (int first = 0; first < binding_count; ++first) {
    bool seen_before = false;
    for (int j = 0; j < first; ++j) seen_before = seen_before || std::strcmp(bindings[j].table, bindings[first].table) == 0;
    if (seen_before) continue;
    sink.append("%s[%s]\n", tables_written == 0 ? "" : "\n", bindings[first].table);
    ++tables_written;
  for (int i = first; i < binding_count; ++i) {
    const ConfigBinding& b = bindings[i];
    if (std::strcmp(b.table, bindings[first].table) != 0) continue;
    switch (b.type) {
      case ConfigType::Int32: sink.append("%s = %d\n", b.key, *static_cast<const int32_t*>(b.target)); break;
      case ConfigType::Int64: sink.append("%s = %lld\n", b.key, (long long)*static_cast<const int64_t*>(b.target)); break;
      case ConfigType::Double: {
        // %.17g round-trips a double; a trailing ".0" keeps TOML's type a float.
        char number[64];
        std::snprintf(number, sizeof(number), "%.17g", *static_cast<const double*>(b.target));
        const bool integral = std::strpbrk(number, ".eEn") == nullptr;
        sink.append("%s = %s%s\n", b.key, number, integral ? ".0" : "");
        break;
      }
      case ConfigType::Float: {
        char number[64];
        std::snprintf(number, sizeof(number), "%.9g", (double)*static_cast<const float*>(b.target));
        const bool integral = std::strpbrk(number, ".eEn") == nullptr;
        sink.append("%s = %s%s\n", b.key, number, integral ? ".0" : "");
        break;
      }
      case ConfigType::Bool: sink.append("%s = %s\n", b.key, *static_cast<const bool*>(b.target) ? "true" : "false"); break;
      case ConfigType::String:
      case ConfigType::Choice: {
        sink.append("%s = \"", b.key);
        for (const char* c = static_cast<const char*>(b.target); *c != '\0'; ++c) {
          const unsigned char u = (unsigned char)*c;
          if (*c == '"' || *c == '\\') {
            sink.append("\\%c", *c);
          } else if ((u < 0x20 && u != '\t') || u == 0x7f) {
            // A TOML basic string cannot hold control characters; escaped,
            // the value reads back unchanged (found by tests/fuzz/fuzz_config).
            sink.append("\\u%04X", (unsigned)u);
          } else {
            sink.append("%c", *c);
          }
        }
        sink.append("\"\n");
        break;
      }
    }
  }
  }
  if (used >= capacity) return -1;
  return (int64_t)used;
}

uint64_t config_hash(const ConfigBinding* bindings, int binding_count) {
  char text[1 << 16];
  const int64_t n = config_write_toml(bindings, binding_count, text, sizeof(text));
  MAORL_ASSERT(n >= 0);
  return hash_bytes(text, (size_t)n);
}

}  // namespace maorl
