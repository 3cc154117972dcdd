#include "harness/report/svg.h"

#include "harness/report/svg_text.h"

#include "harness/io/files.h"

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
constexpr int kTitlePixels = 30;       // the figure title
constexpr int kPanelTitlePixels = 20;  // a panel's title in a multi-map figure
constexpr int kPanelGapPixels = 28;
constexpr int kColourBarPixels = 14;
// The layout's colours, the same in every map (the HALT map of report
// Figures 5.4/5.5 set the convention: lava stands out in orange-red).
constexpr const char* kNoValueColour = "#d4d4d4";
constexpr const char* kWallColour = "#3a3a3a";
constexpr const char* kLavaColour = "#e4572e";
constexpr const char* kGoalColour = "#ffffff";
constexpr const char* kMarkColour = "#ff2e97";  // not in viridis, so an outline reads on any value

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

void colour_hex(const Rgb& c, char out[8]) {
  std::snprintf(out, 8, "#%02x%02x%02x", (int)std::lround(c.r), (int)std::lround(c.g), (int)std::lround(c.b));
}

// Dark text on light cells, light text on dark ones (relative luminance).
const char* text_colour_on(const Rgb& c) {
  return 0.2126 * c.r + 0.7152 * c.g + 0.0722 * c.b > 140.0 ? "#000000" : "#ffffff";
}

// Code points, not bytes: the arrows are three bytes each.
size_t utf8_length(const char* text) {
  size_t n = 0;
  for (const char* p = text; *p != '\0'; ++p) n += ((unsigned char)*p & 0xC0) != 0x80 ? 1 : 0;
  return n;
}

Status check_map(const char* path, const GridHeatmap& map) {
  if (map.width < 1 || map.height < 1 || map.width > 1024 || map.height > 1024 || map.values == nullptr) {
    return Status::error("heatmap '%s': needs 1..1024 cells per side and values (got %d x %d)", path, map.width,
                         map.height);
  }
  if (!(map.value_max > map.value_min) || !std::isfinite(map.value_min) || !std::isfinite(map.value_max)) {
    return Status::error("heatmap '%s': the colour scale [%g, %g] must be finite and non-empty", path,
                         map.value_min, map.value_max);
  }
  if (map.value_legend == nullptr || map.value_legend[0] == '\0') {
    return Status::error("heatmap '%s': the colour bar needs a label naming the quantity", path);
  }
  if (map.layout != nullptr && (map.width != kGridSize || map.height != kGridSize)) {
    return Status::error("heatmap '%s': a layout needs a %d x %d map (got %d x %d)", path, kGridSize, kGridSize, map.width,
                         map.height);
  }
  return Status::ok();
}

int panel_width(const GridHeatmap& map) { return std::max(map.width * kCellPixels, 320); }

// Pixels under the grid: the colour bar, its tick labels, its label and the
// footnote.
int below_grid_pixels(const GridHeatmap& map) {
  int footnote_lines = 0;
  if (map.footnote != nullptr && map.footnote[0] != '\0') {
    footnote_lines = 1;
    for (const char* p = map.footnote; *p != '\0'; ++p) footnote_lines += *p == '\n' ? 1 : 0;
  }
  return 12 + kColourBarPixels + 16 + 18 + 15 * footnote_lines + 6;
}

// A cell's fill: the layout's colour for walls, lava and the goal, grey
// for a floor cell without a value, else viridis on the scale. `colour` is
// what a label on the cell must read against.
void cell_fill(Cell cell, double value, const Axis& scale, char fill[8], Rgb* colour) {
  const double span = scale.high - scale.low;
  *colour = Rgb{212, 212, 212};
  if (cell == Cell::Wall) {
    std::snprintf(fill, 8, "%s", kWallColour);
    *colour = {58, 58, 58};
  } else if (cell == Cell::Lava) {
    std::snprintf(fill, 8, "%s", kLavaColour);
    *colour = {228, 87, 46};
  } else if (cell == Cell::Goal) {
    std::snprintf(fill, 8, "%s", kGoalColour);
    *colour = {255, 255, 255};
  } else if (std::isnan(value)) {
    std::snprintf(fill, 8, "%s", kNoValueColour);
  } else {
    *colour = viridis((value - scale.low) / span);
    colour_hex(*colour, fill);
  }
}

