// JSON for the harness files (summary.json, halt_metrics.json, the profile
// trace): written and read through nlohmann-json, never by printf templates
// or substring search, so any string (a map path with quotes, backslashes,
// control characters or non-ASCII letters) is escaped and read back whole.
//
// nlohmann-json is used without exceptions (JSON_NOEXCEPTION, a public
// compile definition of maorl_harness): a throw there would abort. So the
// helpers below only ever call what cannot throw: parse with
// allow_exceptions = false and check is_discarded(), find() instead of
// operator[]/at() on read values, get<> only after a type check, and dump()
// with error_handler_t::replace (invalid UTF-8 becomes U+FFFD instead of
// throwing). Code outside this file builds documents with ordered_json's
// operator[] on objects it owns (which cannot throw) and writes them with
// json_text(). The engine core (core/, alloc/, env/, models/, align/) never
// includes this header.
#pragma once

#include <cstdint>
#include <string>

#include <nlohmann/json.hpp>

#include "core/status.h"

namespace maorl {

using Json = nlohmann::ordered_json;

// The text of a document: two-space indentation, one key per line at the
// top level, a final newline, invalid UTF-8 replaced by U+FFFD.
std::string json_text(const Json& document);

// The same on one line (no indentation, no newline).
std::string json_line(const Json& document);

// A double as the printf format "%.<decimals>f" / "%.<digits>g" would print
// it, read back: the files keep the precision they had when they were
// printf templates, and dump() writes the shortest text that reads back to
// exactly this double, so a reader gets the value the old format gave it.
// Non-finite values are returned unchanged (dump() writes them as null).
double json_fixed(double value, int decimals);
double json_general(double value, int digits);

// Parses `text` as a JSON object. On failure returns false and sets
// *problem to a short reason (not valid JSON, not an object).
bool json_parse_object(const std::string& text, Json* out, std::string* problem);

// Reads and parses a JSON object file; the error names the file.
Status json_read_object_file(const std::string& path, Json* out);

// Members of an object; false when absent or of another type (a number for
// json_get_number, an integer-valued number for json_get_int, a string for
// json_get_string). Never throw.
bool json_get_number(const Json& object, const char* key, double* out);
bool json_get_int(const Json& object, const char* key, int64_t* out);
bool json_get_string(const Json& object, const char* key, std::string* out);

}  // namespace maorl
