#include "harness/report/svg_interval.h"

#include "harness/report/svg_text.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "harness/io/files.h"

namespace maorl {
namespace {

// A printed estimate as table.md and the tick labels print it, never "-0.00".
std::string value_text(double v, int decimals) {
  char text[48];
  std::snprintf(text, sizeof(text), "%.*f", decimals, v);
  std::string s = text;
  bool zero = true;
  for (char c : s) zero = zero && (c == '-' || c == '0' || c == '.');
  return zero && s[0] == '-' ? s.substr(1) : s;
}

// Every panel has one row per row name, colour and dash flag.
Status check_interval_plot(const char* path, const IntervalPlot& plot) {
  const size_t rows = plot.row_names.size();
  if (plot.row_colours.size() != rows || plot.row_dashed.size() != rows) {
    return Status::error("interval plot '%s': %zu rows but %zu colours and %zu dash flags", path, rows, plot.row_colours.size(),
                         plot.row_dashed.size());
  }
  for (const IntervalPanel& p : plot.panels) {
    if (p.rows.size() != rows) {
      return Status::error("interval plot '%s': panel '%s' has %zu rows, the plot %zu", path, p.title.c_str(), p.rows.size(), rows);
    }
  }
  return Status::ok();
}

// The layout: a label column, then the panels side by side.
struct IntervalGeometry {
  double label_w = 190, panel_w = 300, gap = 36, right = 24, top = 64, row_h = 40, axis_h = 54;
  double plot_h = 0.0;  // the rows' height
};

// One row of a panel: the interval as a bar (at least 2 px wide), the point
// estimate as a tick, and the numbers under them.
void draw_interval_row(std::string& svg, const IntervalPlot& plot, const IntervalPanel& panel, size_t r, double left,
                       const Axis& axis, const IntervalGeometry& g) {
  auto px = [&](double x) { return left + (x - axis.low) / (axis.high - axis.low) * g.panel_w; };
  const IntervalRow& row = panel.rows[r];
  const double centre = g.top + ((double)r + 0.5) * g.row_h - 5;
  if (!std::isfinite(row.point)) {
    svg += "<text x=\"" + svg_number(left + g.panel_w / 2) + "\" y=\"" + svg_number(centre + 4) +
           "\" text-anchor=\"middle\" fill=\"#777\">no finished runs</text>\n";
    return;
  }
  if (std::isfinite(row.low) && std::isfinite(row.high)) {
    // At least 2 px wide, so a degenerate interval (every run scored the
    // same) is still a visible bar under the tick.
    double x0 = px(row.low), x1 = px(row.high);
    if (x1 - x0 < 2.0) {
      const double mid = (x0 + x1) / 2;
      x0 = mid - 1.0;
      x1 = mid + 1.0;
    }
    svg += "<rect class=\"interval\" x=\"" + svg_number(x0) + "\" y=\"" + svg_number(centre - 8) + "\" width=\"" + svg_number(x1 - x0) +
           "\" height=\"16\" fill=\"" + plot.row_colours[r] + "\" fill-opacity=\"0.7\" stroke=\"" + plot.row_colours[r] + "\"" +
           (plot.row_dashed[r] ? " stroke-dasharray=\"4,2\" stroke-width=\"1.5\"" : "") + "/>\n";
  }
  svg += "<line class=\"point\" x1=\"" + svg_number(px(row.point)) + "\" x2=\"" + svg_number(px(row.point)) + "\" y1=\"" +
         svg_number(centre - 10) + "\" y2=\"" + svg_number(centre + 10) + "\" stroke=\"black\" stroke-width=\"2\"/>\n";
  std::string numbers = value_text(row.point, panel.decimals);
  if (std::isfinite(row.low) && std::isfinite(row.high)) {
    numbers += " [" + value_text(row.low, panel.decimals) + ", " + value_text(row.high, panel.decimals) + "]";
  }
  svg += "<text x=\"" + svg_number(left + g.panel_w - 4) + "\" y=\"" + svg_number(centre + 20) +
         "\" text-anchor=\"end\" font-size=\"10.5\" fill=\"#333\">" + svg_escape(numbers) + "</text>\n";
}

// Panel p: its title, an axis fitted to its finite values, the frame, and its rows.
void draw_interval_panel(std::string& svg, const IntervalPlot& plot, size_t p, const IntervalGeometry& g) {
  const double inf = std::numeric_limits<double>::infinity();
  const double top = g.top, plot_h = g.plot_h, panel_w = g.panel_w;
  const IntervalPanel& panel = plot.panels[p];
  const double left = g.label_w + (double)p * (panel_w + g.gap);
  double lo = inf, hi = -inf;
  for (const IntervalRow& row : panel.rows) {
    for (double v : {row.point, row.low, row.high}) {
      if (!std::isfinite(v)) continue;
      lo = std::min(lo, v);
      hi = std::max(hi, v);
    }
  }
  const Axis axis = nice_axis(lo, hi, 5, panel.x_kind);
  auto px = [&](double x) { return left + (x - axis.low) / (axis.high - axis.low) * panel_w; };
  svg += "<text x=\"" + svg_number(left + panel_w / 2) + "\" y=\"" + svg_number(top - 12) + "\" text-anchor=\"middle\" font-size=\"13\">" +
         svg_escape(panel.title) + "</text>\n";
  for (double t : axis.ticks) {
    const double sx = px(t);
    svg += "<line x1=\"" + svg_number(sx) + "\" x2=\"" + svg_number(sx) + "\" y1=\"" + svg_number(top) + "\" y2=\"" + svg_number(top + plot_h) +
           "\" stroke=\"#e6e6e6\"/>\n";
    svg += "<line x1=\"" + svg_number(sx) + "\" x2=\"" + svg_number(sx) + "\" y1=\"" + svg_number(top + plot_h) + "\" y2=\"" +
           svg_number(top + plot_h + 4) + "\" stroke=\"#555\"/>\n";
    svg += "<text x=\"" + svg_number(sx) + "\" y=\"" + svg_number(top + plot_h + 18) + "\" text-anchor=\"middle\">" +
           tick_label(axis, t) + "</text>\n";
  }
  svg += "<rect x=\"" + svg_number(left) + "\" y=\"" + svg_number(top) + "\" width=\"" + svg_number(panel_w) + "\" height=\"" +
         svg_number(plot_h) + "\" fill=\"none\" stroke=\"#555\"/>\n";
  svg += "<text x=\"" + svg_number(left + panel_w / 2) + "\" y=\"" + svg_number(top + plot_h + 38) + "\" text-anchor=\"middle\">" +
         svg_escape(panel.x_label) + "</text>\n";
  for (size_t r = 0; r < plot.row_names.size(); ++r) draw_interval_row(svg, plot, panel, r, left, axis, g);
}

}  // namespace

Status write_interval_plot_svg(const char* path, const IntervalPlot& plot) {
  MAORL_TRY(check_interval_plot(path, plot));
  const size_t rows = plot.row_names.size();
  IntervalGeometry g;
  const double width = g.label_w + (double)plot.panels.size() * (g.panel_w + g.gap) - g.gap + g.right;
  g.plot_h = (double)std::max<size_t>(rows, 1) * g.row_h;
  const double height = g.top + g.plot_h + g.axis_h + 14.0 * (double)plot.notes.size() + 10;
  std::string svg;
  svg += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + svg_number(width) + "\" height=\"" + svg_number(height) +
         "\" viewBox=\"0 0 " + svg_number(width) + " " + svg_number(height) + "\" font-family=\"sans-serif\" font-size=\"12\">\n";
  svg += "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  svg += "<text x=\"16\" y=\"24\" font-size=\"14\">" + svg_escape(plot.title) + "</text>\n";
  for (size_t r = 0; r < rows; ++r) {
    svg += "<text x=\"" + svg_number(g.label_w - 12) + "\" y=\"" + svg_number(g.top + ((double)r + 0.5) * g.row_h + 4) +
           "\" text-anchor=\"end\">" + svg_escape(plot.row_names[r]) + "</text>\n";
  }
  for (size_t p = 0; p < plot.panels.size(); ++p) draw_interval_panel(svg, plot, p, g);
  double ny = g.top + g.plot_h + g.axis_h + 8;
  for (const std::string& note : plot.notes) {
    svg += "<text x=\"16\" y=\"" + svg_number(ny) + "\" font-size=\"10.5\" fill=\"#444\">" + svg_escape(note) + "</text>\n";
    ny += 14;
  }
  svg += "</svg>\n";

  return write_file_atomic(path, svg);
}

}  // namespace maorl
