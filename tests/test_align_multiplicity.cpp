// Row multiplicities (issue 13, docs/decisions.md D77): an aligner over the
// distinct rows with their counts must run the same problem as the aligner
// over every copy. The uncollapsed aligner (the plain code path, which has no
// notion of copies) is the reference; the collapsed one must match its
// per-copy priorities, MMD, objective and sampling distribution to 1e-12
// relative (not bits: c * p sums the copies in a different order), for every
// optimiser, both products and both weighted projections.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <vector>

#include "align/aligner.h"
#include "align/simplex.h"
#include "core/hash.h"
#include "core/rng.h"
#include "core/snapshot.h"
#include "test_align_data.h"
#include "test_align_fixture.h"

namespace maorl {
namespace {

using align_test::Fixture;

// The distinct rows of the one-step 7 x 7 lattice (sorted, exact
// duplicates dropped), each with a count in 1..5, and the uncollapsed
// dataset that holds every copy. Copies are interleaved (round r appends
// every row whose count exceeds r), so they are not neighbours in Y.
struct Duplicated {
  std::vector<float> distinct;
  std::vector<int32_t> counts;
  std::vector<float> expanded;
  std::vector<int64_t> distinct_of;  // expanded index -> distinct index
};

Duplicated duplicated_dataset() {
  const std::vector<float> rows = align_test::gridworld_rows(1, 3);
  std::vector<std::vector<float>> unique;
  for (size_t i = 0; i < rows.size(); i += kTransitionWidth) unique.emplace_back(rows.begin() + (long)i, rows.begin() + (long)i + kTransitionWidth);
  std::sort(unique.begin(), unique.end());
  unique.erase(std::unique(unique.begin(), unique.end()), unique.end());
  Duplicated d;
  for (size_t j = 0; j < unique.size(); ++j) {
    d.distinct.insert(d.distinct.end(), unique[j].begin(), unique[j].end());
    d.counts.push_back(1 + (int32_t)((j * 7 + j / 3) % 5));
  }
  for (int32_t round = 0; round < 5; ++round) {
    for (size_t j = 0; j < unique.size(); ++j) {
      if (d.counts[j] <= round) continue;
      d.expanded.insert(d.expanded.end(), unique[j].begin(), unique[j].end());
      d.distinct_of.push_back((int64_t)j);
    }
  }
  return d;
}

std::unique_ptr<Fixture> build(const AlignConfig& config, std::vector<float> rows, const int32_t* counts) {
  AlignConfig c = config;
  c.row_counts = counts;
  return align_test::make(c, std::move(rows));
}

// The same pushes, OOD rows and steps on both aligners: 40 steps, each
// after three rollout rows from one corner of the lattice (so the optimum
// moves away from uniform; the ring of 50 evicts), with two OOD rows
// (off-lattice, Algorithm 5) along the way.
void drive(Aligner& a, Aligner& b, const std::vector<float>& distinct) {
  Rng rng = Rng::from_seed(11);
  const int64_t m = (int64_t)distinct.size() / kTransitionWidth;
  for (int step = 0; step < 40; ++step) {
    for (int pushed = 0; pushed < 3;) {
      const float* row = distinct.data() + (int64_t)rng.uniform_u64((uint64_t)m) * kTransitionWidth;
      if (row[0] > 0.5f || row[1] > 0.5f) continue;
      const double weight = pushed == 0 && step % 4 == 0 ? 10.0 : 1.0;
      aligner_push_rollout(a, row, weight);
      aligner_push_rollout(b, row, weight);
      ++pushed;
    }
    if (step == 10 || step == 25) {
      float ood[kTransitionWidth];
      std::memcpy(ood, distinct.data() + (int64_t)(step * 13 % m) * kTransitionWidth, sizeof(ood));
      ood[0] += 0.3f;
      ood[4] += 0.3f;
      bool inserted_a = false, inserted_b = false;
      ASSERT_TRUE(aligner_add_ood(a, ood, &inserted_a).is_ok());
      ASSERT_TRUE(aligner_add_ood(b, ood, &inserted_b).is_ok());
      ASSERT_TRUE(inserted_a && inserted_b);
    }
    aligner_step(a);
    aligner_step(b);
  }
}

double max_abs(const double* v, int64_t n) {
  double out = 0.0;
  for (int64_t i = 0; i < n; ++i) out = std::max(out, std::fabs(v[i]));
  return out;
}

// Sampling mass of Y index i read off the sampling table (prefix sums over
// the support), divided by the table's total.
std::vector<double> sampling_mass(const Aligner& a) {
  std::vector<double> mass((size_t)aligner_active_rows(a), 0.0);
  const int64_t n = a.state.support_size[0];
  const double total = a.state.sampling_cumulative[n - 1];
  for (int64_t si = 0; si < n; ++si) {
    const double before = si == 0 ? 0.0 : a.state.sampling_cumulative[si - 1];
    mass[(size_t)a.state.support_rows[si]] = (a.state.sampling_cumulative[si] - before) / total;
  }
  return mass;
}

void expect_relative(double expected, double actual, const char* what) {
  EXPECT_LE(std::fabs(expected - actual), 1e-12 * std::max(std::fabs(expected), 1e-300)) << what << ": " << expected
                                                                                          << " vs " << actual;
}

struct Variant {
  AlignOptimizer optimizer;
  SimplexProjection projection;
  bool compact;
};

class Multiplicity : public ::testing::TestWithParam<Variant> {};

TEST_P(Multiplicity, CollapsedEqualsUncollapsed) {
  const Duplicated d = duplicated_dataset();
  AlignConfig config;
  config.ring_capacity = 50;
  config.ood_capacity = 8;
  config.optimizer = GetParam().optimizer;
  config.projection = GetParam().projection;
  config.compact_product = GetParam().compact;
  config.tolerance = GetParam().optimizer == AlignOptimizer::kSolve ? 1e-9 : 0.0;
  auto full = build(config, d.expanded, nullptr);
  auto collapsed = build(config, d.distinct, d.counts.data());
  Aligner& u = full->aligner;
  Aligner& c = collapsed->aligner;
  const int64_t m_full = (int64_t)d.distinct_of.size();
  const int64_t m = (int64_t)d.counts.size();
  ASSERT_TRUE(collapsed->plan.weighted);
  ASSERT_EQ(collapsed->plan.copies, m_full);
  ASSERT_LT(collapsed->plan.dataset_nnz, full->plan.dataset_nnz / 4);  // the point of it
  drive(u, c, d.distinct);
  EXPECT_EQ(u.state.rows_truncated[0], 0);  // a truncated kernel row would split copies
  EXPECT_EQ(aligner_capacity_sum(u), aligner_capacity_sum(c));
  expect_relative(u.state.kyy_row_abs_sum_max[0], c.state.kyy_row_abs_sum_max[0], "Gershgorin bound");
  // Per-copy priorities: every copy of row j holds exactly row j's value in
  // the uncollapsed aligner (its premise), and the collapsed aligner's.
  const double scale = max_abs(u.state.priorities, aligner_active_rows(u));
  std::vector<double> first(m, -1.0);
  for (int64_t i = 0; i < m_full; ++i) {
    const int64_t j = d.distinct_of[(size_t)i];
    if (first[(size_t)j] < 0.0) first[(size_t)j] = u.state.priorities[i];
    EXPECT_EQ(u.state.priorities[i], first[(size_t)j]) << "copies of row " << j << " drifted apart";
    EXPECT_LE(std::fabs(u.state.priorities[i] - c.state.priorities[j]), 1e-12 * scale) << "row " << j;
  }
  for (int64_t o = 0; o < u.state.ood_count[0]; ++o) {
    EXPECT_LE(std::fabs(u.state.priorities[m_full + o] - c.state.priorities[m + o]), 1e-12 * scale) << "OOD " << o;
  }
  // The support is the same set of copies.
  int64_t copies = 0;
  for (int64_t si = 0; si < c.state.support_size[0]; ++si) copies += (int64_t)aligner_row_weight(c, c.state.support_rows[si]);
  EXPECT_EQ(copies, u.state.support_size[0]);
  expect_relative(aligner_mmd(u, false), aligner_mmd(c, false), "MMD (Eq. 4.1)");
  expect_relative(aligner_mmd(u, true), aligner_mmd(c, true), "MMD (Eq. 3.7, normalised)");
  expect_relative(aligner_objective(u, u.state.priorities), aligner_objective(c, c.state.priorities), "objective");
  // Sampling: row j's probability is the sum over its copies.
  const std::vector<double> mass_full = sampling_mass(u);
  const std::vector<double> mass = sampling_mass(c);
  std::vector<double> summed(mass.size(), 0.0);
  for (int64_t i = 0; i < m_full; ++i) summed[(size_t)d.distinct_of[(size_t)i]] += mass_full[(size_t)i];
  for (int64_t o = 0; o < u.state.ood_count[0]; ++o) summed[(size_t)(m + o)] = mass_full[(size_t)(m_full + o)];
  for (size_t j = 0; j < mass.size(); ++j) EXPECT_LE(std::fabs(summed[j] - mass[j]), 1e-12) << "row " << j;
  // And the draws come from that table.
  Rng rng = Rng::from_seed(3);
  std::vector<int64_t> draws(2000);
  aligner_sample(c, rng, (int32_t)draws.size(), draws.data());
  for (int64_t index : draws) {
    ASSERT_GE(index, 0);
    ASSERT_LT(index, aligner_active_rows(c));
    EXPECT_GT(c.state.priorities[index], 0.0);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Optimisers, Multiplicity,
    ::testing::Values(Variant{AlignOptimizer::kAdam, SimplexProjection::kMichelot, true},
                      Variant{AlignOptimizer::kPgd, SimplexProjection::kMichelot, true},
                      Variant{AlignOptimizer::kSolve, SimplexProjection::kMichelot, true},
                      Variant{AlignOptimizer::kAdam, SimplexProjection::kSort, false},
                      Variant{AlignOptimizer::kPgd, SimplexProjection::kSort, true},
                      Variant{AlignOptimizer::kSolve, SimplexProjection::kSort, false},
                      Variant{AlignOptimizer::kPgd, SimplexProjection::kMichelot, false}));

uint64_t state_hash(const Aligner& a) {
  Hasher hasher;
  hash_state(hasher, a.state);
  return hasher.digest();
}

// All counts 1 is the plain aligner, bit for bit (no arithmetic added),
// for each optimiser.
TEST(MultiplicityOnes, SameBitsAsNoCounts) {
  const std::vector<float> rows = align_test::gridworld_rows(1, 3);
  const std::vector<int32_t> ones(rows.size() / kTransitionWidth, 1);
  for (AlignOptimizer optimizer : {AlignOptimizer::kAdam, AlignOptimizer::kPgd, AlignOptimizer::kSolve}) {
    AlignConfig config;
    config.ring_capacity = 50;
    config.ood_capacity = 8;
    config.optimizer = optimizer;
    config.projection = SimplexProjection::kCondat;  // allowed: no count is above 1
    auto plain = build(config, rows, nullptr);
    auto counted = build(config, rows, ones.data());
    EXPECT_FALSE(counted->plan.weighted);
    EXPECT_EQ(plain->plan.total_bytes, counted->plan.total_bytes);
    drive(plain->aligner, counted->aligner, rows);
    EXPECT_EQ(state_hash(plain->aligner), state_hash(counted->aligner));
    EXPECT_EQ(aligner_mmd(plain->aligner, true), aligner_mmd(counted->aligner, true));
  }
}

TEST(MultiplicityRefusals, BadCountsAndCondat) {
  const Duplicated d = duplicated_dataset();
  AlignConfig config;
  config.dataset_rows = (int64_t)d.counts.size();
  config.row_counts = d.counts.data();
  config.projection = SimplexProjection::kCondat;
  AlignPlan plan;
  Status status = aligner_plan(config, d.distinct.data(), &plan);
  ASSERT_FALSE(status.is_ok());
  EXPECT_NE(std::strstr(status.message(), "condat"), nullptr) << status.message();
  std::vector<int32_t> counts = d.counts;
  counts[5] = 0;
  config.row_counts = counts.data();
  config.projection = SimplexProjection::kMichelot;
  status = aligner_plan(config, d.distinct.data(), &plan);
  ASSERT_FALSE(status.is_ok());
  EXPECT_NE(std::strstr(status.message(), "row count 5"), nullptr) << status.message();
}

// The weighted thresholds against the unweighted projection of the
// expanded vector, on random inputs with ties and far-apart scales.
TEST(MultiplicitySimplex, WeightedThresholdEqualsExpanded) {
  Rng rng = Rng::from_seed(5);
  for (int trial = 0; trial < 200; ++trial) {
    const int64_t n = 1 + (int64_t)rng.uniform_u64(60);
    std::vector<double> y((size_t)n), c((size_t)n), expanded;
    for (int64_t i = 0; i < n; ++i) {
      y[(size_t)i] = trial % 3 == 0 ? (double)(rng.uniform_u64(5)) : (rng.uniform_double() - 0.5) * (trial % 2 ? 1e3 : 1.0);
      c[(size_t)i] = (double)(1 + rng.uniform_u64(6));
      expanded.insert(expanded.end(), (size_t)c[(size_t)i], y[(size_t)i]);
    }
    const double total = 0.1 + 10.0 * rng.uniform_double();
    std::vector<double> scratch(2 * expanded.size());
    const double reference = simplex_threshold_sort(expanded.data(), (int64_t)expanded.size(), total, scratch.data());
    std::vector<WeightedValue> weighted_scratch((size_t)n);
    const double by_sort = simplex_threshold_weighted_sort(y.data(), c.data(), n, total, weighted_scratch.data());
    const double by_michelot = simplex_threshold_weighted_michelot(y.data(), c.data(), n, total, weighted_scratch.data());
    const double tolerance = 1e-12 * std::max({std::fabs(reference), max_abs(y.data(), n), total});
    EXPECT_LE(std::fabs(by_sort - reference), tolerance) << "trial " << trial;
    EXPECT_LE(std::fabs(by_michelot - reference), tolerance) << "trial " << trial;
    // The projection has the weighted mass.
    double mass = 0.0;
    for (int64_t i = 0; i < n; ++i) mass += c[(size_t)i] * std::max(y[(size_t)i] - by_michelot, 0.0);
    EXPECT_NEAR(mass, total, 1e-9 * total) << "trial " << trial;
  }
}

}  // namespace
}  // namespace maorl
