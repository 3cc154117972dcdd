#include "harness/report/stats.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace maorl::stats {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The trimmed mean of an ascending sample; the resampling loops sort into a
// reused buffer and call this, so the point estimate and the resamples share
// one definition.
double trimmed_mean_of_sorted(std::span<const double> sorted, double proportion) {
  const size_t n = sorted.size();
  if (n == 0) return kNaN;
  // scipy: lowercut = int(proportiontocut * nobs), i.e. rounded towards zero.
  const size_t cut = (size_t)(proportion * (double)n);
  if (2 * cut >= n) return kNaN;  // scipy raises "proportion too big"; unreachable for 0.25
  double sum = 0.0;
  for (size_t i = cut; i < n - cut; ++i) sum += sorted[i];
  return sum / (double)(n - 2 * cut);
}

// [x_i > y_j] + 0.5 [x_i == y_j] summed over all pairs, in half units so the
// count stays an exact integer. Both samples ascending: one merge pass finds,
// for each x_i, how many y are below it and how many equal it, so the
// thousands of resamples of a sweep cost O(n + m) each instead of O(n m).
uint64_t improvement_half_counts_sorted(std::span<const double> x, std::span<const double> y) {
  uint64_t halves = 0;
  size_t below = 0;  // y[0, below) < a
  size_t upto = 0;   // y[below, upto) == a
  for (double a : x) {
    while (below < y.size() && y[below] < a) ++below;
    if (upto < below) upto = below;
    while (upto < y.size() && y[upto] == a) ++upto;
    halves += 2 * (uint64_t)below + (uint64_t)(upto - below);
  }
  return halves;
}

}  // namespace

double trimmed_mean(std::span<const double> x, double proportion) {
  std::vector<double> sorted(x.begin(), x.end());
  std::sort(sorted.begin(), sorted.end());
  return trimmed_mean_of_sorted(sorted, proportion);
}

double iqm(std::span<const double> x) { return trimmed_mean(x, 0.25); }

double quantile_linear(std::span<const double> sorted, double q) {
  const size_t n = sorted.size();
  const double virtual_index = (double)(n - 1) * q;
  // numpy clips the neighbours to the sample: at or past the last index both
  // are the last value, below zero both are the first.
  if (virtual_index >= (double)(n - 1)) return sorted[n - 1];
  if (virtual_index < 0.0) return sorted[0];
  const double previous_index = std::floor(virtual_index);
  const size_t i = (size_t)previous_index;
  const double gamma = virtual_index - previous_index;
  const double a = sorted[i];
  const double b = sorted[i + 1];
  const double difference = b - a;
  // numpy's _lerp: a + d t, but b - d (1 - t) when t >= 0.5, which keeps the
  // result monotone in t and exact at t = 1.
  return gamma >= 0.5 ? b - difference * (1.0 - gamma) : a + difference * gamma;
}

double probability_of_improvement(std::span<const double> x, std::span<const double> y) {
  if (x.empty() || y.empty()) return kNaN;
  std::vector<double> sorted_x(x.begin(), x.end());
  std::vector<double> sorted_y(y.begin(), y.end());
  std::sort(sorted_x.begin(), sorted_x.end());
  std::sort(sorted_y.begin(), sorted_y.end());
  return (double)improvement_half_counts_sorted(sorted_x, sorted_y) / (2.0 * (double)x.size() * (double)y.size());
}

void resample_indices(Rng* rng, size_t n, std::vector<size_t>* out) {
  out->resize(n);
  for (size_t i = 0; i < n; ++i) (*out)[i] = (size_t)rng->uniform_u64((uint64_t)n);
}

std::vector<double> bootstrap_iqm_estimates(std::span<const double> x, int resamples, uint64_t seed, const char* stream) {
  std::vector<double> estimates;
  if (x.empty() || resamples < 1) return estimates;
  Rng rng = Rng::from_stream(seed, stream);
  std::vector<size_t> indices;
  std::vector<double> resample(x.size());
  estimates.resize((size_t)resamples);
  for (int r = 0; r < resamples; ++r) {
    resample_indices(&rng, x.size(), &indices);
    for (size_t i = 0; i < x.size(); ++i) resample[i] = x[indices[i]];
    std::sort(resample.begin(), resample.end());
    estimates[(size_t)r] = trimmed_mean_of_sorted(resample, 0.25);
  }
  return estimates;
}

