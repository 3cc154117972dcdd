// harness/report/stats.h on hand-computed values, so the definitions are pinned
// even where numpy is missing (tests/test_harness_stats.py cross-checks the
// same functions against numpy and a Python replay of the generator).
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "harness/report/stats.h"

namespace maorl::testing {
namespace {

using Values = std::vector<double>;

TEST(HarnessStats, IqmCutsFloorOfAQuarterAtEachEndLikeScipyTrimMean) {
  EXPECT_TRUE(std::isnan(stats::iqm(Values{})));
  EXPECT_EQ(stats::iqm(Values{7.0}), 7.0);
  EXPECT_EQ(stats::iqm(Values{5.0, 100.0, -99.0}), 2.0);            // n = 3: nothing cut
  EXPECT_EQ(stats::iqm(Values{10.0, 1.0, 2.0, 3.0}), 2.5);          // n = 4: one each end
  EXPECT_EQ(stats::iqm(Values{0, 0, 0, 1, 1, 1}), 0.5);             // n = 6: 1.5 rounds down to one
  EXPECT_EQ(stats::iqm(Values{1, 2, 3, 4, 5, 6, 7}), 4.0);          // n = 7: 1.75 rounds down to one
  EXPECT_EQ(stats::iqm(Values{8, 1, 7, 2, 6, 3, 5, 4}), 4.5);       // n = 8: two each end
}

TEST(HarnessStats, QuantileInterpolatesLikeNumpyLinear) {
  const Values sorted{1.0, 2.0, 4.0, 8.0};
  EXPECT_EQ(stats::quantile_linear(sorted, 0.0), 1.0);
  EXPECT_EQ(stats::quantile_linear(sorted, 1.0), 8.0);
  EXPECT_EQ(stats::quantile_linear(sorted, 0.5), 3.0);   // virtual index 1.5
  EXPECT_EQ(stats::quantile_linear(sorted, 0.25), 1.75);  // virtual index 0.75
  EXPECT_EQ(stats::quantile_linear(Values{3.0}, 0.025), 3.0);
}

TEST(HarnessStats, ProbabilityOfImprovementCountsTiesHalf) {
  EXPECT_EQ(stats::probability_of_improvement(Values{1, 2, 3}, Values{1, 2, 3}), 0.5);
  EXPECT_EQ(stats::probability_of_improvement(Values{1, 1}, Values{0, 1, 2}), 0.5);
  EXPECT_EQ(stats::probability_of_improvement(Values{5}, Values{0, 1, 2, 3}), 1.0);
  EXPECT_EQ(stats::probability_of_improvement(Values{0, 0}, Values{0, 1}), 0.25);
  EXPECT_TRUE(std::isnan(stats::probability_of_improvement(Values{}, Values{1})));
}

TEST(HarnessStats, BootstrapIntervalsAreReproducibleHoldTheEstimateAndShrinkWithN) {
  const Values x{0.1, 0.7, 0.7, 0.2, 0.9, 0.0, 0.4};
  const stats::Interval a = stats::bootstrap_iqm_interval(x, 2000, stats::kBootstrapSeed, stats::kBootstrapStream);
  const stats::Interval b = stats::bootstrap_iqm_interval(x, 2000, stats::kBootstrapSeed, stats::kBootstrapStream);
  EXPECT_EQ(a.low, b.low);
  EXPECT_EQ(a.high, b.high);
  EXPECT_LE(a.low, stats::iqm(x));
  EXPECT_GE(a.high, stats::iqm(x));
  const stats::Interval constant = stats::bootstrap_iqm_interval(Values(9, 1.0), 2000, 1, "x");
  EXPECT_EQ(constant.low, 1.0);
  EXPECT_EQ(constant.high, 1.0);
  Values small, large;
  for (int i = 0; i < 40; ++i) (i < 10 ? small : large).push_back(i % 5 < 3 ? 0.0 : 1.0);
  for (int i = 0; i < 30; ++i) large.push_back(i % 5 < 3 ? 0.0 : 1.0);
  const stats::Interval wide = stats::bootstrap_iqm_interval(small, 2000, stats::kBootstrapSeed, stats::kBootstrapStream);
  const stats::Interval narrow = stats::bootstrap_iqm_interval(large, 2000, stats::kBootstrapSeed, stats::kBootstrapStream);
  EXPECT_GT(wide.high - wide.low, narrow.high - narrow.low);
  const stats::Interval ties = stats::bootstrap_improvement_interval(Values{1, 1, 1}, Values{1, 1}, 2000, 3, "y");
  EXPECT_EQ(ties.low, 0.5);
  EXPECT_EQ(ties.high, 0.5);
  const stats::Interval p = stats::bootstrap_improvement_interval(small, large, 2000, stats::kBootstrapSeed, stats::kBootstrapStream);
  EXPECT_LE(p.low, stats::probability_of_improvement(small, large));
  EXPECT_GE(p.high, stats::probability_of_improvement(small, large));
}

// The performance profile F(tau) = #{x_i > tau} / n at fixed inputs: the steps
// are the distinct values, F drops by the share of runs at each step (strict
// ">": a run scoring exactly tau does not count), F is non-increasing, and
// the band holds the point estimate at every step.
TEST(HarnessStats, PerformanceProfileIsTheEmpiricalFractionAboveTauWithABandAroundIt) {
  const Values x{0.3, -1.0, 0.3, 2.0, 0.3, 5.0, -1.0, 0.0};
  const stats::ScoreProfile p = stats::performance_profile(x, 2000, stats::kBootstrapSeed, "figures.profile");
  ASSERT_EQ(p.tau, (Values{-1.0, 0.0, 0.3, 2.0, 5.0}));
  // Hand counts: above -1: 6 of 8; above 0: 5; above 0.3: 2; above 2: 1; above 5: 0.
  EXPECT_EQ(p.fraction, (Values{6.0 / 8, 5.0 / 8, 2.0 / 8, 1.0 / 8, 0.0}));
  for (size_t k = 0; k < p.tau.size(); ++k) {
    EXPECT_EQ(p.fraction[k], stats::fraction_above(x, p.tau[k])) << k;
    // F is constant on [tau[k], tau[k + 1]): midway gives the same value.
    if (k + 1 < p.tau.size()) {
      EXPECT_EQ(stats::fraction_above(x, (p.tau[k] + p.tau[k + 1]) / 2), p.fraction[k]) << k;
    }
    if (k > 0) {
      EXPECT_LE(p.fraction[k], p.fraction[k - 1]) << "non-increasing in tau at step " << k;
      EXPECT_LE(p.low[k], p.low[k - 1]) << "the band's edges are non-increasing too";
      EXPECT_LE(p.high[k], p.high[k - 1]);
    }
    EXPECT_LE(p.low[k], p.fraction[k]) << k;
    EXPECT_GE(p.high[k], p.fraction[k]) << k;
    EXPECT_GE(p.low[k], 0.0);
    EXPECT_LE(p.high[k], 1.0);
  }
  EXPECT_EQ(stats::fraction_above(x, -1.5), 1.0);  // left of every step
  EXPECT_LT(p.low[1], p.high[1]) << "a mixed sample has a band of positive width";
  EXPECT_EQ(p.low.back(), 0.0);  // nothing exceeds the largest score in any resample
  EXPECT_EQ(p.high.back(), 0.0);

  // Reproducible from its stream, and another stream gives another band.
  const stats::ScoreProfile again = stats::performance_profile(x, 2000, stats::kBootstrapSeed, "figures.profile");
  EXPECT_EQ(again.low, p.low);
  EXPECT_EQ(again.high, p.high);
  const stats::ScoreProfile other = stats::performance_profile(Values(40, 0.0), 2000, 1, "x");
  ASSERT_EQ(other.tau, (Values{0.0}));
  EXPECT_EQ(other.fraction, (Values{0.0}));

  // One run's band is degenerate, and an empty sample has no profile.
  const stats::ScoreProfile one = stats::performance_profile(Values{0.5}, 100, 1, "x");
  EXPECT_EQ(one.low, (Values{0.0}));
  EXPECT_EQ(one.high, (Values{0.0}));
  EXPECT_TRUE(stats::performance_profile(Values{}, 100, 1, "x").tau.empty());
  EXPECT_TRUE(std::isnan(stats::fraction_above(Values{}, 0.0)));

  // The band narrows with more runs of the same mixture.
  Values small, large;
  for (int i = 0; i < 10; ++i) small.push_back(i % 2 == 0 ? 0.0 : 1.0);
  for (int i = 0; i < 160; ++i) large.push_back(i % 2 == 0 ? 0.0 : 1.0);
  const stats::ScoreProfile ps = stats::performance_profile(small, 2000, stats::kBootstrapSeed, "figures.profile");
  const stats::ScoreProfile pl = stats::performance_profile(large, 2000, stats::kBootstrapSeed, "figures.profile");
  EXPECT_GT(ps.high[0] - ps.low[0], pl.high[0] - pl.low[0]);
}

}  // namespace
}  // namespace maorl::testing
