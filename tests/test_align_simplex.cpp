// The two simplex projections (Algorithm 1 and Condat's) against each other
// and against a brute-force solution of the small QP of Eq. 4.5.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "align/simplex.h"
#include "core/rng.h"

namespace maorl {
namespace {

struct Projected {
  std::vector<double> sort, condat;
};

Projected project_both(const std::vector<double>& y, double total) {
  const int64_t n = (int64_t)y.size();
  std::vector<double> scratch((size_t)simplex_condat_scratch_count(n));
  Projected out{std::vector<double>(y.size()), std::vector<double>(y.size())};
  simplex_project_sort(y.data(), n, total, scratch.data(), out.sort.data());
  simplex_project_condat(y.data(), n, total, scratch.data(), out.condat.data());
  return out;
}

void expect_feasible(const std::vector<double>& p, double total) {
  double sum = 0.0;
  for (double v : p) {
    EXPECT_GE(v, 0.0);
    sum += v;
  }
  EXPECT_NEAR(sum, total, 1e-11 * std::max(1.0, total));
}

void expect_agree(const Projected& r, double total) {
  const double scale = total;  // the output's natural magnitude
  for (size_t i = 0; i < r.sort.size(); ++i) {
    EXPECT_LE(std::fabs(r.sort[i] - r.condat[i]), 1e-12 * scale) << "element " << i;
  }
  expect_feasible(r.sort, total);
  expect_feasible(r.condat, total);
}

// Enumerates every non-empty active set S: p_S = y_S - tau, tau = (sum_S y - C)/|S|;
// keeps the feasible one closest to y. Exact for the convex QP of Eq. 4.5.
std::vector<double> brute_force(const std::vector<double>& y, double total) {
  const int n = (int)y.size();
  std::vector<double> best;
  double best_distance = std::numeric_limits<double>::infinity();
  for (int mask = 1; mask < (1 << n); ++mask) {
    double sum = 0.0;
    int count = 0;
    for (int i = 0; i < n; ++i) {
      if (mask & (1 << i)) {
        sum += y[(size_t)i];
        ++count;
      }
    }
    const double tau = (sum - total) / count;
    std::vector<double> p((size_t)n, 0.0);
    bool feasible = true;
    for (int i = 0; i < n; ++i) {
      if (mask & (1 << i)) {
        p[(size_t)i] = y[(size_t)i] - tau;
        if (p[(size_t)i] < -1e-12) feasible = false;
      }
    }
    if (!feasible) continue;
    double distance = 0.0;
    for (int i = 0; i < n; ++i) distance += (p[(size_t)i] - y[(size_t)i]) * (p[(size_t)i] - y[(size_t)i]);
    if (distance < best_distance) {
      best_distance = distance;
      best = p;
    }
  }
  return best;
}

TEST(SimplexProjection, AgreeOnRandomInputs) {
  Rng rng = Rng::from_seed(11);
  for (int trial = 0; trial < 300; ++trial) {
    const int n = 1 + (int)rng.uniform_u64(3000);
    const double total = 0.01 + rng.uniform_double() * 2.0 * n;
    std::vector<double> y((size_t)n);
    const double spread = std::pow(10.0, -3.0 + 6.0 * rng.uniform_double());
    for (double& v : y) v = spread * rng.normal() + (rng.uniform_double() < 0.3 ? 5.0 : 0.0);
    expect_agree(project_both(y, total), total);
  }
}

TEST(SimplexProjection, AgreeOnAdversarialInputs) {
  const std::vector<std::pair<std::vector<double>, double>> cases = {
      {{1.0, 1.0, 1.0, 1.0}, 2.0},                 // all tied
      {{-5.0, -3.0, -7.0, -3.0}, 1.0},             // all negative, tie at the top
      {{0.5, 0.25, 0.25}, 1.0},                    // already feasible: unchanged
      {{1.0, 2.0, 3.0}, 1e12},                     // huge C: almost uniform
      {{4.2}, 3.0},                                // single element
      {{-1e6}, 7.0},                               // single, large negative
      {{3.0, 3.0, 1.0, 1.0, 1.0}, 1e-9},           // tiny C, tie at the top
      {{2.0, 1.0, 1.0, 0.0}, 1.0},                 // ties exactly at the threshold
      {{1e-30, 0.0, -1e-30}, 1e-30},               // tiny scale
  };
  for (const auto& [y, total] : cases) {
    const Projected r = project_both(y, total);
    expect_agree(r, total);
  }
  // Already feasible is a fixed point.
  const Projected feasible = project_both({0.5, 0.25, 0.25}, 1.0);
  EXPECT_DOUBLE_EQ(feasible.condat[0], 0.5);
  EXPECT_DOUBLE_EQ(feasible.sort[1], 0.25);
  // A single element takes the whole sum.
  EXPECT_DOUBLE_EQ(project_both({-1e6}, 7.0).condat[0], 7.0);
  EXPECT_DOUBLE_EQ(project_both({-1e6}, 7.0).sort[0], 7.0);
  // Ties stay tied.
  const Projected tied = project_both({1.0, 1.0, 1.0, 1.0}, 2.0);
  for (double v : tied.condat) EXPECT_DOUBLE_EQ(v, 0.5);
  // Large repeated vectors: many ties around the threshold.
  std::vector<double> repeated;
  for (int i = 0; i < 5000; ++i) repeated.push_back((double)(i % 7));
  expect_agree(project_both(repeated, 1234.5), 1234.5);
}

TEST(SimplexProjection, MatchBruteForceQp) {
  Rng rng = Rng::from_seed(5);
  for (int trial = 0; trial < 2000; ++trial) {
    const int n = 1 + (int)rng.uniform_u64(6);
    std::vector<double> y((size_t)n);
    for (double& v : y) v = rng.uniform_double() < 0.2 ? (double)(int)(rng.uniform_u64(3)) : 3.0 * rng.normal();
    const double total = 0.1 + 5.0 * rng.uniform_double();
    const std::vector<double> expected = brute_force(y, total);
    ASSERT_EQ(expected.size(), y.size());
    const Projected r = project_both(y, total);
    for (int i = 0; i < n; ++i) {
      EXPECT_NEAR(r.sort[(size_t)i], expected[(size_t)i], 1e-12 * std::max(1.0, total));
      EXPECT_NEAR(r.condat[(size_t)i], expected[(size_t)i], 1e-12 * std::max(1.0, total));
    }
  }
}

}  // namespace
}  // namespace maorl
