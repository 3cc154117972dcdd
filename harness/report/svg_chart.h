// Line charts as SVG (issue 18): axes with 1-2-5 ticks (harness/report/plot_axis.h)
// and labels that name the quantity and its unit, one line per series with
// an optional light band (an interval over seeds: harness/report/cmd_figures.cpp
// draws the IQM's 95% bootstrap interval or the inter-quartile range), and
// the legend outside the plot so it never covers data. Output is a pure
// function of the inputs, so figures are reproducible byte for byte.
#pragma once

#include <string>
#include <vector>

#include "core/status.h"
#include "harness/report/plot_axis.h"

namespace maorl {

struct ChartSeries {
  std::string name;
  std::vector<double> x;
  std::vector<double> y;  // NaN: no value (the line breaks there)
  // The band's lower and upper edge at each x (both empty: no band).
  std::vector<double> band_low;
  std::vector<double> band_high;
  std::string colour = "#000000";
  bool dashed = false;
};

struct LineChart {
  std::string title;
  std::string x_label;  // quantity and unit, e.g. "training episode"
  std::string y_label;
  AxisKind x_kind = AxisKind::kLinear;
  AxisKind y_kind = AxisKind::kLinear;
  std::vector<ChartSeries> series;
  // Lines of text under the legend: what the line and the band are.
  std::vector<std::string> notes;
};

Status write_line_chart_svg(const char* path, const LineChart& chart);

// The colour-blind-safe colour (Okabe and Ito) and line style of an agent,
// the same in every figure: online blue, offline vermillion, gradalign
// green, nsa purple, mborl orange; a rollout-MDP variant ("gradalign-true",
// "nsa-learned") keeps its family's colour and is dashed. Other names get
// black.
void agent_style(const std::string& agent, std::string* colour, bool* dashed);

}  // namespace maorl
