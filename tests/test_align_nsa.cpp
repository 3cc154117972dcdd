// NSA queue alignment (Algorithm 3): bucketed find against brute force, the
// FIFO queue, OOD synthetic rows and uniform sampling.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <utility>
#include <memory>
#include <vector>

#include "align/nsa.h"
#include "alloc/heap_counter/heap_counter.h"
#include "heap_check.h"
#include "core/rng.h"
#include "test_align_data.h"

namespace maorl {
namespace {

struct NsaFixture {
  NsaConfig config;
  NsaPlan plan;
  std::unique_ptr<Arena> arena = std::make_unique<Arena>();
  Nsa nsa;
  std::vector<float> rows;
};

std::unique_ptr<NsaFixture> make(NsaConfig config, std::vector<float> rows) {
  auto f = std::make_unique<NsaFixture>();
  config.dataset_rows = (int64_t)rows.size() / kTransitionWidth;
  f->config = config;
  f->rows = std::move(rows);
  Status status = nsa_plan(f->config, f->rows.data(), &f->plan);
  EXPECT_TRUE(status.is_ok()) << status.message();
  EXPECT_TRUE(f->arena->init("nsa-test", f->plan.total_bytes + 4096).is_ok());
  status = nsa_init(f->config, f->plan, f->rows.data(), *f->arena, &f->nsa);
  EXPECT_TRUE(status.is_ok()) << status.message();
  return f;
}

TEST(Nsa, FindReturnsExactlyTheRowsWithinTolerance) {
  const std::vector<float> rows = align_test::gridworld_rows(2, 4);
  Rng rng = Rng::from_seed(1);
  for (NsaDistance distance : {NsaDistance::kMaxAbs, NsaDistance::kEuclidean}) {
    for (double tolerance : {0.0, 0.5, 1.0, 1.7}) {
      NsaConfig config;
      config.distance = distance;
      config.tolerance = tolerance;
      config.max_matches = 100000;
      auto f = make(config, rows);
      const int64_t m = f->nsa.dataset_count;
      std::vector<int64_t> found((size_t)m);
      for (int q = 0; q < 200; ++q) {
        float query[kTransitionWidth];
        const int64_t base = (int64_t)rng.uniform_u64((uint64_t)m);
        for (int d = 0; d < kTransitionWidth; ++d) {
          query[d] = rows[(size_t)(base * kTransitionWidth + d)] + (q % 2 == 0 ? (float)(0.4 * rng.normal()) : 0.0f);
        }
        bool truncated = false;
        const int32_t count = nsa_find(f->nsa, query, found.data(), &truncated);
        EXPECT_FALSE(truncated);
        std::vector<int64_t> expected;
        for (int64_t i = 0; i < m; ++i) {
          if (nsa_distance(config, query, rows.data() + i * kTransitionWidth) <= tolerance) expected.push_back(i);
        }
        ASSERT_EQ(std::vector<int64_t>(found.begin(), found.begin() + count), expected) << "query " << q;
        if (q % 2 == 1) {
          EXPECT_GE(count, 1);  // an exact dataset row always matches itself
        }
      }
    }
  }
}

// The distance written out here, apart from nsa_distance, in the same double
// arithmetic, so that the brute force below ranks ties exactly as find must.
double reference_distance(NsaDistance kind, const float* u, const float* v) {
  double sum = 0.0, worst = 0.0;
  for (int d = 0; d < kTransitionWidth; ++d) {
    const double diff = (double)u[d] - (double)v[d];
    sum += diff * diff;
    worst = std::max(worst, std::fabs(diff));
  }
  return kind == NsaDistance::kEuclidean ? std::sqrt(sum) : worst;
}

// The bound keeps the max_matches closest rows within the tolerance (ties to
// the lower row), listed in ascending row order: checked against a brute-force
// sort of every dataset row by (distance, row), for lattice queries (many
// ties) and off-lattice ones, both distances and several bounds.
TEST(Nsa, MaxMatchesKeepsTheClosest) {
  const std::vector<float> rows = align_test::gridworld_rows(1, 3);
  Rng rng = Rng::from_seed(8);
  int64_t truncations = 0;
  for (NsaDistance distance : {NsaDistance::kMaxAbs, NsaDistance::kEuclidean}) {
    for (int32_t max_matches : {1, 5, 17}) {
      NsaConfig config;
      config.distance = distance;
      config.tolerance = 2.5;
      config.max_matches = max_matches;
      auto f = make(config, rows);
      const int64_t m = f->nsa.dataset_count;
      for (int q = 0; q < 60; ++q) {
        float query[kTransitionWidth];
        const int64_t base = (int64_t)rng.uniform_u64((uint64_t)m);
        for (int d = 0; d < kTransitionWidth; ++d) {
          query[d] = rows[(size_t)(base * kTransitionWidth + d)] + (q % 2 == 0 ? (float)(0.6 * rng.normal()) : 0.0f);
        }
        std::vector<std::pair<double, int64_t>> within;
        for (int64_t i = 0; i < m; ++i) {
          const double dist = reference_distance(distance, query, rows.data() + i * kTransitionWidth);
          if (dist <= config.tolerance) within.push_back({dist, i});
        }
        std::sort(within.begin(), within.end());
        const size_t keep = std::min(within.size(), (size_t)max_matches);
        std::vector<int64_t> expected;
        for (size_t i = 0; i < keep; ++i) expected.push_back(within[i].second);
        std::sort(expected.begin(), expected.end());
        std::vector<int64_t> found((size_t)max_matches, -1);
        bool truncated = false;
        const int32_t count = nsa_find(f->nsa, query, found.data(), &truncated);
        EXPECT_EQ(truncated, within.size() > (size_t)max_matches) << "query " << q;
        found.resize((size_t)count);
        ASSERT_EQ(found, expected) << "query " << q << ", bound " << max_matches << ", " << within.size() << " within";
        truncations += truncated ? 1 : 0;
      }
    }
  }
  EXPECT_GT(truncations, 200);  // the bound must bite for the test to mean anything
}

TEST(Nsa, QueueIsFifoWithSyntheticRowsAndUniformSampling) {
  NsaConfig config;
  config.queue_capacity = 8;
  config.tolerance = 0.0;
  auto f = make(config, align_test::gridworld_rows(1, 2));
  Nsa& n = f->nsa;
  const int64_t m = n.dataset_count;
  // Exact matches of distinct dataset rows: one queued each.
  for (int64_t i = 0; i < 6; ++i) EXPECT_EQ(nsa_update(n, f->rows.data() + i * 10 * kTransitionWidth), 1);
  const float ood[kTransitionWidth] = {0.5f, 0.5f, 0.0f, 2.0f, 9.0f, 9.0f, 0.0f};
  const int64_t synthetic = nsa_push_synthetic(n, ood, -1.764f);
  EXPECT_EQ(synthetic, m);
  EXPECT_TRUE(nsa_is_synthetic(n, synthetic));
  EXPECT_FLOAT_EQ(nsa_synthetic_reward(n, synthetic), -1.764f);
  EXPECT_EQ(nsa_row(n, synthetic)[4], 9.0f);
  for (int64_t i = 6; i < 10; ++i) nsa_update(n, f->rows.data() + i * 10 * kTransitionWidth);
  // 11 pushes into capacity 8: the first three left, in order.
  ASSERT_EQ(n.state.queue_size[0], 8);
  const int64_t expected[8] = {30, 40, 50, m, 60, 70, 80, 90};
  for (int i = 0; i < 8; ++i) EXPECT_EQ(n.state.queue_rows[(n.state.queue_head[0] + i) % 8], expected[i]);
  // Uniform sampling without replacement: a batch of 8 is a permutation.
  Rng rng = Rng::from_seed(3);
  int64_t batch[8];
  nsa_sample(n, rng, 8, batch);
  std::vector<int64_t> sorted(batch, batch + 8), want(expected, expected + 8);
  std::sort(sorted.begin(), sorted.end());
  std::sort(want.begin(), want.end());
  EXPECT_EQ(sorted, want);
  // Frequencies of single draws are uniform; deterministic given the seed.
  std::vector<int> counts(8, 0);
  Rng a = Rng::from_seed(4), b = Rng::from_seed(4);
  HeapCounterScope scope;
  for (int k = 0; k < 80000; ++k) {
    int64_t one = 0, two = 0;
    nsa_sample(n, a, 1, &one);
    nsa_sample(n, b, 1, &two);
    ASSERT_EQ(one, two);
    for (int i = 0; i < 8; ++i) counts[(size_t)i] += one == expected[i];
  }
  EXPECT_NO_HEAP_ALLOCATIONS(scope);
  double chi_square = 0.0;
  for (int c : counts) chi_square += (c - 10000.0) * (c - 10000.0) / 10000.0;
  EXPECT_LT(chi_square, 30.0);  // 7 degrees of freedom, P(> 30) < 1e-4
}

TEST(Nsa, PlanRefusesASyntheticRegionSmallerThanTheQueue) {
  NsaConfig config;
  config.queue_capacity = 100;
  config.synthetic_capacity = 50;
  const std::vector<float> rows = align_test::gridworld_rows(1, 1);
  config.dataset_rows = (int64_t)rows.size() / kTransitionWidth;
  NsaPlan plan;
  EXPECT_FALSE(nsa_plan(config, rows.data(), &plan).is_ok());
}

}  // namespace
}  // namespace maorl
