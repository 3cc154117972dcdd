#include "harness/io/json_io.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "harness/io/files.h"

#ifndef JSON_NOEXCEPTION
#error "harness/io/json_io.cpp must be compiled with JSON_NOEXCEPTION (see harness/CMakeLists.txt)"
#endif

namespace maorl {

std::string json_text(const Json& document) {
  return document.dump(2, ' ', false, nlohmann::detail::error_handler_t::replace) + "\n";
}

std::string json_line(const Json& document) {
  return document.dump(-1, ' ', false, nlohmann::detail::error_handler_t::replace);
}

namespace {

double reprint(double value, bool fixed, int precision) {
  if (!std::isfinite(value)) return value;
  char text[512];
  if (fixed) {
    std::snprintf(text, sizeof(text), "%.*f", precision, value);
  } else {
    std::snprintf(text, sizeof(text), "%.*g", precision, value);
  }
  return std::strtod(text, nullptr);
}

}  // namespace

double json_fixed(double value, int decimals) { return reprint(value, true, decimals); }

double json_general(double value, int digits) { return reprint(value, false, digits); }

bool json_parse_object(const std::string& text, Json* out, std::string* problem) {
  Json parsed = Json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (parsed.is_discarded()) {
    *problem = "is not valid JSON";
    return false;
  }
  if (!parsed.is_object()) {
    *problem = "is not a JSON object";
    return false;
  }
  *out = std::move(parsed);
  return true;
}

Status json_read_object_file(const std::string& path, Json* out) {
  std::string text;
  if (!read_text_file(path, &text)) return Status::error("cannot read '%s'", path.c_str());
  std::string problem;
  if (!json_parse_object(text, out, &problem)) return Status::error("'%s' %s", path.c_str(), problem.c_str());
  return Status::ok();
}

bool json_get_number(const Json& object, const char* key, double* out) {
  if (!object.is_object()) return false;
  const auto it = object.find(key);
  if (it == object.end() || !it->is_number()) return false;
  *out = it->get<double>();
  return true;
}

bool json_get_int(const Json& object, const char* key, int64_t* out) {
  if (!object.is_object()) return false;
  const auto it = object.find(key);
  if (it == object.end()) return false;
  if (it->is_number_integer()) {
    *out = it->get<int64_t>();
    return true;
  }
  // 3.0 is an integer written as a float by another writer; 3.5 is not.
  if (it->is_number_float()) {
    const double v = it->get<double>();
    if (!(std::fabs(v) < 9.0e15) || v != std::floor(v)) return false;
    *out = (int64_t)v;
    return true;
  }
  return false;
}

bool json_get_string(const Json& object, const char* key, std::string* out) {
  if (!object.is_object()) return false;
  const auto it = object.find(key);
  if (it == object.end() || !it->is_string()) return false;
  *out = it->get_ref<const std::string&>();
  return true;
}

}  // namespace maorl