// Cell (x, y): its square with a tooltip, the goal's outline and "G", and
// its label.
void render_cell(std::string& out, const GridHeatmap& map, int32_t x, int32_t y, int gx, int gy, const Axis& scale) {
  const int64_t i = (int64_t)y * map.width + x;
  const double value = map.values[i];
  const Cell cell = map.layout != nullptr ? map.layout->at(x, y) : Cell::Floor;
  char fill[8];
  Rgb colour;
  cell_fill(cell, value, scale, fill, &colour);
  const int px = gx + x * kCellPixels;
  const int py = gy + y * kCellPixels;
  append(out, "<rect x=\"%d\" y=\"%d\" width=\"%d\" height=\"%d\" fill=\"%s\" stroke=\"#ffffff\" stroke-width=\"0.5\">",
         px, py, kCellPixels, kCellPixels, fill);
  // A tooltip with the exact value, for reading figures in a browser.
  if (std::isnan(value)) {
    append(out, "<title>(%d, %d)</title></rect>\n", x, y);
  } else {
    append(out, "<title>(%d, %d) %.6g</title></rect>\n", x, y, value);
  }
  if (cell == Cell::Goal) {
    append(out,
           "<rect class=\"goal\" x=\"%d\" y=\"%d\" width=\"%d\" height=\"%d\" fill=\"none\" stroke=\"#000000\" "
           "stroke-width=\"2\"/>\n<text x=\"%d\" y=\"%d\" font-size=\"15\" font-weight=\"bold\" text-anchor=\"middle\">G</text>\n",
           px + 2, py + 2, kCellPixels - 4, kCellPixels - 4, px + kCellPixels / 2, py + kCellPixels / 2 + 5);
  }
  const char* label = map.cell_labels != nullptr ? map.cell_labels[i] : nullptr;
  if (label != nullptr && label[0] != '\0') {
    const size_t n = utf8_length(label);
    append(out, "<text x=\"%d\" y=\"%d\" font-size=\"%d\" text-anchor=\"middle\" fill=\"%s\">", px + kCellPixels / 2,
           py + kCellPixels / 2 + 4, n > 2 ? 8 : 11, text_colour_on(colour));
    svg_append_escaped(out, label);
    out += "</text>\n";
  }
}

// Outlines over the cells, so that a neighbour's square does not cover
// them: the marked cells, and the start.
void render_outlines(std::string& out, const GridHeatmap& map, int gx, int gy) {
  if (map.cell_marks != nullptr) {
    for (int32_t i = 0; i < map.width * map.height; ++i) {
      if (map.cell_marks[i] == 0) continue;
      append(out,
             "<rect class=\"mark\" x=\"%d\" y=\"%d\" width=\"%d\" height=\"%d\" fill=\"none\" stroke=\"%s\" stroke-width=\"2.5\"/>\n",
             gx + (i % map.width) * kCellPixels + 2, gy + (i / map.width) * kCellPixels + 2, kCellPixels - 4,
             kCellPixels - 4, kMarkColour);
    }
  }
  if (map.layout != nullptr) {
    // The start: a black-and-white double outline and a haloed "S" in the
    // corner, readable on every value colour and beside a cell label.
    const int px = gx + map.layout->start_x * kCellPixels;
    const int py = gy + map.layout->start_y * kCellPixels;
    append(out,
           "<g class=\"start\"><rect x=\"%d\" y=\"%d\" width=\"%d\" height=\"%d\" fill=\"none\" stroke=\"#ffffff\" stroke-width=\"4\"/>"
           "<rect x=\"%d\" y=\"%d\" width=\"%d\" height=\"%d\" fill=\"none\" stroke=\"#000000\" stroke-width=\"1.5\"/>"
           "<text x=\"%d\" y=\"%d\" font-size=\"10\" font-weight=\"bold\" stroke=\"#ffffff\" stroke-width=\"2.5\" "
           "paint-order=\"stroke\">S</text></g>\n",
           px + 1, py + 1, kCellPixels - 2, kCellPixels - 2, px + 1, py + 1, kCellPixels - 2, kCellPixels - 2, px + 4,
           py + 11);
  }
}

