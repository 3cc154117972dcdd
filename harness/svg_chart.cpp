#include "harness/svg_chart.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <unistd.h>

namespace maorl {
namespace {

// A colour-blind-safe palette (Okabe and Ito).
const char* const kColours[] = {"#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442", "#000000"};

std::string escape(const std::string& text) {
  std::string out;
  for (char c : text) {
    if (c == '<') {
      out += "&lt;";
    } else if (c == '>') {
      out += "&gt;";
    } else if (c == '&') {
      out += "&amp;";
    } else {
      out += c;
    }
  }
  return out;
}

std::string number(double v) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.1f", v);
  return text;
}

std::string tick_label(double v) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.3g", v);
  return text;
}

}  // namespace

Status write_line_chart_svg(const char* path, const LineChart& chart) {
  const double width = 760, height = 420, left = 70, right = 170, top = 40, bottom = 50;
  const double plot_w = width - left - right, plot_h = height - top - bottom;
  const double inf = std::numeric_limits<double>::infinity();
  double x_min = inf, x_max = -inf, y_min = inf, y_max = -inf;
  auto ty = [&](double y) { return chart.log_y ? std::log10(std::max(y, 1e-12)) : y; };
  for (const ChartSeries& s : chart.series) {
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.y[i])) continue;
      const double band = i < s.band.size() ? s.band[i] : 0.0;
      x_min = std::min(x_min, s.x[i]);
      x_max = std::max(x_max, s.x[i]);
      y_min = std::min(y_min, ty(s.y[i] - band));
      y_max = std::max(y_max, ty(s.y[i] + band));
    }
  }
  if (!std::isfinite(x_min)) {
    x_min = 0;
    x_max = 1;
    y_min = 0;
    y_max = 1;
  }
  if (x_max == x_min) x_max = x_min + 1;
  if (y_max == y_min) {
    y_max += 0.5;
    y_min -= 0.5;
  }
  const double pad = 0.05 * (y_max - y_min);
  y_min -= pad;
  y_max += pad;
  auto px = [&](double x) { return left + (x - x_min) / (x_max - x_min) * plot_w; };
  auto py = [&](double y) { return top + (1.0 - (ty(y) - y_min) / (y_max - y_min)) * plot_h; };

  std::string svg;
  svg += "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + number(width) + "\" height=\"" + number(height) +
         "\" font-family=\"sans-serif\" font-size=\"12\">\n";
  svg += "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  svg += "<text x=\"" + number(left) + "\" y=\"22\" font-size=\"15\">" + escape(chart.title) + "</text>\n";
  svg += "<rect x=\"" + number(left) + "\" y=\"" + number(top) + "\" width=\"" + number(plot_w) + "\" height=\"" +
         number(plot_h) + "\" fill=\"none\" stroke=\"#888\"/>\n";
  for (int t = 0; t <= 4; ++t) {
    const double fy = y_min + (y_max - y_min) * t / 4.0;
    const double yv = chart.log_y ? std::pow(10.0, fy) : fy;
    const double sy = top + (1.0 - t / 4.0) * plot_h;
    svg += "<line x1=\"" + number(left) + "\" x2=\"" + number(left + plot_w) + "\" y1=\"" + number(sy) + "\" y2=\"" +
           number(sy) + "\" stroke=\"#eee\"/>\n";
    svg += "<text x=\"" + number(left - 6) + "\" y=\"" + number(sy + 4) + "\" text-anchor=\"end\">" + tick_label(yv) + "</text>\n";
    const double xv = x_min + (x_max - x_min) * t / 4.0;
    svg += "<text x=\"" + number(px(xv)) + "\" y=\"" + number(top + plot_h + 16) + "\" text-anchor=\"middle\">" +
           tick_label(xv) + "</text>\n";
  }
  svg += "<text x=\"" + number(left + plot_w / 2) + "\" y=\"" + number(height - 10) + "\" text-anchor=\"middle\">" +
         escape(chart.x_label) + "</text>\n";
  svg += "<text transform=\"translate(16," + number(top + plot_h / 2) + ") rotate(-90)\" text-anchor=\"middle\">" +
         escape(chart.y_label) + (chart.log_y ? " (log scale)" : "") + "</text>\n";
  for (size_t k = 0; k < chart.series.size(); ++k) {
    const ChartSeries& s = chart.series[k];
    const char* colour = kColours[k % 8];
    if (!s.band.empty()) {
      std::string upper, lower;
      for (size_t i = 0; i < s.x.size(); ++i) {
        if (!std::isfinite(s.y[i])) continue;
        upper += number(px(s.x[i])) + "," + number(py(s.y[i] + s.band[i])) + " ";
      }
      for (size_t i = s.x.size(); i-- > 0;) {
        if (!std::isfinite(s.y[i])) continue;
        lower += number(px(s.x[i])) + "," + number(py(s.y[i] - s.band[i])) + " ";
      }
      svg += "<polygon points=\"" + upper + lower + "\" fill=\"" + colour + "\" fill-opacity=\"0.15\" stroke=\"none\"/>\n";
    }
    std::string points;
    for (size_t i = 0; i < s.x.size(); ++i) {
      if (std::isfinite(s.y[i])) points += number(px(s.x[i])) + "," + number(py(s.y[i])) + " ";
    }
    svg += "<polyline points=\"" + points + "\" fill=\"none\" stroke=\"" + colour + "\" stroke-width=\"1.5\"/>\n";
    const double ly = top + 14 + 18.0 * (double)k;
    svg += "<line x1=\"" + number(left + plot_w + 12) + "\" x2=\"" + number(left + plot_w + 32) + "\" y1=\"" + number(ly - 4) +
           "\" y2=\"" + number(ly - 4) + "\" stroke=\"" + colour + "\" stroke-width=\"2\"/>\n";
    svg += "<text x=\"" + number(left + plot_w + 38) + "\" y=\"" + number(ly) + "\">" + escape(s.name) + "</text>\n";
  }
  svg += "</svg>\n";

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

}  // namespace maorl
