// Text and numbers in the SVG writers (svg.cpp, svg_chart.cpp,
// svg_interval.cpp): one escaper for markup characters and one fixed number
// format, so every figure writes them the same way (byte-identical output).
#pragma once

#include <cstdio>
#include <string>

namespace maorl {

// Appends `text` with the four markup characters escaped.
inline void svg_append_escaped(std::string& out, const char* text) {
  for (const char* p = text; p != nullptr && *p != '\0'; ++p) {
    switch (*p) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += *p;
    }
  }
}

inline std::string svg_escape(const std::string& text) {
  std::string out;
  svg_append_escaped(out, text.c_str());
  return out;
}

// Coordinates with one decimal.
inline std::string svg_number(double v) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.1f", v);
  return text;
}

}  // namespace maorl