std::vector<double> bootstrap_improvement_estimates(std::span<const double> x, std::span<const double> y, int resamples,
                                                    uint64_t seed, const char* stream) {
  std::vector<double> estimates;
  if (x.empty() || y.empty() || resamples < 1) return estimates;
  Rng rng = Rng::from_stream(seed, stream);
  std::vector<size_t> indices;
  std::vector<double> resample_x(x.size());
  std::vector<double> resample_y(y.size());
  estimates.resize((size_t)resamples);
  const double pairs = 2.0 * (double)x.size() * (double)y.size();
  for (int r = 0; r < resamples; ++r) {
    resample_indices(&rng, x.size(), &indices);
    for (size_t i = 0; i < x.size(); ++i) resample_x[i] = x[indices[i]];
    resample_indices(&rng, y.size(), &indices);
    for (size_t i = 0; i < y.size(); ++i) resample_y[i] = y[indices[i]];
    std::sort(resample_x.begin(), resample_x.end());
    std::sort(resample_y.begin(), resample_y.end());
    estimates[(size_t)r] = (double)improvement_half_counts_sorted(resample_x, resample_y) / pairs;
  }
  return estimates;
}

double fraction_above(std::span<const double> x, double tau) {
  if (x.empty()) return kNaN;
  size_t above = 0;
  for (double v : x) above += v > tau ? 1 : 0;
  return (double)above / (double)x.size();
}

ScoreProfile performance_profile(std::span<const double> x, int resamples, uint64_t seed, const char* stream) {
  ScoreProfile profile;
  if (x.empty()) return profile;
  const size_t n = x.size();
  std::vector<double> sorted(x.begin(), x.end());
  std::sort(sorted.begin(), sorted.end());
  // The steps: the distinct values, ascending.
  for (double v : sorted) {
    if (profile.tau.empty() || v != profile.tau.back()) profile.tau.push_back(v);
  }
  const size_t steps = profile.tau.size();
  // step_of[i]: the step x[i] falls on.
  std::vector<size_t> step_of(n);
  for (size_t i = 0; i < n; ++i) {
    step_of[i] = (size_t)(std::lower_bound(profile.tau.begin(), profile.tau.end(), x[i]) - profile.tau.begin());
  }
  // F(tau[k]) counts the runs on steps above k: a suffix sum of the counts.
  auto fractions_of = [&](const std::vector<size_t>& count, double* out, size_t stride) {
    size_t above = 0;
    for (size_t k = steps; k-- > 0;) {
      out[k * stride] = (double)above / (double)n;
      above += count[k];
    }
  };
  std::vector<size_t> count(steps, 0);
  for (size_t i = 0; i < n; ++i) ++count[step_of[i]];
  profile.fraction.resize(steps);
  fractions_of(count, profile.fraction.data(), 1);
  profile.low.assign(steps, kNaN);
  profile.high.assign(steps, kNaN);
  if (resamples < 1) return profile;
  // estimates[k * resamples + r]: resample r's F(tau[k]); the draws are the
  // same as bootstrap_iqm_estimates' for the same stream.
  std::vector<double> estimates(steps * (size_t)resamples);
  Rng rng = Rng::from_stream(seed, stream);
  std::vector<size_t> indices;
  for (int r = 0; r < resamples; ++r) {
    resample_indices(&rng, n, &indices);
    std::fill(count.begin(), count.end(), 0);
    for (size_t i : indices) ++count[step_of[i]];
    fractions_of(count, estimates.data() + r, (size_t)resamples);
  }
  for (size_t k = 0; k < steps; ++k) {
    const Interval band = percentile_interval(std::span<const double>(estimates.data() + k * (size_t)resamples, (size_t)resamples));
    profile.low[k] = band.low;
    profile.high[k] = band.high;
  }
  return profile;
}

Interval percentile_interval(std::span<const double> estimates) {
  if (estimates.empty()) return {kNaN, kNaN};
  std::vector<double> sorted(estimates.begin(), estimates.end());
  std::sort(sorted.begin(), sorted.end());
  return {quantile_linear(sorted, kLowQuantile), quantile_linear(sorted, kHighQuantile)};
}

Interval bootstrap_iqm_interval(std::span<const double> x, int resamples, uint64_t seed, const char* stream) {
  return percentile_interval(bootstrap_iqm_estimates(x, resamples, seed, stream));
}

Interval bootstrap_improvement_interval(std::span<const double> x, std::span<const double> y, int resamples, uint64_t seed,
                                        const char* stream) {
  return percentile_interval(bootstrap_improvement_estimates(x, y, resamples, seed, stream));
}

}  // namespace maorl::stats
