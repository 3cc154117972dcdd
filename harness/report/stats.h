// Sweep statistics in the style of rliable (Agarwal et al., "Deep RL at the
// Edge of the Statistical Precipice", NeurIPS 2021): the interquartile mean
// (IQM) of per-run scores, the probability of improvement P(X > Y), and
// percentile bootstrap intervals of both.
//
// These are pure functions of their inputs: the bootstrap draws from the
// engine's own generator (core/rng.h) restarted at a fixed seed and stream
// for every interval, so a table is bit-reproducible and one cell's interval
// does not depend on which other cells the table holds. They run once per
// sweep in the harness, so they may allocate.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "core/rng.h"

namespace maorl::stats {

// Every bootstrap interval of the sweep tables restarts this stream:
// Rng::from_stream(kBootstrapSeed, kBootstrapStream).
inline constexpr uint64_t kBootstrapSeed = 20211206;  // the paper's NeurIPS 2021 conference start date
inline constexpr const char* kBootstrapStream = "sweep.bootstrap";
inline constexpr int kBootstrapResamples = 5000;
// The 95% interval's ends as numpy.percentile(r, [2.5, 97.5]) computes
// them: 2.5 / 100 and 97.5 / 100 round to these same doubles.
inline constexpr double kLowQuantile = 0.025;
inline constexpr double kHighQuantile = 0.975;

struct Interval {
  double low;
  double high;
};

// scipy.stats.trim_mean(x, proportion): sorts, cuts floor(proportion * n)
// values from each end (fewer than proportion when that is not an integer),
// and averages the rest. NaN for an empty sample.
double trimmed_mean(std::span<const double> x, double proportion);

// rliable's IQM: trimmed_mean(x, 0.25).
double iqm(std::span<const double> x);

// numpy.quantile(x, q) with numpy's default method ("linear": the virtual
// index (n - 1) q between the two nearest order statistics), including
// numpy's way of interpolating from the upper neighbour when the fraction is
// at least 0.5. `sorted` must be ascending and non-empty.
double quantile_linear(std::span<const double> sorted, double q);

// rliable's probability of improvement for one task: the mean over all
// pairs (i, j) of [x_i > y_j] + 0.5 [x_i == y_j] (the Mann-Whitney U
// statistic divided by n_x n_y). NaN if either sample is empty.
double probability_of_improvement(std::span<const double> x, std::span<const double> y);

// One bootstrap resample of n runs: n indices drawn uniformly from [0, n)
// with Rng::uniform_u64, in order. Exposed so tests can replay the draws.
void resample_indices(Rng* rng, size_t n, std::vector<size_t>* out);

// The IQM of each of `resamples` bootstrap resamples of x's runs, in draw
// order, from Rng::from_stream(seed, stream). Empty for an empty sample.
std::vector<double> bootstrap_iqm_estimates(std::span<const double> x, int resamples, uint64_t seed, const char* stream);

// P(X > Y) of each of `resamples` resamples that draw X's runs and Y's runs
// independently (rliable's StratifiedIndependentBootstrap): each resample
// draws n_x indices for X, then n_y indices for Y, from the one stream.
std::vector<double> bootstrap_improvement_estimates(std::span<const double> x, std::span<const double> y, int resamples,
                                                    uint64_t seed, const char* stream);

// The percentile interval of bootstrap estimates: their kLowQuantile and
// kHighQuantile numpy-linear quantiles. {NaN, NaN} if there are none.
Interval percentile_interval(std::span<const double> estimates);

// rliable's performance profile of one task (create_performance_profile
// with use_score_distribution, a single task so the stratified bootstrap
// resamples the runs): the run-score distribution F(tau), the fraction of
// runs whose score is strictly greater than tau, with a 95% percentile
// bootstrap band. F is a step function that only changes at the sample's
// values, and so is every resample's F (a resample holds only sample
// values), so the profile is stored exactly at those steps instead of on a
// grid of tau (docs/decisions.md, "Issue 13, remainder"):
//   tau < tau[0]:               F = 1 (point and band)
//   tau[k] <= tau < tau[k + 1]: F = fraction[k], band [low[k], high[k]]
//   tau >= tau.back():          F = 0 (fraction.back() == 0)
struct ScoreProfile {
  std::vector<double> tau;       // the sample's distinct values, ascending
  std::vector<double> fraction;  // #{x_i > tau[k]} / n
  std::vector<double> low;       // kLowQuantile / kHighQuantile of the resamples' F(tau[k])
  std::vector<double> high;
};

// #{x_i > tau} / n; NaN for an empty sample.
double fraction_above(std::span<const double> x, double tau);

// The profile of x with `resamples` bootstrap resamples drawn as
// resample_indices does, from Rng::from_stream(seed, stream) restarted here.
// Non-finite values are the caller's to drop. Empty for an empty sample.
ScoreProfile performance_profile(std::span<const double> x, int resamples, uint64_t seed, const char* stream);

// The 95% percentile bootstrap intervals the sweep tables print.
Interval bootstrap_iqm_interval(std::span<const double> x, int resamples, uint64_t seed, const char* stream);
Interval bootstrap_improvement_interval(std::span<const double> x, std::span<const double> y, int resamples, uint64_t seed,
                                        const char* stream);

}  // namespace maorl::stats
