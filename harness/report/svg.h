// A small SVG writer for grid maps (issue 18): one square per cell coloured
// by its value on a perceptual scale (viridis), the layout drawn the same way
// in every map (walls dark grey, lava orange-red, the goal a white cell with
// "G", the start outlined with "S"), optional short text per cell (the HALT
// map's arrows, the policy map's moves), optional outlined cells (the policy
// map's loops), and a colour bar with round ticks labelled with the quantity.
// Several maps can stand side by side in one figure (report Figures 4.3, 5.4
// and 5.5 pair two maps). Output is a pure function of the inputs (no clock,
// fixed number formatting), so figures are reproducible byte for byte.
#pragma once

#include <cstdint>

#include "core/status.h"
#include "env/layout.h"
#include "harness/report/plot_axis.h"

namespace maorl {

struct GridHeatmap {
  const char* title = "";
  int32_t width = 0;   // cells per row
  int32_t height = 0;  // rows; row y = 0 is drawn at the top
  // width * height values, row-major (index y * width + x); NaN = no value
  // (a floor cell nothing starts from), drawn light grey.
  const double* values = nullptr;
  // The colour scale: rounded out to 1-2-5 ticks (harness/report/plot_axis.h), so
  // the colour bar's ends are tick values; values outside are clamped.
  double value_min = 0.0;
  double value_max = 1.0;
  AxisKind value_kind = AxisKind::kLinear;
  const char* value_legend = "";  // the colour bar's label: quantity and unit (required)
  // Optional: the map's walls, lava, goal and start, drawn over the values
  // (a wall, lava or goal cell shows the layout, never a value colour).
  // Needs width == height == kGridSize.
  const Layout* layout = nullptr;
  // Optional: width * height short UTF-8 strings drawn centred in each cell
  // (null array or null/empty entries draw nothing).
  const char* const* cell_labels = nullptr;
  // Optional: width * height flags; a non-zero cell is outlined in the mark
  // colour (its value colour and label stay visible).
  const uint8_t* cell_marks = nullptr;
  const char* mark_legend = "marked";  // legend entry for the outline
  const char* footnote = "";           // one extra line under the colour bar (may be empty)
};

// Writes one map to `path` atomically (temporary file and rename); the map's
// title is the figure's title.
Status write_grid_heatmap_svg(const char* path, const GridHeatmap& map);

// Writes `count` maps side by side under one figure title, each with its
// own title and colour bar, and one shared legend of the layout symbols.
Status write_grid_heatmaps_svg(const char* path, const char* title, const GridHeatmap* maps, int count);

}  // namespace maorl