// The colour bar under the grid: its ends are the first and last tick, its
// label the quantity; then the footnote, one <text> per line ('\n'
// separates them), since SVG text does not wrap.
void render_colour_bar(std::string& out, const GridHeatmap& map, int gx, int gy, const Axis& scale) {
  const double span = scale.high - scale.low;
  const int bar_w = std::min(map.width * kCellPixels, 360);
  const int bar_y = gy + map.height * kCellPixels + 12;
  append(out, "<rect x=\"%d\" y=\"%d\" width=\"%d\" height=\"%d\" fill=\"url(#viridis)\" stroke=\"#000000\" stroke-width=\"0.5\"/>\n",
         gx, bar_y, bar_w, kColourBarPixels);
  for (double t : scale.ticks) {
    const double tx = gx + (t - scale.low) / span * bar_w;
    append(out, "<line x1=\"%.1f\" x2=\"%.1f\" y1=\"%d\" y2=\"%d\" stroke=\"#000000\" stroke-width=\"0.8\"/>\n", tx, tx,
           bar_y + kColourBarPixels, bar_y + kColourBarPixels + 4);
    append(out, "<text x=\"%.1f\" y=\"%d\" font-size=\"11\" text-anchor=\"middle\">%s</text>\n", tx,
           bar_y + kColourBarPixels + 15, tick_label(scale, t).c_str());
  }
  append(out, "<text x=\"%d\" y=\"%d\" font-size=\"12\" text-anchor=\"middle\">", gx + bar_w / 2,
         bar_y + kColourBarPixels + 32);
  svg_append_escaped(out, map.value_legend);
  out += "</text>\n";
  if (map.footnote == nullptr || map.footnote[0] == '\0') return;
  int line_y = bar_y + kColourBarPixels + 48;
  std::string line;
  for (const char* p = map.footnote;; ++p) {
    if (*p != '\n' && *p != '\0') {
      line.push_back(*p);
      continue;
    }
    append(out, "<text x=\"%d\" y=\"%d\" font-size=\"11\" fill=\"#333333\">", gx, line_y);
    svg_append_escaped(out, line.c_str());
    out += "</text>\n";
    line.clear();
    line_y += 15;
    if (*p == '\0') break;
  }
}

// One map with its colour bar, its grid's top-left corner at (gx, gy).
void render_panel(std::string& out, const GridHeatmap& map, int gx, int gy) {
  const Axis scale = nice_axis(map.value_min, map.value_max, 5, map.value_kind);
  for (int32_t y = 0; y < map.height; ++y) {
    for (int32_t x = 0; x < map.width; ++x) render_cell(out, map, x, y, gx, gy, scale);
  }
  render_outlines(out, map, gx, gy);
  render_colour_bar(out, map, gx, gy, scale);
}

// The figure's size and which symbols its legend needs, over all its maps.
struct FigureExtent {
  int grid_h = 0, below = 0, total_w = kMarginPixels;
  bool any_layout = false, any_marks = false, any_no_value = false;
  const char* mark_legend = "marked";
};

Status measure_maps(const char* path, const GridHeatmap* maps, int count, FigureExtent* e) {
  for (int k = 0; k < count; ++k) {
    MAORL_TRY(check_map(path, maps[k]));
    e->grid_h = std::max(e->grid_h, maps[k].height * kCellPixels);
    e->below = std::max(e->below, below_grid_pixels(maps[k]));
    e->total_w += panel_width(maps[k]) + (k + 1 < count ? kPanelGapPixels : 0);
    e->any_layout = e->any_layout || maps[k].layout != nullptr;
    if (maps[k].cell_marks != nullptr) {
      e->any_marks = true;
      e->mark_legend = maps[k].mark_legend;
    }
    for (int32_t i = 0; i < maps[k].width * maps[k].height; ++i) {
      const bool blocked = maps[k].layout != nullptr && maps[k].layout->cells[i] != Cell::Floor;
      e->any_no_value = e->any_no_value || (!blocked && std::isnan(maps[k].values[i]));
    }
  }
  e->total_w += kMarginPixels;
  return Status::ok();
}

