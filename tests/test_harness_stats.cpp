// harness/stats.h on hand-computed values, so the definitions are pinned
// even where numpy is missing (tests/test_harness_stats.py cross-checks the
// same functions against numpy and a Python replay of the generator).
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "harness/stats.h"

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

}  // namespace
}  // namespace maorl::testing
