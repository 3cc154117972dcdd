// A tiny SVG writer for grid heatmaps: one square per cell coloured by its
// value on a fixed perceptual scale (viridis), optional short text per cell,
// optional "marked" cells drawn in a highlight colour (lava in the HALT and
// variance maps of report Figures 5.4 and 5.5), and a legend. Output is a
// pure function of the inputs (no clock, fixed number formatting), so
// figures are reproducible byte for byte.
#pragma once

#include <cstdint>

#include "core/status.h"

namespace maorl {

struct GridHeatmap {
  const char* title = "";
  int32_t width = 0;   // cells per row
  int32_t height = 0;  // rows; row y = 0 is drawn at the top
  // width * height values, row-major (index y * width + x); NaN = no value
  // (walls, cells nothing starts from), drawn grey.
  const double* values = nullptr;
  double value_min = 0.0;  // bottom of the colour scale (values below are clamped)
  double value_max = 1.0;  // top of the colour scale
  const char* value_legend = "value";  // what the colour means, e.g. "normalised variance"
  // Optional: width * height short UTF-8 strings drawn centred in each cell
  // (null array or null/empty entries draw nothing).
  const char* const* cell_labels = nullptr;
  // Optional: width * height flags; a non-zero cell is filled with the mark
  // colour instead of its value colour (its label is still drawn).
  const uint8_t* cell_marks = nullptr;
  const char* mark_legend = "marked";  // legend entry for the mark colour
  const char* footnote = "";           // one extra line under the legend (may be empty)
};

// Writes the heatmap to `path` atomically (temporary file and rename).
Status write_grid_heatmap_svg(const char* path, const GridHeatmap& map);

// The short form: values only, with optional labels and no marks.
Status write_grid_heatmap_svg(const char* path, const char* title, const double* values, int width, int height,
                              double vmin, double vmax, const char* const* cell_labels);

}  // namespace maorl