// The <svg> element, the white background, the viridis gradient the colour
// bars use, and the title.
void append_figure_header(std::string& out, int total_w, int total_h, const char* title) {
  append(out,
         "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%d\" height=\"%d\" viewBox=\"0 0 %d %d\" "
         "font-family=\"sans-serif\">\n",
         total_w, total_h, total_w, total_h);
  append(out, "<rect x=\"0\" y=\"0\" width=\"%d\" height=\"%d\" fill=\"#ffffff\"/>\n", total_w, total_h);
  out += "<defs><linearGradient id=\"viridis\" x1=\"0\" x2=\"1\" y1=\"0\" y2=\"0\">";
  for (int s = 0; s <= 8; ++s) {
    char hex[8];
    colour_hex(viridis(s / 8.0), hex);
    append(out, "<stop offset=\"%.3f\" stop-color=\"%s\"/>", s / 8.0, hex);
  }
  out += "</linearGradient></defs>\n";
  append(out, "<text x=\"%d\" y=\"%d\" font-size=\"14\">", kMarginPixels, kMarginPixels + 16);
  svg_append_escaped(out, title);
  out += "</text>\n";
}

// One legend of the symbols the maps use, in a row at height ly.
void append_symbol_legend(std::string& out, const FigureExtent& e, int ly) {
  int lx = kMarginPixels;
  auto swatch = [&](const char* fill, const char* stroke, double stroke_width, const char* text, const char* glyph) {
    append(out, "<rect x=\"%d\" y=\"%d\" width=\"14\" height=\"14\" fill=\"%s\" stroke=\"%s\" stroke-width=\"%.1f\"/>\n", lx,
           ly, fill, stroke, stroke_width);
    if (glyph != nullptr) {
      append(out, "<text x=\"%d\" y=\"%d\" font-size=\"10\" font-weight=\"bold\" text-anchor=\"middle\">%s</text>\n", lx + 7,
             ly + 11, glyph);
    }
    append(out, "<text x=\"%d\" y=\"%d\" font-size=\"11\">", lx + 19, ly + 11);
    svg_append_escaped(out, text);
    out += "</text>\n";
    lx += 19 + 7 * (int)std::strlen(text) + 18;
  };
  if (e.any_layout) {
    swatch(kWallColour, kWallColour, 0.5, "wall", nullptr);
    swatch(kLavaColour, kLavaColour, 0.5, "lava", nullptr);
    swatch(kGoalColour, "#000000", 1.5, "goal", "G");
    swatch("#ffffff", "#000000", 1.5, "start", "S");
  }
  if (e.any_no_value) swatch(kNoValueColour, kNoValueColour, 0.5, "floor, no value", nullptr);
  if (e.any_marks) swatch("none", kMarkColour, 2.5, e.mark_legend, nullptr);
}

Status write_maps(const char* path, const char* title, const GridHeatmap* maps, int count, bool panel_titles) {
  if (count < 1 || count > 4) return Status::error("figure '%s': 1 to 4 maps side by side (got %d)", path, count);
  FigureExtent e;
  MAORL_TRY(measure_maps(path, maps, count, &e));
  const int legend_pixels = 26;
  const int top = kMarginPixels + kTitlePixels + (panel_titles ? kPanelTitlePixels : 0);
  const int total_h = top + e.grid_h + e.below + legend_pixels + kMarginPixels;
  std::string out;
  out.reserve((size_t)count * 441 * 170 + 8192);
  append_figure_header(out, e.total_w, total_h, title);
  int gx = kMarginPixels;
  for (int k = 0; k < count; ++k) {
    if (panel_titles) {
      append(out, "<text x=\"%d\" y=\"%d\" font-size=\"12\">", gx, top - 6);
      svg_append_escaped(out, maps[k].title);
      out += "</text>\n";
    }
    render_panel(out, maps[k], gx, top);
    gx += panel_width(maps[k]) + kPanelGapPixels;
  }
  append_symbol_legend(out, e, top + e.grid_h + e.below + 4);
  out += "</svg>\n";
  return write_file_atomic(path, out);
}

}  // namespace

Status write_grid_heatmap_svg(const char* path, const GridHeatmap& map) { return write_maps(path, map.title, &map, 1, false); }

Status write_grid_heatmaps_svg(const char* path, const char* title, const GridHeatmap* maps, int count) {
  return write_maps(path, title, maps, count, true);
}

}  // namespace maorl
