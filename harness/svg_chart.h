// Line charts as SVG: one line per series with an optional shaded band
// (mean +- standard deviation over seeds, Figure 6.1 style). Output is a
// pure function of the inputs, so figures are reproducible byte for byte.
#pragma once

#include <string>
#include <vector>

#include "core/status.h"

namespace maorl {

struct ChartSeries {
  std::string name;
  std::vector<double> x;
  std::vector<double> y;
  std::vector<double> band;  // half-width of the shaded band at each x (empty: none)
};

struct LineChart {
  std::string title;
  std::string x_label;
  std::string y_label;
  std::vector<ChartSeries> series;
  bool log_y = false;
};

Status write_line_chart_svg(const char* path, const LineChart& chart);

}  // namespace maorl
