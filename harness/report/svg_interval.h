// Interval plots as SVG (issue 13): rliable's aggregate-metrics figure, one
// row per agent and one panel per score, each row a horizontal bar over the
// 95% interval with a black tick at the point estimate and the numbers
// printed beside it. The axes follow harness/report/plot_axis.h and the colours
// agent_style (harness/report/svg_chart.h), as every other figure. Output is a pure
// function of the inputs, so figures are reproducible byte for byte.
#pragma once

#include <string>
#include <vector>

#include "core/status.h"
#include "harness/report/plot_axis.h"

namespace maorl {

struct IntervalRow {
  double point = 0.0;  // NaN: no value (the row says so)
  double low = 0.0;
  double high = 0.0;
};

struct IntervalPanel {
  std::string title;    // the statistic, e.g. "IQM of the last-50 greedy return"
  std::string x_label;  // quantity and unit
  AxisKind x_kind = AxisKind::kLinear;
  int decimals = 2;              // of the printed numbers
  std::vector<IntervalRow> rows; // one per IntervalPlot::row_names entry
};

struct IntervalPlot {
  std::string title;
  std::vector<std::string> row_names;  // top to bottom
  std::vector<std::string> row_colours;
  std::vector<bool> row_dashed;        // drawn with a dashed outline (a rollout-MDP variant)
  std::vector<IntervalPanel> panels;   // left to right
  std::vector<std::string> notes;      // lines under the panels
};

// Writes the plot to `path` atomically (temporary file and rename). Refuses
// a panel whose row count differs from row_names'.
Status write_interval_plot_svg(const char* path, const IntervalPlot& plot);

}  // namespace maorl
