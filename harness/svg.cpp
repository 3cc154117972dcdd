#include "harness/svg.h"

#include <algorithm>
#include <cerrno>
#include <cstdarg>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <unistd.h>

namespace maorl {
namespace {

constexpr int kCellPixels = 28;
constexpr int kMarginPixels = 16;
constexpr int kTitlePixels = 28;
constexpr int kLegendPixels = 96;
constexpr int kLegendBarPixels = 240;
constexpr const char* kNoValueColour = "#9e9e9e";
constexpr const char* kMarkColour = "#e4572e";

struct Rgb {
  double r, g, b;
};

// Five stops of matplotlib's viridis, linearly interpolated: perceptually
// ordered and readable in grey scale.
Rgb viridis(double t) {
  static const Rgb kStops[5] = {{68, 1, 84}, {59, 82, 139}, {33, 145, 140}, {94, 201, 98}, {253, 231, 37}};
  if (!(t > 0.0)) t = 0.0;  // also maps NaN to the bottom
  if (t > 1.0) t = 1.0;
  const double scaled = t * 4.0;
  int i = (int)scaled;
  if (i > 3) i = 3;
  const double f = scaled - (double)i;
  return {kStops[i].r + f * (kStops[i + 1].r - kStops[i].r), kStops[i].g + f * (kStops[i + 1].g - kStops[i].g),
          kStops[i].b + f * (kStops[i + 1].b - kStops[i].b)};
}

void append(std::string& out, const char* fmt, ...) __attribute__((format(printf, 2, 3)));
void append(std::string& out, const char* fmt, ...) {
  char buffer[1024];
  va_list args;
  va_start(args, fmt);
  const int n = std::vsnprintf(buffer, sizeof(buffer), fmt, args);
  va_end(args);
  if (n > 0) out.append(buffer, (size_t)std::min(n, (int)sizeof(buffer) - 1));
}

// Text content must not contain raw markup characters.
void append_escaped(std::string& out, const char* text) {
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

void colour_hex(const Rgb& c, char out[8]) {
  std::snprintf(out, 8, "#%02x%02x%02x", (int)std::lround(c.r), (int)std::lround(c.g), (int)std::lround(c.b));
}

// Dark text on light cells, light text on dark ones (relative luminance).
const char* text_colour_on(const Rgb& c) {
  return 0.2126 * c.r + 0.7152 * c.g + 0.0722 * c.b > 140.0 ? "#000000" : "#ffffff";
}

Status write_text_atomic(const char* path, const std::string& text) {
  const std::string temp = std::string(path) + ".tmp";
  FILE* f = std::fopen(temp.c_str(), "wb");
  if (f == nullptr) return Status::error("cannot write '%s': %s", temp.c_str(), std::strerror(errno));
  const bool written = std::fwrite(text.data(), 1, text.size(), f) == text.size();
  const bool flushed = std::fflush(f) == 0;
  std::fclose(f);
  if (!written || !flushed) {
    ::unlink(temp.c_str());
    return Status::error("cannot write '%s' (disk full?)", path);
  }
  if (std::rename(temp.c_str(), path) != 0) {
    ::unlink(temp.c_str());
    return Status::error("cannot move '%s' into place: %s", path, std::strerror(errno));
  }
  return Status::ok();
}

}  // namespace

Status write_grid_heatmap_svg(const char* path, const GridHeatmap& map) {
  if (map.width < 1 || map.height < 1 || map.width > 1024 || map.height > 1024 || map.values == nullptr) {
    return Status::error("heatmap '%s': needs 1..1024 cells per side and values (got %d x %d)", path, map.width,
                         map.height);
  }
  if (!(map.value_max > map.value_min) || !std::isfinite(map.value_min) || !std::isfinite(map.value_max)) {
    return Status::error("heatmap '%s': the colour scale [%g, %g] must be finite and non-empty", path,
                         map.value_min, map.value_max);
  }
  const int grid_w = map.width * kCellPixels;
  const int grid_h = map.height * kCellPixels;
  const int total_w = std::max(grid_w, kLegendBarPixels + 200) + 2 * kMarginPixels;
  const int total_h = kTitlePixels + grid_h + kLegendPixels + 2 * kMarginPixels;
  const int grid_x = kMarginPixels;
  const int grid_y = kMarginPixels + kTitlePixels;

  std::string out;
  out.reserve((size_t)map.width * map.height * 160 + 4096);
  append(out,
         "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" viewBox=\"0 0 %d %d\" "
         "font-family=\"sans-serif\">\n",
         total_w, total_h, total_w, total_h);
  append(out, "<rect x=\"0\" y=\"0\" width=\"%d\" height=\"%d\" fill=\"#ffffff\"/>\n", total_w, total_h);
  append(out, "<text x=\"%d\" y=\"%d\" font-size=\"13\">", kMarginPixels, kMarginPixels + 16);
  append_escaped(out, map.title);
  out += "</text>\n";

  const double span = map.value_max - map.value_min;
  for (int32_t y = 0; y < map.height; ++y) {
    for (int32_t x = 0; x < map.width; ++x) {
      const int64_t i = (int64_t)y * map.width + x;
      const double value = map.values[i];
      const bool marked = map.cell_marks != nullptr && map.cell_marks[i] != 0;
      char fill[8];
      Rgb colour{158, 158, 158};
      if (marked) {
        std::snprintf(fill, sizeof(fill), "%s", kMarkColour);
        colour = {228, 87, 46};
      } else if (std::isnan(value)) {
        std::snprintf(fill, sizeof(fill), "%s", kNoValueColour);
      } else {
        colour = viridis((value - map.value_min) / span);
        colour_hex(colour, fill);
      }
      const int px = grid_x + x * kCellPixels;
      const int py = grid_y + y * kCellPixels;
      append(out, "<rect x=\"%d\" y=\"%d\" width=\"%d\" height=\"%d\" fill=\"%s\" stroke=\"#ffffff\" stroke-width=\"0.5\">",
             px, py, kCellPixels, kCellPixels, fill);
      // A tooltip with the exact value, for reading figures in a browser.
      if (std::isnan(value)) {
        append(out, "<title>(%d, %d)</title></rect>\n", x, y);
      } else {
        append(out, "<title>(%d, %d) %.4f</title></rect>\n", x, y, value);
      }
      const char* label = map.cell_labels != nullptr ? map.cell_labels[i] : nullptr;
      if (label != nullptr && label[0] != '\0') {
        append(out, "<text x=\"%d\" y=\"%d\" font-size=\"%d\" text-anchor=\"middle\" fill=\"%s\">", px + kCellPixels / 2,
               py + kCellPixels / 2 + 4, std::strlen(label) > 4 ? 8 : 11, text_colour_on(colour));
        append_escaped(out, label);
        out += "</text>\n";
      }
    }
  }

  // Legend: a colour bar with its end values, then the two special swatches.
  const int legend_y = grid_y + grid_h + 14;
  out += "<defs><linearGradient id=\"scale\" x1=\"0\" x2=\"1\" y1=\"0\" y2=\"0\">";
  for (int s = 0; s <= 8; ++s) {
    char hex[8];
    colour_hex(viridis(s / 8.0), hex);
    append(out, "<stop offset=\"%.3f\" stop-color=\"%s\"/>", s / 8.0, hex);
  }
  out += "</linearGradient></defs>\n";
  append(out, "<rect x=\"%d\" y=\"%d\" width=\"%d\" height=\"14\" fill=\"url(#scale)\" stroke=\"#000000\" stroke-width=\"0.5\"/>\n",
         grid_x, legend_y, kLegendBarPixels);
  append(out, "<text x=\"%d\" y=\"%d\" font-size=\"11\">%.3g</text>\n", grid_x, legend_y + 28, map.value_min);
  append(out, "<text x=\"%d\" y=\"%d\" font-size=\"11\" text-anchor=\"end\">%.3g</text>\n", grid_x + kLegendBarPixels,
         legend_y + 28, map.value_max);
  append(out, "<text x=\"%d\" y=\"%d\" font-size=\"11\">", grid_x + kLegendBarPixels + 10, legend_y + 11);
  append_escaped(out, map.value_legend);
  out += "</text>\n";
  const int swatch_y = legend_y + 40;
  append(out, "<rect x=\"%d\" y=\"%d\" width=\"14\" height=\"14\" fill=\"%s\"/>\n", grid_x, swatch_y, kNoValueColour);
  append(out, "<text x=\"%d\" y=\"%d\" font-size=\"11\">wall / no value</text>\n", grid_x + 20, swatch_y + 11);
  if (map.cell_marks != nullptr) {
    append(out, "<rect x=\"%d\" y=\"%d\" width=\"14\" height=\"14\" fill=\"%s\"/>\n", grid_x + 140, swatch_y, kMarkColour);
    append(out, "<text x=\"%d\" y=\"%d\" font-size=\"11\">", grid_x + 160, swatch_y + 11);
    append_escaped(out, map.mark_legend);
    out += "</text>\n";
  }
  if (map.footnote != nullptr && map.footnote[0] != '\0') {
    append(out, "<text x=\"%d\" y=\"%d\" font-size=\"11\">", grid_x, swatch_y + 34);
    append_escaped(out, map.footnote);
    out += "</text>\n";
  }
  out += "</svg>\n";
  return write_text_atomic(path, out);
}

Status write_grid_heatmap_svg(const char* path, const char* title, const double* values, int width, int height,
                              double vmin, double vmax, const char* const* cell_labels) {
  GridHeatmap map;
  map.title = title;
  map.width = width;
  map.height = height;
  map.values = values;
  map.value_min = vmin;
  map.value_max = vmax;
  map.cell_labels = cell_labels;
  return write_grid_heatmap_svg(path, map);
}

}  // namespace maorl
