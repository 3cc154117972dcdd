// The Figure 3.11 probe equals a brute-force Eq. 3.7 with normalised
// weights, for the truncated and the untruncated kernel.
#include <gtest/gtest.h>

#include <vector>

#include "core/rng.h"
#include "align/mmd_probe.h"

namespace maorl {
namespace {

double brute_force(const RbfKernel& k, const std::vector<float>& a, const std::vector<double>& wa,
                   const std::vector<float>& b, const std::vector<double>& wb) {
  double sa = 0, sb = 0;
  for (double w : wa) sa += w;
  for (double w : wb) sb += w;
  auto sum = [&](const std::vector<float>& p, const std::vector<double>& wp, double sp, const std::vector<float>& q,
                 const std::vector<double>& wq, double sq) {
    double total = 0;
    for (size_t i = 0; i < wp.size(); ++i) {
      for (size_t j = 0; j < wq.size(); ++j) total += wp[i] / sp * wq[j] / sq * k.value(&p[7 * i], &q[7 * j]);
    }
    return total;
  };
  return sum(a, wa, sa, a, wa, sa) + sum(b, wb, sb, b, wb, sb) - 2 * sum(a, wa, sa, b, wb, sb);
}

void random_rows(Rng& rng, int n, std::vector<float>* rows, std::vector<double>* weights) {
  for (int i = 0; i < n; ++i) {
    // Lattice rows in a small region, so duplicates and near neighbours occur.
    const float x = (float)rng.uniform_int(6) - 3, y = (float)rng.uniform_int(6) - 3, d = (float)rng.uniform_int(4) - 1;
    const float a = (float)rng.uniform_int(3);
    const float row[7] = {x, y, d, a, x + (float)rng.uniform_int(2), y, d};
    rows->insert(rows->end(), row, row + 7);
    weights->push_back(1.0 + (double)rng.uniform_int(3));
  }
}

TEST(MmdProbe, MatchesBruteForceEquation37) {
  for (double truncation : {1e-3, 0.0}) {
    Rng rng = Rng::from_seed(5);
    std::vector<float> a, b;
    std::vector<double> wa, wb;
    random_rows(rng, 40, &a, &wa);
    random_rows(rng, 90, &b, &wb);
    Arena arena;
    ASSERT_TRUE(arena.init("mmd", mmd_probe_plan_bytes(100)).is_ok());
    MmdProbe probe;
    ASSERT_TRUE(mmd_probe_init(&probe, 100, 0.5, truncation, arena).is_ok());
    mmd_probe_begin(probe);
    for (size_t i = 0; i < wa.size(); ++i) mmd_probe_add(probe, &a[7 * i], wa[i]);
    mmd_probe_end(probe, 0);
    mmd_probe_begin(probe);
    for (size_t i = 0; i < wb.size(); ++i) mmd_probe_add(probe, &b[7 * i], wb[i]);
    mmd_probe_end(probe, 1);
    EXPECT_LT(probe.a.count, 40) << "identical rows are merged";
    const double value = mmd_probe_value(probe, false);
    const double expected = brute_force(probe.kernel, a, wa, b, wb);
    EXPECT_NEAR(value, expected, 1e-9 + 1e-9 * std::abs(expected)) << "truncation " << truncation;
    EXPECT_GT(value, 0.0);
  }
}

TEST(MmdProbe, IdenticalDistributionsGiveZero) {
  Rng rng = Rng::from_seed(9);
  std::vector<float> a;
  std::vector<double> wa;
  random_rows(rng, 30, &a, &wa);
  Arena arena;
  ASSERT_TRUE(arena.init("mmd", mmd_probe_plan_bytes(64)).is_ok());
  MmdProbe probe;
  ASSERT_TRUE(mmd_probe_init(&probe, 64, 0.5, 1e-3, arena).is_ok());
  for (int side = 0; side < 2; ++side) {
    mmd_probe_begin(probe);
    for (size_t i = 0; i < wa.size(); ++i) mmd_probe_add(probe, &a[7 * i], wa[i] * (side == 0 ? 1.0 : 3.0));
    mmd_probe_end(probe, side);
  }
  EXPECT_NEAR(mmd_probe_value(probe, true), 0.0, 1e-12);
}

}  // namespace
}  // namespace maorl
