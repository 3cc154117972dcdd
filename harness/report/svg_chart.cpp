#include "harness/report/svg_chart.h"

#include "harness/report/svg_text.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <unistd.h>

namespace maorl {
namespace {

bool has_band(const ChartSeries& s) { return s.band_low.size() == s.x.size() && s.band_high.size() == s.x.size() && !s.x.empty(); }

// Runs of consecutive indices whose value (and band, when drawn) is finite:
// a line breaks at a missing value instead of bridging it.
std::vector<std::pair<size_t, size_t>> finite_runs(const ChartSeries& s, bool band) {
  std::vector<std::pair<size_t, size_t>> runs;
  size_t i = 0;
  const size_t n = std::min(s.x.size(), s.y.size());
  auto ok = [&](size_t k) {
    return std::isfinite(s.x[k]) && std::isfinite(s.y[k]) &&
           (!band || (std::isfinite(s.band_low[k]) && std::isfinite(s.band_high[k])));
  };
  while (i < n) {
    while (i < n && !ok(i)) ++i;
    const size_t begin = i;
    while (i < n && ok(i)) ++i;
    if (i > begin) runs.push_back({begin, i});
  }
  return runs;
}

}  // namespace

void agent_style(const std::string& agent, std::string* colour, bool* dashed) {
  struct Family {
    const char* name;
    const char* colour;
  };
  static const Family kFamilies[] = {
      {"online", "#0072B2"}, {"offline", "#D55E00"}, {"gradalign", "#009E73"}, {"nsa", "#CC79A7"}, {"mborl", "#E69F00"},
  };
  const size_t dash = agent.find('-');
  const std::string family = agent.substr(0, dash);
  *colour = "#000000";
  *dashed = dash != std::string::npos;
  for (const Family& f : kFamilies) {
    if (family == f.name) *colour = f.colour;
  }
}

namespace {

// The chart's geometry and its two axes, fitted to the data: every finite
// point and band edge.
struct ChartFrame {
  double width = 860, height = 440, left = 78, right = 250, top = 44, bottom = 58;
  double plot_w = width - left - right, plot_h = height - top - bottom;
  Axis xa, ya;
  double px(double x) const { return left + (x - xa.low) / (xa.high - xa.low) * plot_w; }
  double py(double y) const { return top + (1.0 - (y - ya.low) / (ya.high - ya.low)) * plot_h; }
};

ChartFrame chart_frame(const LineChart& chart) {
  ChartFrame frame;
  const double inf = std::numeric_limits<double>::infinity();
  double x_min = inf, x_max = -inf, y_min = inf, y_max = -inf;
  for (const ChartSeries& s : chart.series) {
    const bool band = has_band(s);
    for (const auto& [begin, end] : finite_runs(s, false)) {
      for (size_t i = begin; i < end; ++i) {
        x_min = std::min(x_min, s.x[i]);
        x_max = std::max(x_max, s.x[i]);
        y_min = std::min(y_min, s.y[i]);
        y_max = std::max(y_max, s.y[i]);
        if (band && std::isfinite(s.band_low[i]) && std::isfinite(s.band_high[i])) {
          y_min = std::min(y_min, s.band_low[i]);
          y_max = std::max(y_max, s.band_high[i]);
        }
      }
    }
  }
  // The episode axis starts at 0 so that its ticks are round episode counts.
  if (chart.x_kind == AxisKind::kCount && std::isfinite(x_min)) x_min = std::min(x_min, 0.0);
  frame.xa = nice_axis(x_min, x_max, 8, chart.x_kind);
  frame.ya = nice_axis(y_min, y_max, 8, chart.y_kind);
  return frame;
}

// The SVG header, the title, the grid lines and ticks at the round values,
// the plot frame and the two axis labels.
void draw_chart_axes(std::string& svg, const LineChart& chart, const ChartFrame& f) {
  const double left = f.left, top = f.top, plot_w = f.plot_w, plot_h = f.plot_h, width = f.width, height = f.height;
  svg += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + svg_number(width) + "\" height=\"" + svg_number(height) +
         "\" viewBox=\"0 0 " + svg_number(width) + " " + svg_number(height) + "\" font-family=\"sans-serif\" font-size=\"12\">\n";
  svg += "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  svg += "<defs><clipPath id=\"plot\"><rect x=\"" + svg_number(left) + "\" y=\"" + svg_number(top) + "\" width=\"" + svg_number(plot_w) +
         "\" height=\"" + svg_number(plot_h) + "\"/></clipPath></defs>\n";
  svg += "<text x=\"" + svg_number(left) + "\" y=\"24\" font-size=\"14\">" + svg_escape(chart.title) + "</text>\n";
  for (double t : f.ya.ticks) {
    const double sy = f.py(t);
    svg += "<line x1=\"" + svg_number(left) + "\" x2=\"" + svg_number(left + plot_w) + "\" y1=\"" + svg_number(sy) + "\" y2=\"" +
           svg_number(sy) + "\" stroke=\"#e6e6e6\"/>\n";
    svg += "<line x1=\"" + svg_number(left - 4) + "\" x2=\"" + svg_number(left) + "\" y1=\"" + svg_number(sy) + "\" y2=\"" + svg_number(sy) +
           "\" stroke=\"#555\"/>\n";
    svg += "<text x=\"" + svg_number(left - 7) + "\" y=\"" + svg_number(sy + 4) + "\" text-anchor=\"end\">" + tick_label(f.ya, t) +
           "</text>\n";
  }
  for (double t : f.xa.ticks) {
    const double sx = f.px(t);
    svg += "<line x1=\"" + svg_number(sx) + "\" x2=\"" + svg_number(sx) + "\" y1=\"" + svg_number(top) + "\" y2=\"" + svg_number(top + plot_h) +
           "\" stroke=\"#e6e6e6\"/>\n";
    svg += "<line x1=\"" + svg_number(sx) + "\" x2=\"" + svg_number(sx) + "\" y1=\"" + svg_number(top + plot_h) + "\" y2=\"" +
           svg_number(top + plot_h + 4) + "\" stroke=\"#555\"/>\n";
    svg += "<text x=\"" + svg_number(sx) + "\" y=\"" + svg_number(top + plot_h + 18) + "\" text-anchor=\"middle\">" + tick_label(f.xa, t) +
           "</text>\n";
  }
  svg += "<rect x=\"" + svg_number(left) + "\" y=\"" + svg_number(top) + "\" width=\"" + svg_number(plot_w) + "\" height=\"" +
         svg_number(plot_h) + "\" fill=\"none\" stroke=\"#555\"/>\n";
  svg += "<text x=\"" + svg_number(left + plot_w / 2) + "\" y=\"" + svg_number(height - 14) + "\" text-anchor=\"middle\">" +
         svg_escape(chart.x_label) + "</text>\n";
  svg += "<text transform=\"translate(18," + svg_number(top + plot_h / 2) + ") rotate(-90)\" text-anchor=\"middle\">" +
         svg_escape(chart.y_label) + "</text>\n";
}

// Bands first, all of them, then the lines on top: a line is never hidden
// under another series' band.
void draw_chart_series(std::string& svg, const LineChart& chart, const ChartFrame& f) {
  svg += "<g clip-path=\"url(#plot)\">\n";
  for (const ChartSeries& s : chart.series) {
    if (!has_band(s)) continue;
    for (const auto& [begin, end] : finite_runs(s, true)) {
      std::string points;
      for (size_t i = begin; i < end; ++i) points += svg_number(f.px(s.x[i])) + "," + svg_number(f.py(s.band_high[i])) + " ";
      for (size_t i = end; i-- > begin;) points += svg_number(f.px(s.x[i])) + "," + svg_number(f.py(s.band_low[i])) + " ";
      points.pop_back();
      svg += "<polygon points=\"" + points + "\" fill=\"" + s.colour + "\" fill-opacity=\"0.13\" stroke=\"" + s.colour +
             "\" stroke-opacity=\"0.35\" stroke-width=\"0.6\"/>\n";
    }
  }
  for (const ChartSeries& s : chart.series) {
    for (const auto& [begin, end] : finite_runs(s, false)) {
      std::string points;
      for (size_t i = begin; i < end; ++i) points += svg_number(f.px(s.x[i])) + "," + svg_number(f.py(s.y[i])) + " ";
      points.pop_back();
      svg += "<polyline points=\"" + points + "\" fill=\"none\" stroke=\"" + s.colour + "\" stroke-width=\"1.8\"" +
             (s.dashed ? " stroke-dasharray=\"6,3\"" : "") + " stroke-linejoin=\"round\"/>\n";
    }
  }
  svg += "</g>\n";
}

// The legend, right of the plot, and the notes under it.
void draw_chart_legend(std::string& svg, const LineChart& chart, const ChartFrame& f) {
  const double lx = f.left + f.plot_w + 14;
  double ly = f.top + 10;
  for (const ChartSeries& s : chart.series) {
    if (has_band(s)) {
      svg += "<rect x=\"" + svg_number(lx) + "\" y=\"" + svg_number(ly - 9) + "\" width=\"24\" height=\"10\" fill=\"" + s.colour +
             "\" fill-opacity=\"0.13\" stroke=\"" + s.colour + "\" stroke-opacity=\"0.35\" stroke-width=\"0.6\"/>\n";
    }
    svg += "<line x1=\"" + svg_number(lx) + "\" x2=\"" + svg_number(lx + 24) + "\" y1=\"" + svg_number(ly - 4) + "\" y2=\"" +
           svg_number(ly - 4) + "\" stroke=\"" + s.colour + "\" stroke-width=\"2\"" + (s.dashed ? " stroke-dasharray=\"6,3\"" : "") +
           "/>\n";
    svg += "<text x=\"" + svg_number(lx + 30) + "\" y=\"" + svg_number(ly) + "\">" + svg_escape(s.name) + "</text>\n";
    ly += 19;
  }
  ly += 8;
  for (const std::string& note : chart.notes) {
    svg += "<text x=\"" + svg_number(lx) + "\" y=\"" + svg_number(ly) + "\" font-size=\"10.5\" fill=\"#444\">" + svg_escape(note) +
           "</text>\n";
    ly += 14;
  }
}

// Through a temporary file and a rename: a figure is whole or absent.
Status write_chart_file(const char* path, const std::string& svg) {
  const std::string temp = std::string(path) + ".tmp";
  FILE* f = std::fopen(temp.c_str(), "wb");
  if (f == nullptr) return Status::error("cannot write figure '%s': %s", path, std::strerror(errno));
  const bool ok = std::fwrite(svg.data(), 1, svg.size(), f) == svg.size() && std::fflush(f) == 0;
  std::fclose(f);
  if (!ok || std::rename(temp.c_str(), path) != 0) {
    ::unlink(temp.c_str());
    return Status::error("cannot write figure '%s'", path);
  }
  return Status::ok();
}

}  // namespace

Status write_line_chart_svg(const char* path, const LineChart& chart) {
  const ChartFrame frame = chart_frame(chart);
  std::string svg;
  draw_chart_axes(svg, chart, frame);
  draw_chart_series(svg, chart, frame);
  draw_chart_legend(svg, chart, frame);
  svg += "</svg>\n";
  return write_chart_file(path, svg);
}

}  // namespace maorl
