// maorl figures DIR: SVG figures from run folders (see cmd_figures.cpp).
#pragma once

#include <vector>

namespace maorl {

// One agent's curve over seeds, as the figures draw it: each run smoothed by
// a trailing rolling mean of `window` episodes (harness/report/plot_axis.h), then
// per episode the IQM over the runs that have a finite value there, and the
// band: the IQM's 95% percentile bootstrap interval (stats::kBootstrapResamples
// resamples from a fixed stream restarted per episode) or, with
// interquartile, the 25th and 75th percentiles. Runs are cut to the
// shortest; with one run, or one finite value, the band is NaN.
struct SeedCurve {
  std::vector<double> centre;
  std::vector<double> low;
  std::vector<double> high;
};
SeedCurve seed_curve(const std::vector<std::vector<double>>& runs, int window, bool interquartile);

int cmd_figures(int argc, char** argv);

}  // namespace maorl
