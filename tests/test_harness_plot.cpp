// The arithmetic and markup of readable figures (issue 18): 1-2-5 ticks that
// cover the data (and stay in [0, 1] on a probability axis, on whole numbers
// on an episode axis), tick labels, the rolling mean, the IQM-over-seeds
// curve and its band, the layout markers of every grid map, and figures
// that are the same bytes for the same input.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "env/layout.h"
#include "harness/report/cmd_figures.h"
#include "harness/report/plot_axis.h"
#include "harness/report/stats.h"
#include "harness/report/svg.h"
#include "harness/report/svg_chart.h"
#include "tests/harness_test_util.h"

namespace maorl::testing {
namespace {

struct Range {
  double low, high;
};

// The ranges the issue saw ticked badly, and others of every scale and sign.
const Range kRanges[] = {
    {-12.8, 7.49}, {75.8, 225.0}, {-0.00148, 0.0254}, {1.0, 300.0}, {0.0, 1.0},      {-8.82, -8.82}, {0.001, 0.0013},
    {-1e6, 3e6},   {3.3, 3.4},    {0.0, 0.0},         {-0.2, 0.2},  {1e-7, 3e-7},    {17.0, 18.0},   {-5.0, 125.0},
    {0.999, 1.0},  {12345, 12346}, {-0.7, -0.3},      {2.0, 1.0},   {0.0137, 0.0412}, {0.0, 4.0},
};

int count_of(const std::string& text, const std::string& needle) {
  int n = 0;
  for (size_t at = text.find(needle); at != std::string::npos; at = text.find(needle, at + needle.size())) ++n;
  return n;
}

// Steps are m * 10^e with m in {1, 2, 5}; every tick is an integer multiple
// of the step; ticks are evenly spaced from the axis low end to its high end.
void expect_round_ticks(const Axis& axis, const char* what) {
  ASSERT_GE(axis.ticks.size(), 2u) << what;
  EXPECT_TRUE(axis.mantissa == 1 || axis.mantissa == 2 || axis.mantissa == 5) << what << " mantissa " << axis.mantissa;
  EXPECT_NEAR(axis.step, axis.mantissa * std::pow(10.0, axis.exponent), 1e-12 * axis.step) << what;
  EXPECT_EQ(axis.low, axis.ticks.front()) << what;
  EXPECT_EQ(axis.high, axis.ticks.back()) << what;
  for (size_t k = 0; k < axis.ticks.size(); ++k) {
    const double multiple = axis.ticks[k] / axis.step;
    EXPECT_NEAR(multiple, std::round(multiple), 1e-9) << what << " tick " << axis.ticks[k] << " is not a multiple of " << axis.step;
    if (k > 0) {
      EXPECT_NEAR(axis.ticks[k] - axis.ticks[k - 1], axis.step, 1e-9 * axis.step) << what;
    }
  }
}

TEST(NiceAxis, TicksAreOneTwoFiveTimesAPowerOfTenAndCoverTheRange) {
  for (const Range& r : kRanges) {
    for (int intervals : {2, 5, 8}) {
      const Axis axis = nice_axis(r.low, r.high, intervals, AxisKind::kLinear);
      const std::string what = std::to_string(r.low) + ".." + std::to_string(r.high) + " /" + std::to_string(intervals);
      expect_round_ticks(axis, what.c_str());
      EXPECT_LE(axis.low, std::min(r.low, r.high)) << what;
      EXPECT_GE(axis.high, std::max(r.low, r.high)) << what;
      EXPECT_LE((int)axis.ticks.size() - 1, intervals) << what;
      // The finest such step: the next finer 1-2-5 step needs too many intervals.
      const int finer_m = axis.mantissa == 1 ? 5 : axis.mantissa == 2 ? 1 : 2;
      const double finer = finer_m * std::pow(10.0, axis.mantissa == 1 ? axis.exponent - 1 : axis.exponent);
      const double lo = std::min(r.low, r.high), hi = std::max(r.low, r.high);
      if (hi > lo) {
        EXPECT_GT(std::ceil(hi / finer - 1e-9) - std::floor(lo / finer + 1e-9), intervals) << what << " could use " << finer;
      }
    }
  }
}

TEST(NiceAxis, ReturnAxisOfTheIssue) {
  // The issue's return ticks were 7.49, 2.41, -2.68, -7.76, -12.8.
  const Axis axis = nice_axis(-12.8, 7.49, 8, AxisKind::kLinear);
  EXPECT_EQ(axis.step, 5.0);
  EXPECT_EQ(axis.ticks, (std::vector<double>{-15, -10, -5, 0, 5, 10}));
  const Axis episodes = nice_axis(0.0, 300.0, 8, AxisKind::kCount);
  EXPECT_EQ(episodes.ticks, (std::vector<double>{0, 50, 100, 150, 200, 250, 300}));
}

TEST(NiceAxis, ProbabilityAxesStayInsideZeroOne) {
  const Range kProbabilities[] = {{-0.05, 1.2}, {-0.00148, 0.0254}, {0.0, 0.0}, {1.0, 1.0}, {0.4, 0.6},
                                  {-3.0, -1.0}, {0.97, 1.3},        {0.0, 0.003}};
  for (const Range& r : kProbabilities) {
    const Axis axis = nice_axis(r.low, r.high, 6, AxisKind::kProbability);
    const std::string what = std::to_string(r.low) + ".." + std::to_string(r.high);
    expect_round_ticks(axis, what.c_str());
    for (double t : axis.ticks) {
      EXPECT_GE(t, 0.0) << what;
      EXPECT_LE(t, 1.0) << what;
    }
    // Covers the part of the data inside [0, 1].
    EXPECT_LE(axis.low, std::clamp(r.low, 0.0, 1.0)) << what;
    EXPECT_GE(axis.high, std::clamp(r.high, 0.0, 1.0)) << what;
  }
  // The issue saw a negative tick on a probability axis.
  EXPECT_EQ(nice_axis(-0.00148, 0.0254, 6, AxisKind::kProbability).ticks.front(), 0.0);
}

TEST(NiceAxis, CountAxesTickWholeNumbers) {
  for (const Range& r : {Range{1, 3}, Range{1, 2}, Range{0, 7}, Range{75.8, 225}, Range{1, 40}, Range{5, 5}}) {
    const Axis axis = nice_axis(r.low, r.high, 8, AxisKind::kCount);
    expect_round_ticks(axis, "count");
    EXPECT_GE(axis.step, 1.0);
    for (double t : axis.ticks) EXPECT_EQ(t, std::round(t)) << t;
  }
  EXPECT_EQ(nice_axis(1, 3, 8, AxisKind::kCount).ticks, (std::vector<double>{1, 2, 3}));
}

TEST(NiceAxis, LabelsUseTheStepsDecimalsAndNeverMinusZero) {
  const Axis a = nice_axis(-0.3, 0.3, 6, AxisKind::kLinear);
  ASSERT_EQ(a.step, 0.1);
  std::vector<std::string> labels;
  for (double t : a.ticks) labels.push_back(tick_label(a, t));
  EXPECT_EQ(labels, (std::vector<std::string>{"-0.3", "-0.2", "-0.1", "0.0", "0.1", "0.2", "0.3"}));
  const Axis b = nice_axis(0.0, 0.02, 4, AxisKind::kProbability);
  EXPECT_EQ(tick_label(b, b.ticks[1]), "0.005");
  const Axis c = nice_axis(0, 300, 6, AxisKind::kCount);
  EXPECT_EQ(tick_label(c, 150.0), "150");
  EXPECT_EQ(tick_label(c, -0.0), "0");
}

TEST(RollingMean, TrailingWindowOfFiniteValues) {
  const std::vector<double> y = {1, 2, 3, 4, 5, 6};
  EXPECT_EQ(rolling_mean(y, 1), y);
  EXPECT_EQ(rolling_mean(y, 0), y) << "a window below 1 is raw";
  EXPECT_EQ(rolling_mean(y, 3), (std::vector<double>{1, 1.5, 2, 3, 4, 5}));
  EXPECT_EQ(rolling_mean(y, 10), (std::vector<double>{1, 1.5, 2, 2.5, 3, 3.5}));
  const double nan = std::nan("");
  const std::vector<double> gaps = rolling_mean(std::vector<double>{nan, 2, nan, nan, 8}, 2);
  EXPECT_TRUE(std::isnan(gaps[0]));
  EXPECT_EQ(gaps[1], 2.0);
  EXPECT_EQ(gaps[2], 2.0);
  EXPECT_TRUE(std::isnan(gaps[3]));
  EXPECT_EQ(gaps[4], 8.0);
}

TEST(SeedCurve, IqmOfSmoothedRunsWithBootstrapOrQuartileBand) {
  // Four runs, window 2: the smoothed values at episode 3 are 2.5, 5, 7.5
  // and 100 (a diverged seed); the IQM drops one from each end.
  const std::vector<std::vector<double>> runs = {{1, 2, 3, 9}, {4, 4, 6, 0}, {7, 7, 8, 1}, {0, 0, 200, 5}};
  const SeedCurve iqr = seed_curve(runs, 2, true);
  ASSERT_EQ(iqr.centre.size(), 4u);
  EXPECT_DOUBLE_EQ(iqr.centre[2], (5.0 + 7.5) / 2.0);
  EXPECT_DOUBLE_EQ(iqr.low[2], stats::quantile_linear(std::vector<double>{2.5, 5, 7.5, 100}, 0.25));
  EXPECT_DOUBLE_EQ(iqr.high[2], stats::quantile_linear(std::vector<double>{2.5, 5, 7.5, 100}, 0.75));
  const SeedCurve raw = seed_curve(runs, 1, true);
  EXPECT_DOUBLE_EQ(raw.centre[2], (6.0 + 8.0) / 2.0) << "window 1 is the raw episode";
  const SeedCurve ci = seed_curve(runs, 2, false);
  EXPECT_EQ(ci.centre, iqr.centre);
  const std::vector<double> at_2 = {2.5, 5, 7.5, 100};
  const stats::Interval expected =
      stats::bootstrap_iqm_interval(at_2, stats::kBootstrapResamples, stats::kBootstrapSeed, "figures.band");
  EXPECT_EQ(ci.low[2], expected.low);
  EXPECT_EQ(ci.high[2], expected.high);
  EXPECT_LE(ci.low[2], ci.centre[2]);
  EXPECT_GE(ci.high[2], ci.centre[2]);
  // Runs are cut to the shortest; one run has no band.
  EXPECT_EQ(seed_curve({{1, 2, 3}, {1, 2}}, 1, false).centre.size(), 2u);
  const SeedCurve one = seed_curve({{1, 2, 3}}, 1, false);
  EXPECT_TRUE(std::isnan(one.low[0]));
}

TEST(GridMap, MarksWallsLavaGoalAndStartAndLabelsTheColourBar) {
  Layout layout;
  ASSERT_TRUE(builtin_layout("v0", &layout).is_ok());
  int walls = 0, lava = 0;
  std::vector<double> values(kGridCells, std::nan(""));
  for (int c = 0; c < kGridCells; ++c) {
    walls += layout.cells[c] == Cell::Wall ? 1 : 0;
    lava += layout.cells[c] == Cell::Lava ? 1 : 0;
    if (layout.cells[c] == Cell::Floor) values[c] = (double)(c % 7) / 7.0;
  }
  ASSERT_GT(lava, 0);
  GridHeatmap map;
  map.title = "v0 test map";
  map.width = kGridSize;
  map.height = kGridSize;
  map.values = values.data();
  map.value_min = 0.0;
  map.value_max = 0.9;
  map.value_legend = "test quantity (unit)";
  map.layout = &layout;
  const std::string dir = temp_dir("plot_map");
  const std::string path = dir + "/map.svg";
  ASSERT_TRUE(write_grid_heatmap_svg(path.c_str(), map).is_ok());
  const std::string svg = read_text(path);
  EXPECT_EQ(count_of(svg, "fill=\"#3a3a3a\" stroke=\"#ffffff\""), walls) << "every wall cell";
  EXPECT_EQ(count_of(svg, "fill=\"#e4572e\" stroke=\"#ffffff\""), lava) << "every lava cell";
  EXPECT_EQ(count_of(svg, "class=\"goal\""), 1);
  EXPECT_EQ(count_of(svg, "class=\"start\""), 1);
  const std::string start_cell = "<rect x=\"" + std::to_string(16 + layout.start_x * 28 + 1) + "\" y=\"" +
                                 std::to_string(16 + 30 + layout.start_y * 28 + 1) + "\"";
  EXPECT_NE(svg.find(start_cell), std::string::npos) << "the start outline sits on the start cell";
  EXPECT_NE(svg.find(">test quantity (unit)</text>"), std::string::npos);
  for (const char* legend : {">wall</text>", ">lava</text>", ">goal</text>", ">start</text>"}) {
    EXPECT_NE(svg.find(legend), std::string::npos) << legend;
  }
  // The colour bar's ticks are round: 0.0 .. 1.0 for data up to 0.9.
  EXPECT_NE(svg.find(">0.0</text>"), std::string::npos);
  EXPECT_NE(svg.find(">1.0</text>"), std::string::npos);
  EXPECT_EQ(svg.find(">0.9</text>"), std::string::npos) << "the bar ends on a tick, not on the data maximum";

  // Same input, same bytes; a colour bar without a label is refused.
  ASSERT_TRUE(write_grid_heatmap_svg((dir + "/again.svg").c_str(), map).is_ok());
  EXPECT_EQ(read_text(dir + "/again.svg"), svg);
  map.value_legend = "";
  const Status status = write_grid_heatmap_svg((dir + "/unlabelled.svg").c_str(), map);
  EXPECT_FALSE(status.is_ok());
  EXPECT_NE(std::strstr(status.message(), "label"), nullptr) << status.message();
}

TEST(LineChart, RoundTicksFixedAgentColoursAndTheSameBytes) {
  LineChart chart;
  chart.title = "t";
  chart.x_label = "training episode";
  chart.y_label = "probability";
  chart.x_kind = AxisKind::kCount;
  chart.y_kind = AxisKind::kProbability;
  for (const char* agent : {"online", "nsa-learned"}) {
    ChartSeries s;
    s.name = agent;
    agent_style(agent, &s.colour, &s.dashed);
    for (int i = 1; i <= 75; ++i) {
      s.x.push_back(i);
      s.y.push_back(0.01 * (i % 9));
      s.band_low.push_back(-0.02);  // below 0: clipped by the axis, never ticked
      s.band_high.push_back(0.01 * (i % 9) + 0.02);
    }
    chart.series.push_back(s);
  }
  const std::string dir = temp_dir("plot_chart");
  ASSERT_TRUE(write_line_chart_svg((dir + "/a.svg").c_str(), chart).is_ok());
  ASSERT_TRUE(write_line_chart_svg((dir + "/b.svg").c_str(), chart).is_ok());
  const std::string svg = read_text(dir + "/a.svg");
  EXPECT_EQ(read_text(dir + "/b.svg"), svg);
  EXPECT_EQ(svg.find(">-0."), std::string::npos) << "no negative tick on a probability axis";
  for (const char* tick : {">0.00</text>", ">0.02</text>", ">0.10</text>", ">0</text>", ">20</text>", ">80</text>"}) {
    EXPECT_NE(svg.find(tick), std::string::npos) << tick;
  }
  EXPECT_NE(svg.find("stroke=\"#0072B2\""), std::string::npos) << "online is blue";
  EXPECT_NE(svg.find("stroke=\"#CC79A7\" stroke-width=\"1.8\" stroke-dasharray"), std::string::npos)
      << "nsa-learned: NSA's purple, dashed";
  std::string colour;
  bool dashed = true;
  agent_style("offline", &colour, &dashed);
  EXPECT_EQ(colour, "#D55E00");
  EXPECT_FALSE(dashed);
}

}  // namespace
}  // namespace maorl::testing
