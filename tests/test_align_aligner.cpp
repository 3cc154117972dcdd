// The sparse aligner against finite differences, from-scratch recomputation,
// the dense reference and the limiting case of §4.3.4.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <cstdio>
#include <memory>
#include <vector>

#include "align/aligner.h"
#include "align/dense_reference.h"
#include "align/simplex.h"
#include "align/unconstrained.h"
#include "alloc/heap_counter/heap_counter.h"
#include "heap_check.h"
#include "core/rng.h"
#include "test_align_data.h"
#include "test_align_fixture.h"
#include "test_state_copy.h"

namespace maorl {
namespace {

using align_test::Fixture;
using align_test::make;

// A rollout row: a dataset row, sometimes perturbed off the lattice (as a
// learned model's prediction would be).
void rollout_row(const std::vector<float>& rows, Rng& rng, bool perturb, float* out) {
  const int64_t m = (int64_t)rows.size() / kTransitionWidth;
  const int64_t i = (int64_t)rng.uniform_u64((uint64_t)m);
  for (int d = 0; d < kTransitionWidth; ++d) {
    out[d] = rows[(size_t)(i * kTransitionWidth + d)];
    if (perturb && d >= 4) out[d] += (float)(0.3 * rng.normal());
  }
}

// A small lattice (x, y in [-2, 2], one step): 5 * 5 * 4 * 3 = 300 rows.
std::vector<float> small_rows() { return align_test::gridworld_rows(1, 2); }

TEST(Aligner, GradientMatchesFiniteDifferences) {
  AlignConfig config;
  config.ring_capacity = 64;
  config.reward_boost = 3.0;
  auto f = make(config, small_rows());
  Aligner& a = f->aligner;
  Rng rng = Rng::from_seed(1);
  float row[kTransitionWidth];
  for (int i = 0; i < 100; ++i) {
    rollout_row(f->rows, rng, true, row);
    aligner_push_rollout(a, row, i % 5 == 0 ? 3.0 : 1.0);
  }
  const int64_t m = aligner_active_rows(a);
  std::vector<double> p((size_t)m);
  for (int64_t i = 0; i < m; ++i) p[(size_t)i] = a.state.priorities[i] = 0.2 + rng.uniform_double();
  for (int64_t i = 0; i < m; ++i) a.state.support_rows[i] = (int32_t)i;
  a.state.support_size[0] = m;
  aligner_compute_gradient(a);
  const double h = 1e-3;
  for (int64_t i = 0; i < m; i += 7) {
    std::vector<double> plus = p, minus = p;
    plus[(size_t)i] += h;
    minus[(size_t)i] -= h;
    const double numeric = (aligner_objective(a, plus.data()) - aligner_objective(a, minus.data())) / (2.0 * h);
    EXPECT_NEAR(a.gradient[i], numeric, 1e-6 * std::max(1.0, std::fabs(numeric))) << "coordinate " << i;
  }
  // The objective at p equals the MMD of Eq. 4.1 computed from the state.
  EXPECT_NEAR(aligner_objective(a, p.data()), aligner_mmd(a, false), 1e-8 * std::fabs(aligner_mmd(a, false)));
}

TEST(Aligner, IncrementalTermsEqualFromScratch) {
  AlignConfig config;
  config.ring_capacity = 400;
  config.reward_boost = 10.0;
  auto f = make(config, align_test::gridworld_rows(2, 4));
  Aligner& a = f->aligner;
  Rng rng = Rng::from_seed(2);
  float row[kTransitionWidth];
  std::vector<int64_t> scratch((size_t)a.plan.sizes.y_capacity);
  for (int i = 0; i < 3000; ++i) {
    rollout_row(f->rows, rng, i % 3 == 0, row);
    aligner_push_rollout(a, row, rng.uniform_double() < 0.1 ? 10.0 : 1.0);
    if (i % 997 == 0 || i == 2999) {
      aligner_recompute_linear_term(a, scratch.data());
      for (int64_t y = 0; y < aligner_active_rows(a); ++y) {
        ASSERT_EQ(a.state.linear_term_fixed[y], scratch[(size_t)y]) << "push " << i << " row " << y;
        ASSERT_EQ(a.state.linear_term[y], (double)scratch[(size_t)y] * 0x1.0p-40);
      }
      ASSERT_EQ(a.state.rollout_self_term_fixed[0], aligner_recompute_self_term(a)) << "push " << i;
    }
  }
  EXPECT_EQ(a.state.ring_size[0], 400);
  EXPECT_EQ(a.state.rollout_rows_seen[0], 3000);
  EXPECT_EQ(a.state.rows_truncated[0], 0);
}

// The ring's groups (D83) are derived, not state: a restored aligner must
// rebuild them from the ring it was given, or the self term's next updates
// miss the rows already there. A second aligner gets a copy of the first's
// state mid-run (a full, wrapped ring of repeated rows in both weights),
// then both take the same pushes.
TEST(Aligner, RestoredRingGroupsContinueTheSelfTermExactly) {
  AlignConfig config;
  config.ring_capacity = 200;
  config.reward_boost = 10.0;
  auto original = make(config, align_test::gridworld_rows(1, 2));
  auto restored = make(config, align_test::gridworld_rows(1, 2));
  Rng rng = Rng::from_seed(12);
  float row[kTransitionWidth];
  auto push_both = [&](bool both) {
    rollout_row(original->rows, rng, false, row);
    const double weight = rng.uniform_double() < 0.2 ? 10.0 : 1.0;
    aligner_push_rollout(original->aligner, row, weight);
    if (both) aligner_push_rollout(restored->aligner, row, weight);
  };
  for (int i = 0; i < 500; ++i) push_both(false);
  testing_state::copy_state(original->aligner.state, restored->aligner.state);
  ASSERT_TRUE(aligner_after_restore(restored->aligner).is_ok());
  for (int i = 0; i < 300; ++i) {
    push_both(true);
    ASSERT_EQ(restored->aligner.state.rollout_self_term_fixed[0], original->aligner.state.rollout_self_term_fixed[0])
        << "push " << i;
  }
  EXPECT_EQ(restored->aligner.state.rollout_self_term_fixed[0], aligner_recompute_self_term(restored->aligner));
  // A restored ring row that is not finite has no grid cell: refused, not used.
  restored->aligner.state.ring_rows[3] = std::numeric_limits<float>::quiet_NaN();
  const Status refused = aligner_after_restore(restored->aligner);
  EXPECT_FALSE(refused.is_ok());
  EXPECT_NE(std::string(refused.message()).find("non-finite"), std::string::npos) << refused.message();
}

// With truncation 0 the sparse aligner holds the same matrices as the dense
// reference, so K_YY p, the gradient, L and whole steps must agree, for
// projected Adam and for the fixed step (the run's optimiser, D76).
void expect_sparse_equals_dense(AlignOptimizer optimizer) {
  AlignConfig config;
  config.truncation = 0.0;
  config.ring_capacity = 30;
  config.iterations = 4;
  config.lengthscale = 1.5;
  config.reward_boost = 2.0;
  config.optimizer = optimizer;
  std::vector<float> rows = align_test::gridworld_rows(1, 1);  // 3 * 3 * 4 * 3 = 108 rows
  auto f = make(config, rows);
  Aligner& a = f->aligner;
  DenseAligner<double> dense;
  AlignConfig dense_config = f->config;
  dense.init(dense_config, rows.data());
  const int64_t m = a.dataset_count;
  EXPECT_EQ(a.plan.dataset_nnz, m * m);
  Rng rng = Rng::from_seed(3);
  float row[kTransitionWidth];
  double moved = 0.0;
  for (int step = 0; step < 60; ++step) {
    rollout_row(rows, rng, true, row);
    const double weight = step % 4 == 0 ? 2.0 : 1.0;
    aligner_push_rollout(a, row, weight);
    dense.push(row, weight);
    aligner_step(a);
    dense.step();
    for (int64_t i = 0; i < m; ++i) {
      ASSERT_NEAR(a.state.linear_term[i], dense.linear_term()(i), 1e-10) << "step " << step;
      ASSERT_NEAR(a.state.priorities[i], dense.priorities()(i), 1e-9) << "step " << step << " row " << i;
      moved = std::max(moved, std::fabs(a.state.priorities[i] - 1.0));
    }
  }
  EXPECT_GT(moved, 0.05) << "the steps must move p away from uniform for the comparison to mean anything";
  // K_YY p and the gradient at the final p.
  aligner_compute_gradient(a);
  dense.set_priorities(dense.priorities());
  const Eigen::VectorXd p = Eigen::Map<const Eigen::VectorXd>(a.state.priorities, m);
  const Eigen::VectorXd kp = dense.kyy() * p;
  const Eigen::VectorXd b = dense.compute_linear_term();
  for (int64_t i = 0; i < m; ++i) {
    EXPECT_NEAR(a.product[i], kp(i), 1e-10 * std::max(1.0, std::fabs(kp(i))));
    EXPECT_NEAR(a.gradient[i], 2.0 * (kp(i) - b(i)), 1e-9);
  }
  EXPECT_NEAR(aligner_mmd(a, false), dense.objective(p), 1e-6 * std::fabs(dense.objective(p)));
}

TEST(Aligner, SparseEqualsDenseWithoutTruncation) { expect_sparse_equals_dense(AlignOptimizer::kAdam); }
TEST(Aligner, SparseEqualsDenseWithoutTruncationPgd) { expect_sparse_equals_dense(AlignOptimizer::kPgd); }

// §4.3.4: an equality kernel (here a lengthscale so small that distinct
// lattice rows have k < tau) and unique rows make K_YY = I, so
// p* = K_XY^T p_pi is the visit frequency of each row in X (Eq. 4.7).
TEST(Aligner, LimitingCaseRecoversVisitFrequencies) {
  AlignConfig config;
  config.lengthscale = 0.05;
  config.truncation = 1e-3;
  config.ring_capacity = 200;
  config.capacity_sum = 200.0;   // C = N, so p* itself is feasible
  config.learning_rate_fixed = 0.05;
  config.iterations = 50;
  std::vector<float> rows = align_test::gridworld_rows(1, 1);
  auto f = make(config, rows);
  Aligner& a = f->aligner;
  EXPECT_EQ(a.plan.dataset_nnz, a.dataset_count);  // identity
  const int64_t m = a.dataset_count;
  std::vector<double> frequency((size_t)m, 0.0);
  Rng rng = Rng::from_seed(4);
  for (int n = 0; n < 200; ++n) {
    // Visits concentrate on the first 20 rows, unevenly.
    const int64_t i = (int64_t)rng.uniform_u64(1 + rng.uniform_u64(20));
    aligner_push_rollout(a, rows.data() + i * kTransitionWidth, 1.0);
    frequency[(size_t)i] += 1.0;
  }
  std::vector<double> p_star((size_t)m);
  Status status = aligner_unconstrained_optimum(a, 0.0, p_star.data());
  ASSERT_TRUE(status.is_ok()) << status.message();
  for (int64_t i = 0; i < m; ++i) EXPECT_NEAR(p_star[(size_t)i], frequency[(size_t)i], 1e-9);
  // Projected gradient descent reaches the same point (p* is feasible here).
  for (int s = 0; s < 40; ++s) aligner_step(a);
  for (int64_t i = 0; i < m; ++i) EXPECT_NEAR(a.state.priorities[i], frequency[(size_t)i], 0.05) << "row " << i;
  EXPECT_LT(aligner_mmd(a, true), 1e-5);
}

TEST(Aligner, UnconstrainedOptimumSolvesTheRidgeSystem) {
  AlignConfig config;
  config.ring_capacity = 100;
  auto f = make(config, small_rows());
  Aligner& a = f->aligner;
  Rng rng = Rng::from_seed(9);
  float row[kTransitionWidth];
  for (int i = 0; i < 100; ++i) {
    rollout_row(f->rows, rng, true, row);
    aligner_push_rollout(a, row, 1.0);
  }
  bool inserted = false;
  const float ood[kTransitionWidth] = {2.0f, 2.0f, 0.0f, 2.0f, 3.0f, 2.0f, 0.0f};
  ASSERT_TRUE(aligner_add_ood(a, ood, &inserted).is_ok());
  ASSERT_TRUE(inserted);
  const int64_t n = aligner_active_rows(a);
  std::vector<double> p_star((size_t)n);
  const double ridge = 1e-6;
  Status status = aligner_unconstrained_optimum(a, ridge, p_star.data());
  ASSERT_TRUE(status.is_ok()) << status.message();
  // Residual of (K_YY + ridge I) p* = b, with K_YY applied through the aligner.
  for (int64_t i = 0; i < n; ++i) a.state.priorities[i] = p_star[(size_t)i];
  for (int64_t i = 0; i < n; ++i) a.state.support_rows[i] = (int32_t)i;
  a.state.support_size[0] = n;
  aligner_compute_product(a);
  double residual = 0.0, scale = 0.0;
  for (int64_t i = 0; i < n; ++i) {
    residual = std::max(residual, std::fabs(a.product[i] + ridge * p_star[(size_t)i] - a.state.linear_term[i]));
    scale = std::max(scale, std::fabs(a.state.linear_term[i]));
  }
  EXPECT_LT(residual, 1e-6 * scale);
}

TEST(Aligner, Algorithm5DeduplicatesAndExtendsInPlace) {
  AlignConfig config;
  config.lengthscale = 1.0;  // the kernel values below are for l = 1
  config.ring_capacity = 50;
  config.ood_capacity = 2;
  config.gamma_dup = 0.05;
  auto f = make(config, small_rows());
  Aligner& a = f->aligner;
  const int64_t m = a.dataset_count;
  const float z[kTransitionWidth] = {2.0f, 0.0f, -1.0f, 2.0f, 2.6f, 0.0f, -1.0f};
  // k(z, z') = exp(-0.1^2 / 2) = 0.995 >= 0.95: a near-duplicate.
  const float near[kTransitionWidth] = {2.0f, 0.0f, -1.0f, 2.0f, 2.7f, 0.0f, -1.0f};
  // k = exp(-1 / 2) = 0.61 < 0.95: distinct.
  const float distinct[kTransitionWidth] = {2.0f, 0.0f, -1.0f, 2.0f, 2.6f, 1.0f, -1.0f};
  const float third[kTransitionWidth] = {-2.0f, 0.0f, 1.0f, 2.0f, -2.6f, 0.0f, 1.0f};
  bool inserted = false;
  const int64_t nnz_before = aligner_kyy_nnz(a);
  ASSERT_TRUE(aligner_add_ood(a, z, &inserted).is_ok());
  EXPECT_TRUE(inserted);
  EXPECT_EQ(aligner_active_rows(a), m + 1);
  EXPECT_EQ(a.state.priorities[m], 0.0);  // Algorithm 5, line 4
  EXPECT_GT(aligner_kyy_nnz(a), nnz_before + 1);
  ASSERT_TRUE(aligner_add_ood(a, near, &inserted).is_ok());
  EXPECT_FALSE(inserted);
  EXPECT_EQ(a.state.ood_rejected[0], 1);
  ASSERT_TRUE(aligner_add_ood(a, distinct, &inserted).is_ok());
  EXPECT_TRUE(inserted);
  EXPECT_EQ(aligner_active_rows(a), m + 2);
  // Capacity honoured: a third distinct row is an error, nothing changes.
  const Status full = aligner_add_ood(a, third, &inserted);
  EXPECT_FALSE(full.is_ok());
  EXPECT_FALSE(inserted);
  EXPECT_EQ(aligner_active_rows(a), m + 2);
  // The stored K_YY (dataset block + extension) equals the kernel on Y.
  const int64_t n = aligner_active_rows(a);
  for (int64_t j = 0; j < n; ++j) {
    for (int64_t i = 0; i < n; ++i) a.state.priorities[i] = i == j ? 1.0 : 0.0;
    a.state.support_rows[0] = (int32_t)j;
    a.state.support_size[0] = 1;
    aligner_compute_product(a);  // column j of K_YY
    for (int64_t i = 0; i < n; ++i) {
      const double k = (double)(float)a.kernel.value(aligner_y_row(a, i), aligner_y_row(a, j));
      ASSERT_EQ(a.product[i], k) << i << "," << j;
    }
  }
  // The new column enters K(x, Y) for rollout rows arriving later.
  aligner_push_rollout(a, z, 1.0);
  EXPECT_DOUBLE_EQ(a.state.linear_term[m], 1.0);
  EXPECT_GT(a.state.linear_term[m + 1], 0.6);
}

TEST(Aligner, SamplingMatchesPriorities) {
  AlignConfig config;
  config.ring_capacity = 20;
  auto f = make(config, small_rows());
  Aligner& a = f->aligner;
  const int64_t m = a.dataset_count;
  // A sparse p with known masses, through the projection so the support and
  // the table are the engine's own.
  for (int64_t i = 0; i < m; ++i) a.state.priorities[i] = -1.0;
  const int kSupport = 12;
  double expected[kSupport];
  for (int k = 0; k < kSupport; ++k) {
    a.state.priorities[k * 23] = 100.0 + 1.0 * k;
  }
  aligner_project(a);
  aligner_build_sampling_table(a);
  ASSERT_EQ(a.state.support_size[0], kSupport);
  for (int k = 0; k < kSupport; ++k) expected[k] = a.state.priorities[k * 23] / aligner_capacity_sum(a);
  Rng rng = Rng::from_seed(6);
  const int32_t kDraws = 120000;
  std::vector<int64_t> draws((size_t)kDraws);
  aligner_sample(a, rng, kDraws, draws.data());
  std::vector<double> counts((size_t)m, 0.0);
  for (int64_t d : draws) counts[(size_t)d] += 1.0;
  double chi_square = 0.0;
  for (int k = 0; k < kSupport; ++k) {
    const double e = expected[k] * kDraws;
    chi_square += (counts[(size_t)(k * 23)] - e) * (counts[(size_t)(k * 23)] - e) / e;
  }
  double sampled_in_support = 0.0;
  for (int k = 0; k < kSupport; ++k) sampled_in_support += counts[(size_t)(k * 23)];
  EXPECT_EQ(sampled_in_support, kDraws);  // zero priority is never drawn
  // 11 degrees of freedom: P(chi2 > 40) < 1e-4.
  EXPECT_LT(chi_square, 40.0);
  // Deterministic given the RNG state.
  Rng again = Rng::from_seed(6);
  std::vector<int64_t> repeat((size_t)kDraws);
  aligner_sample(a, again, kDraws, repeat.data());
  EXPECT_EQ(draws, repeat);
}

// The floor inside the projection (D89) against a brute-force solution of
// the floored problem: p = max(in - t, l) with sum c_i p_i = C, t found by
// bisection, for random inputs, several floors, and row counts.
void expect_floored_projection(const std::vector<int32_t>* counts, double floor_share) {
  AlignConfig config;
  config.ring_capacity = 20;
  config.priority_floor = floor_share;
  config.projection = SimplexProjection::kMichelot;
  if (counts != nullptr) config.row_counts = counts->data();
  auto f = make(config, small_rows());
  Aligner& a = f->aligner;
  const int64_t m = a.dataset_count;
  Rng rng = Rng::from_seed(11);
  std::vector<double> in((size_t)m);
  for (int64_t i = 0; i < m; ++i) {
    // Most rows far below the threshold, some far above: the floor binds on many.
    in[(size_t)i] = rng.uniform_double() < 0.2 ? 5.0 * rng.uniform_double() : -3.0 * rng.uniform_double();
    a.state.priorities[i] = in[(size_t)i];
  }
  aligner_project(a);
  double weight = 0.0;
  for (int64_t i = 0; i < m; ++i) weight += aligner_row_weight(a, i);
  const double total = aligner_capacity_sum(a);
  const double l = floor_share * total / weight;
  auto mass_at = [&](double t) {
    double sum = 0.0;
    for (int64_t i = 0; i < m; ++i) sum += aligner_row_weight(a, i) * std::max(in[(size_t)i] - t, l);
    return sum;
  };
  double lo = -10.0, hi = 10.0;  // mass_at decreases in t
  for (int k = 0; k < 200; ++k) {
    const double mid = 0.5 * (lo + hi);
    (mass_at(mid) > total ? lo : hi) = mid;
  }
  double sum = 0.0;
  for (int64_t i = 0; i < m; ++i) {
    const double expected = std::max(in[(size_t)i] - 0.5 * (lo + hi), l);
    EXPECT_NEAR(a.state.priorities[i], expected, 1e-9 * total) << "row " << i << " floor " << floor_share;
    EXPECT_GE(a.state.priorities[i], l * (1.0 - 1e-12)) << "row " << i;
    sum += aligner_row_weight(a, i) * a.state.priorities[i];
  }
  EXPECT_NEAR(sum, total, 1e-9 * total);
  EXPECT_EQ(a.state.support_size[0], m);  // every row has mass
}

TEST(Aligner, PriorityFloorIsTheProjectionOntoTheFlooredSimplex) {
  for (double share : {0.1, 0.5, 0.9}) expect_floored_projection(nullptr, share);
  std::vector<int32_t> counts(300);
  for (size_t i = 0; i < counts.size(); ++i) counts[i] = 1 + (int32_t)(i % 4);
  for (double share : {0.1, 0.5}) expect_floored_projection(&counts, share);
}

TEST(Aligner, PriorityFloorOutsideItsRangeIsRefused) {
  for (double bad : {-0.1, 1.0, std::nan("")}) {
    AlignConfig config;
    config.dataset_rows = 300;
    config.priority_floor = bad;
    AlignPlan plan;
    const std::vector<float> rows = small_rows();
    const Status status = aligner_plan(config, rows.data(), &plan);
    ASSERT_FALSE(status.is_ok()) << bad;
    EXPECT_NE(std::string(status.message()).find("priority_floor"), std::string::npos) << status.message();
  }
}

TEST(Aligner, NormalisedMmdMatchesEquation37) {
  AlignConfig config;
  config.ring_capacity = 40;
  config.iterations = 2;
  config.reward_boost = 2.0;
  auto f = make(config, small_rows());
  Aligner& a = f->aligner;
  Rng rng = Rng::from_seed(8);
  float row[kTransitionWidth];
  for (int i = 0; i < 60; ++i) {
    rollout_row(f->rows, rng, true, row);
    aligner_push_rollout(a, row, i % 3 == 0 ? 2.0 : 1.0);
    aligner_step(a);
  }
  // Eq. 3.7 by brute force with normalised weights.
  const int64_t m = aligner_active_rows(a);
  double p_sum = 0.0, w_sum = 0.0;
  for (int64_t i = 0; i < m; ++i) p_sum += a.state.priorities[i];
  std::vector<int64_t> slots;
  for (int64_t i = 0; i < a.state.ring_size[0]; ++i) slots.push_back((a.state.ring_head[0] + i) % 40);
  for (int64_t s : slots) w_sum += a.state.ring_weights[s];
  double xx = 0.0, yy = 0.0, xy = 0.0;
  for (int64_t s : slots) {
    for (int64_t t : slots) {
      xx += a.state.ring_weights[s] * a.state.ring_weights[t] *
            a.kernel.value(a.state.ring_rows + s * 7, a.state.ring_rows + t * 7);
    }
    for (int64_t j = 0; j < m; ++j) {
      xy += a.state.ring_weights[s] * a.state.priorities[j] *
            (double)(float)a.kernel.value(a.state.ring_rows + s * 7, aligner_y_row(a, j));
    }
  }
  for (int64_t i = 0; i < m; ++i) {
    for (int64_t j = 0; j < m; ++j) {
      yy += a.state.priorities[i] * a.state.priorities[j] *
            (double)(float)a.kernel.value(aligner_y_row(a, i), aligner_y_row(a, j));
    }
  }
  const double expected = xx / (w_sum * w_sum) + yy / (p_sum * p_sum) - 2.0 * xy / (w_sum * p_sum);
  EXPECT_NEAR(aligner_mmd(a, true), expected, 1e-6 * std::max(1e-3, std::fabs(expected)));
  EXPECT_GE(aligner_mmd(a, true), -1e-9);
}

TEST(Aligner, NoHeapAllocationsPerStep) {
  AlignConfig config;
  config.ring_capacity = 300;
  config.ood_capacity = 8;
  config.tolerance = 1e-9;
  auto f = make(config, align_test::gridworld_rows(2, 4));
  Aligner& a = f->aligner;
  Rng rng = Rng::from_seed(10);
  float row[kTransitionWidth];
  int64_t batch[32];
  HeapCounterScope scope;
  for (int i = 0; i < 700; ++i) {
    rollout_row(f->rows, rng, i % 2 == 0, row);
    aligner_push_rollout(a, row, 1.0);
    if (i % 100 == 0) {
      row[4] += 0.5f;
      bool inserted = false;
      const Status status = aligner_add_ood(a, row, &inserted);
      ASSERT_TRUE(status.is_ok());
    }
    aligner_step(a);
    aligner_sample(a, rng, 32, batch);
    if (i % 200 == 0) (void)aligner_mmd(a, true);
  }
  EXPECT_NO_HEAP_ALLOCATIONS(scope);
  EXPECT_TRUE(aligner_after_restore(a).is_ok());
}

// Figure 6.8: realigning from the previous optimum (warm start, §4.3.5) needs
// fewer iterations to reach a tolerance than restarting from uniform p.
TEST(Aligner, WarmStartNeedsFewerIterations) {
  AlignConfig config;
  config.ring_capacity = 2000;
  config.iterations = 300;
  config.tolerance = 1e-3;
  config.learning_rate_fixed = 0.02;
  config.optimizer = AlignOptimizer::kAdam;  // the cold start resets Adam's moments below
  std::vector<float> rows = align_test::gridworld_rows(2, 4);
  auto warm = make(config, rows);
  auto cold = make(config, rows);
  Rng rng = Rng::from_seed(12);
  float row[kTransitionWidth];
  // A random walk over the first 600 lattice rows: consecutive windows of X
  // overlap, as consecutive rollout windows do (§4.3.5).
  int64_t at = 0;
  const int64_t m = warm->aligner.dataset_count;
  int64_t warm_total = 0, cold_total = 0;
  std::printf("| optimisation | iterations (uniform p0) | iterations (moving p0) |\n|---|---|---|\n");
  for (int opt = 0; opt < 10; ++opt) {
    for (int k = 0; k < 200; ++k) {
      at = (at + 1 + (int64_t)rng.uniform_u64(5)) % 600;
      for (int d = 0; d < kTransitionWidth; ++d) row[d] = rows[(size_t)(at * kTransitionWidth + d)];
      aligner_push_rollout(warm->aligner, row, 1.0);
      aligner_push_rollout(cold->aligner, row, 1.0);
    }
    // Cold: p and the Adam moments back to the uniform start.
    Aligner& c = cold->aligner;
    for (int64_t i = 0; i < m; ++i) {
      c.state.priorities[i] = 1.0;
      c.state.support_rows[i] = (int32_t)i;
      c.state.adam_first_moment[i] = 0.0;
      c.state.adam_second_moment[i] = 0.0;
    }
    c.state.support_size[0] = m;
    c.state.adam_beta_powers[0] = c.state.adam_beta_powers[1] = 1.0;
    const AlignStepStats w = aligner_step(warm->aligner);
    const AlignStepStats s = aligner_step(c);
    std::printf("| %d | %d | %d |\n", opt + 1, s.iterations_run, w.iterations_run);
    if (opt > 0) {
      warm_total += w.iterations_run;
      cold_total += s.iterations_run;
    }
  }
  EXPECT_LT(warm_total * 2, cold_total);
}

}  // namespace
}  // namespace maorl

namespace maorl {
namespace {

// docs/decisions.md D20: the truncation's effect on p, against the untruncated kernel.
TEST(Aligner, TruncationBarelyChangesPriorities) {
  std::vector<float> rows = align_test::gridworld_rows(2, 2);  // 900 rows
  std::printf("| truncation | total variation of p/C vs tau = 0 | K_YY nnz | normalised MMD |\n|---|---|---|---|\n");
  AlignConfig config;
  config.ring_capacity = 1000;
  config.iterations = 3;
  config.truncation = 0.0;
  auto exact = make(config, rows);
  const double truncations[] = {1e-4, 1e-3, 1e-2};
  std::vector<std::unique_ptr<Fixture>> truncated;
  for (double t : truncations) {
    config.truncation = t;
    truncated.push_back(make(config, rows));
  }
  Rng rng = Rng::from_seed(21);
  float row[kTransitionWidth];
  int64_t at = 0;
  const int64_t m = exact->aligner.dataset_count;
  for (int step = 0; step < 400; ++step) {
    at = (at + 1 + (int64_t)rng.uniform_u64(3)) % 300;  // a walk over a third of the rows
    for (int d = 0; d < kTransitionWidth; ++d) row[d] = rows[(size_t)(at * kTransitionWidth + d)];
    aligner_push_rollout(exact->aligner, row, 1.0);
    aligner_step(exact->aligner);
    for (auto& f : truncated) {
      aligner_push_rollout(f->aligner, row, 1.0);
      aligner_step(f->aligner);
    }
  }
  std::printf("| 0 | 0 | %lld | %.5f |\n", (long long)aligner_kyy_nnz(exact->aligner), aligner_mmd(exact->aligner, true));
  for (size_t k = 0; k < truncated.size(); ++k) {
    Aligner& a = truncated[k]->aligner;
    double tv = 0.0;
    for (int64_t i = 0; i < m; ++i) tv += std::fabs(a.state.priorities[i] - exact->aligner.state.priorities[i]);
    tv *= 0.5 / aligner_capacity_sum(a);
    std::printf("| %g | %.5f | %lld | %.5f |\n", truncations[k], tv, (long long)aligner_kyy_nnz(a), aligner_mmd(a, true));
    if (truncations[k] <= 1e-3) {
      EXPECT_LT(tv, 0.02);
    }
  }
}

}  // namespace
}  // namespace maorl

namespace maorl {
namespace {

// K_YY p from the compact copies against the float CSR's scatter, an
// independent computation of the same sums. Without a palette the product
// reads the sliced copy and adds the same terms in the same order: bit for
// bit. With one it reads the grouped copy (D75), which sums each row per
// kernel value first: every term here is positive, so the two differ by at
// most a few roundings of the row's sum (1e-14 relative); a missing, extra
// or wrong term moves an output by at least 1e-3 * 0.1 of a sum below 40.
void expect_compact_product_equals_csr(Aligner& a, Rng& rng) {
  const int64_t n = aligner_active_rows(a);
  int64_t count = 0;
  for (int64_t i = 0; i < n; ++i) {
    const bool in_support = rng.uniform_double() < 0.4;
    a.state.priorities[i] = in_support ? 0.1 + rng.uniform_double() : 0.0;
    if (in_support) a.state.support_rows[count++] = (int32_t)i;
  }
  a.state.support_size[0] = count;
  a.config.compact_product = false;
  aligner_compute_product(a);
  std::vector<double> csr(a.product, a.product + n);
  a.config.compact_product = true;
  aligner_compute_product(a);
  for (int64_t i = 0; i < n; ++i) {
    if (a.plan.kyy_grouped) {
      ASSERT_LE(std::fabs(a.product[i] - csr[(size_t)i]), 1e-14 * std::fabs(csr[(size_t)i])) << "row " << i;
    } else {
      ASSERT_EQ(a.product[i], csr[(size_t)i]) << "row " << i;
    }
  }
}

TEST(AlignerSpeed, CompactProductEqualsFloatCsr) {
  AlignConfig config;
  config.ood_capacity = 4;
  auto lattice = make(config, align_test::gridworld_rows(2, 4));
  Aligner& a = lattice->aligner;
  // Lattice rows have integer squared distances: a handful of kernel values.
  EXPECT_GT(a.plan.kyy_palette_size, 0);
  EXPECT_LE(a.plan.kyy_palette_size, 14);
  EXPECT_EQ(a.plan.kyy_segment_count, a.dataset_count);
  EXPECT_TRUE(a.plan.kyy_grouped);  // a palette this small: the grouped copy
  bool inserted = false;
  const float ood[kTransitionWidth] = {1.5f, 0.5f, 0.0f, 2.0f, 2.5f, 0.5f, 0.0f};
  ASSERT_TRUE(aligner_add_ood(a, ood, &inserted).is_ok());
  ASSERT_TRUE(inserted);
  Rng rng = Rng::from_seed(31);
  expect_compact_product_equals_csr(a, rng);
  // Off-lattice rows: every value distinct, so no palette (floats are read).
  std::vector<float> rows = align_test::gridworld_rows(2, 3);
  for (size_t i = 0; i < rows.size(); ++i) rows[i] += (float)(0.01 * rng.normal());
  auto jittered = make(config, rows);
  EXPECT_EQ(jittered->plan.kyy_palette_size, 0);
  EXPECT_FALSE(jittered->plan.kyy_grouped);
  expect_compact_product_equals_csr(jittered->aligner, rng);
}

// A row whose columns span 2^16 or more is split into segments, each with
// its own base: rows k and k + 65536 are identical (k < 100), so those rows
// hold columns {k, k + 65536} and need two segments.
TEST(AlignerSpeed, WideRowsAreSplitIntoSegments) {
  constexpr int64_t kPeriod = 65536;
  constexpr int64_t kDuplicates = 100;
  std::vector<float> rows;
  for (int64_t k = 0; k < kPeriod + kDuplicates; ++k) {
    const int64_t j = k % kPeriod;
    const float row[kTransitionWidth] = {(float)(j % 256) * 10.0f, (float)(j / 256) * 10.0f, 0, 0, 0, 0, 0};
    rows.insert(rows.end(), row, row + kTransitionWidth);
  }
  AlignConfig config;
  config.ring_capacity = 8;
  auto f = make(config, rows);
  EXPECT_EQ(f->plan.dataset_nnz, kPeriod + 3 * kDuplicates);
  EXPECT_EQ(f->plan.kyy_segment_count, kPeriod + 3 * kDuplicates);
  Rng rng = Rng::from_seed(32);
  expect_compact_product_equals_csr(f->aligner, rng);
  for (int64_t k = 0; k < kDuplicates; ++k) EXPECT_EQ(f->aligner.product[k], f->aligner.product[k + kPeriod]);
  // The sliced copy reads the chunks of those rows from their segments (a
  // 16-bit offset cannot span them) and every other chunk from its slices.
  const int64_t chunks = (f->config.dataset_rows + kAlignSliceLanes - 1) / kAlignSliceLanes;
  int64_t unsliced = 0;
  for (int64_t c = 0; c < chunks; ++c) unsliced += f->aligner.kyy_chunk_base[c] < 0 ? 1 : 0;
  EXPECT_EQ(unsliced, 2 * ((kDuplicates + kAlignSliceLanes - 1) / kAlignSliceLanes));
}

// The gather-form product over the sliced copy (off-lattice rows, no
// palette) and over the grouped copy (lattice rows, D75), for every length
// of the last chunk (M mod 8 = 0 .. 7, its missing lanes padded) and for
// single rows: against the float CSR's scatter (bit for bit for the sliced
// copy, 1e-14 relative for the grouped one).
TEST(AlignerSpeed, SlicedProductEqualsFloatCsrForEveryChunkFill) {
  Rng rng = Rng::from_seed(34);
  for (bool jitter : {false, true}) {
    // Off-lattice rows have hundreds of distinct kernel values (no palette)
    // once M is a few hundred; lattice rows need a few thousand for groups
    // long enough to be used. Every fill of the last chunk, from the first
    // rows of the larger set.
    const std::vector<float> all = align_test::gridworld_rows(2, jitter ? 2 : 3);
    const int64_t top = jitter ? 300 : (int64_t)all.size() / kTransitionWidth;
    for (int64_t m = top - 7; m <= top; ++m) {
      std::vector<float> rows(all.begin(), all.begin() + m * kTransitionWidth);
      if (jitter) {
        for (float& value : rows) value += (float)(0.01 * rng.normal());
      }
      AlignConfig config;
      config.ood_capacity = 2;
      config.ring_capacity = 8;
      auto f = make(config, rows);
      Aligner& a = f->aligner;
      EXPECT_EQ(a.plan.kyy_grouped, !jitter) << m;
      const int64_t entries = jitter ? a.plan.kyy_chunk_entries : a.plan.kyy_group_entries;
      EXPECT_GT(entries, 0) << m;
      EXPECT_EQ(entries % kAlignSliceLanes, 0) << m;
      expect_compact_product_equals_csr(a, rng);
      bool inserted = false;
      float ood[kTransitionWidth];
      std::copy(rows.begin(), rows.begin() + kTransitionWidth, ood);
      ood[4] += 0.3f;
      ASSERT_TRUE(aligner_add_ood(a, ood, &inserted).is_ok());
      ASSERT_TRUE(inserted);
      expect_compact_product_equals_csr(a, rng);
    }
  }
}

// aligner_step fuses the gradient with Adam; the public two-pass functions
// (aligner_compute_gradient, aligner_adam_update, aligner_project) are its
// reference: after every step, p, the moments and the support are the same
// bits, with OOD rows in Y (their extension terms follow the gather).
TEST(AlignerSpeed, StepEqualsTheTwoPassReference) {
  AlignConfig config;
  config.ood_capacity = 8;
  config.ring_capacity = 200;
  config.optimizer = AlignOptimizer::kAdam;  // the two-pass reference below is Adam's
  const std::vector<float> rows = align_test::gridworld_rows(2, 3);
  auto fused = make(config, rows);
  auto reference = make(config, rows);
  Rng rng = Rng::from_seed(35);
  for (int step = 0; step < 40; ++step) {
    float row[kTransitionWidth];
    rollout_row(rows, rng, step % 3 == 0, row);
    for (auto* f : {fused.get(), reference.get()}) {
      aligner_push_rollout(f->aligner, row, 1.0);
      if (step % 10 == 5) {
        bool inserted = false;
        ASSERT_TRUE(aligner_add_ood(f->aligner, row, &inserted).is_ok());
      }
    }
    aligner_step(fused->aligner);
    Aligner& r = reference->aligner;
    const double rate = aligner_learning_rate(r);
    for (int32_t it = 0; it < config.iterations; ++it) {
      aligner_compute_gradient(r);
      aligner_adam_update(r, rate);
      aligner_project(r);
    }
    const Aligner& a = fused->aligner;
    const int64_t n = aligner_active_rows(a);
    ASSERT_EQ(n, aligner_active_rows(r));
    for (int64_t i = 0; i < n; ++i) {
      ASSERT_EQ(a.state.priorities[i], r.state.priorities[i]) << "step " << step << " row " << i;
      ASSERT_EQ(a.state.adam_first_moment[i], r.state.adam_first_moment[i]) << "step " << step << " row " << i;
      ASSERT_EQ(a.state.adam_second_moment[i], r.state.adam_second_moment[i]) << "step " << step << " row " << i;
    }
    ASSERT_EQ(a.state.support_size[0], r.state.support_size[0]);
    for (int64_t k = 0; k < a.state.support_size[0]; ++k) ASSERT_EQ(a.state.support_rows[k], r.state.support_rows[k]);
  }
  EXPECT_GT(fused->aligner.state.ood_count[0], 0);
}

// The vectorised Adam update equals the scalar formula of Eq. 4.4 bit for bit.
TEST(AlignerSpeed, AdamUpdateEqualsScalarFormula) {
  AlignConfig config;
  auto f = make(config, small_rows());
  Aligner& a = f->aligner;
  const int64_t n = aligner_active_rows(a);
  Rng rng = Rng::from_seed(33);
  for (int round = 0; round < 3; ++round) {
    for (int64_t i = 0; i < n; ++i) a.gradient[i] = rng.normal() * (i % 3 == 0 ? 1e-6 : 1.0);
    std::vector<double> p(a.state.priorities, a.state.priorities + n);
    std::vector<double> m(a.state.adam_first_moment, a.state.adam_first_moment + n);
    std::vector<double> v(a.state.adam_second_moment, a.state.adam_second_moment + n);
    const double c1 = 1.0 / (1.0 - a.state.adam_beta_powers[0] * config.adam_beta1);
    const double c2 = 1.0 / (1.0 - a.state.adam_beta_powers[1] * config.adam_beta2);
    const double lr = 0.01;
    aligner_adam_update(a, lr);
    for (int64_t i = 0; i < n; ++i) {
      const double g = a.gradient[i];
      const double mi = config.adam_beta1 * m[(size_t)i] + (1.0 - config.adam_beta1) * g;
      const double vi = config.adam_beta2 * v[(size_t)i] + (1.0 - config.adam_beta2) * g * g;
      const double pi = p[(size_t)i] - lr * (mi * c1) / (std::sqrt(vi * c2) + config.adam_epsilon);
      ASSERT_EQ(a.state.adam_first_moment[i], mi);
      ASSERT_EQ(a.state.adam_second_moment[i], vi);
      ASSERT_EQ(a.state.priorities[i], pi) << "round " << round << " row " << i;
    }
  }
}

// Michelot's projection against Condat's and the sort (1e-12 of C), feasible,
// on random and adversarial inputs.
TEST(AlignerSpeed, MichelotProjectionAgreesWithCondatAndSort) {
  Rng rng = Rng::from_seed(34);
  auto check = [](const std::vector<double>& y, double total) {
    const int64_t n = (int64_t)y.size();
    std::vector<double> scratch((size_t)simplex_condat_scratch_count(n));
    std::vector<double> sort((size_t)n), condat((size_t)n), michelot((size_t)n);
    simplex_project_sort(y.data(), n, total, scratch.data(), sort.data());
    simplex_project_condat(y.data(), n, total, scratch.data(), condat.data());
    simplex_project_michelot(y.data(), n, total, scratch.data(), michelot.data());
    double sum = 0.0;
    for (int64_t i = 0; i < n; ++i) {
      ASSERT_GE(michelot[(size_t)i], 0.0);
      sum += michelot[(size_t)i];
      ASSERT_LE(std::fabs(michelot[(size_t)i] - sort[(size_t)i]), 1e-12 * total) << "element " << i << " of " << n;
      ASSERT_LE(std::fabs(michelot[(size_t)i] - condat[(size_t)i]), 1e-12 * total) << "element " << i << " of " << n;
    }
    ASSERT_NEAR(sum, total, 1e-11 * std::max(1.0, total));
  };
  for (int trial = 0; trial < 300; ++trial) {
    const int64_t n = 1 + (int64_t)rng.uniform_u64(3000);
    const double scale = std::pow(10.0, -3.0 + 6.0 * rng.uniform_double());
    std::vector<double> y((size_t)n);
    for (double& v : y) v = scale * rng.normal();
    check(y, scale * (0.5 + (double)n * rng.uniform_double()));
  }
  check(std::vector<double>(50, 2.0), 7.0);                // all tied
  check(std::vector<double>(20, -5.0), 3.0);               // all negative
  check({0.25, 0.25, 0.5}, 1.0);                           // already feasible
  check({3.0}, 1.0);                                       // one element
  check({1.0, 2.0, 3.0}, 1e-6);                            // tiny C
  check({1e6, -1e6, 3.0, 2.0}, 1e12);                      // huge C
  std::vector<double> levels(5000);
  for (size_t i = 0; i < levels.size(); ++i) levels[i] = (double)(i % 7);
  check(levels, 1234.0);
}

// Priorities after a gradient step, as the projection sees them: positive
// values near 1, plus a few negative ones in odd trials.
static std::vector<double> stepped_priorities(Rng& rng, int64_t n, int trial) {
  std::vector<double> y((size_t)n);
  for (double& v : y) v = 1.0 + 0.3 * rng.normal();
  if (trial % 2 == 1) {
    for (int64_t k = 0; k < 1 + n / 50; ++k) y[(size_t)rng.uniform_u64((uint64_t)n)] = -rng.uniform_double();
  }
  return y;
}

// The capacity for a trial (2, 1 or 0.2 per copy) and whether every value is
// above Michelot's first bound (sum c y - C) / sum c, i.e. its early return.
static double trial_capacity(int trial, double copies) { return copies * (trial % 4 == 0 ? 2.0 : trial % 4 == 1 ? 1.0 : 0.2); }

static bool above_first_bound(const std::vector<double>& y, const std::vector<double>& c, double total) {
  double sum = 0.0, weight = 0.0, low = y[0];
  for (size_t i = 0; i < y.size(); ++i) {
    sum += c[i] * y[i];
    weight += c[i];
    low = std::min(low, y[i]);
  }
  return low > (sum - total) / weight;
}

// The three thresholds are one canonical value (align/simplex.cpp: the final
// set summed in index order in four lanes), so they agree bit for bit, both
// when every value is above Michelot's first bound (its early return, D78)
// and when some are not (its passes).
TEST(AlignerSpeed, MichelotThresholdIsTheCanonicalOneBitForBit) {
  Rng rng = Rng::from_seed(35);
  int64_t early = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const int64_t n = 1 + (int64_t)rng.uniform_u64(5000);
    const std::vector<double> y = stepped_priorities(rng, n, trial);
    const double total = trial_capacity(trial, (double)n);
    early += above_first_bound(y, std::vector<double>((size_t)n, 1.0), total) ? 1 : 0;
    std::vector<double> scratch((size_t)simplex_condat_scratch_count(n));
    const double by_michelot = simplex_threshold_michelot(y.data(), n, total, scratch.data());
    const double by_condat = simplex_threshold_condat(y.data(), n, total, scratch.data());
    const double by_sort = simplex_threshold_sort(y.data(), n, total, scratch.data());
    ASSERT_EQ(by_michelot, by_condat) << "trial " << trial << ", n " << n;
    ASSERT_EQ(by_michelot, by_sort) << "trial " << trial << ", n " << n;
  }
  // Both paths were taken.
  EXPECT_GE(early, 100);
  EXPECT_LT(early, 300);
}

// The same for the weighted thresholds (rows with multiplicities, D77): the
// sort and Michelot end in one canonical pass, so they agree bit for bit on
// both of Michelot's paths.
TEST(AlignerSpeed, WeightedMichelotThresholdIsTheCanonicalOneBitForBit) {
  Rng rng = Rng::from_seed(36);
  int64_t early = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const int64_t n = 1 + (int64_t)rng.uniform_u64(3000);
    const std::vector<double> y = stepped_priorities(rng, n, trial);
    std::vector<double> c((size_t)n);
    double copies = 0.0;
    for (double& count : c) {
      count = (double)(1 + rng.uniform_u64(trial % 3 == 0 ? 1 : 40));
      copies += count;
    }
    const double total = trial_capacity(trial, copies);
    early += above_first_bound(y, c, total) ? 1 : 0;
    std::vector<WeightedValue> scratch((size_t)n);
    const double by_michelot = simplex_threshold_weighted_michelot(y.data(), c.data(), n, total, scratch.data());
    const double by_sort = simplex_threshold_weighted_sort(y.data(), c.data(), n, total, scratch.data());
    ASSERT_EQ(by_michelot, by_sort) << "trial " << trial << ", n " << n;
  }
  EXPECT_GE(early, 100);
  EXPECT_LT(early, 300);
}

// A ring row pushed before an OOD row was added is evicted with exactly the
// entries it added (its kernel row is recomputed over the Y it saw), so b
// stays the from-scratch sum over the ring through OOD inserts and evictions.
TEST(AlignerSpeed, EvictionAcrossOodInsertsIsExact) {
  AlignConfig config;
  config.ring_capacity = 50;
  config.ood_capacity = 16;
  config.reward_boost = 2.0;
  auto f = make(config, align_test::gridworld_rows(2, 3));
  Aligner& a = f->aligner;
  Rng rng = Rng::from_seed(35);
  float row[kTransitionWidth];
  std::vector<int64_t> scratch((size_t)a.plan.sizes.y_capacity);
  for (int i = 0; i < 400; ++i) {
    rollout_row(f->rows, rng, i % 2 == 0, row);
    aligner_push_rollout(a, row, i % 7 == 0 ? 2.0 : 1.0);
    if (i % 25 == 0) {
      row[4] += 0.4f;
      bool inserted = false;
      ASSERT_TRUE(aligner_add_ood(a, row, &inserted).is_ok());
    }
    aligner_recompute_linear_term(a, scratch.data());
    for (int64_t y = 0; y < aligner_active_rows(a); ++y) {
      ASSERT_EQ(a.state.linear_term_fixed[y], scratch[(size_t)y]) << "push " << i << " row " << y;
    }
    if (i % 50 == 49) {
      ASSERT_EQ(a.state.rollout_self_term_fixed[0], aligner_recompute_self_term(a)) << "push " << i;
    }
  }
  EXPECT_EQ(a.state.ood_count[0], 16);
  int64_t ood_sum = 0;
  for (int64_t o = 0; o < a.state.ood_count[0]; ++o) ood_sum += a.state.linear_term_fixed[a.dataset_count + o] != 0;
  EXPECT_GT(ood_sum, 0);  // later rollout rows do see the OOD columns
}

}  // namespace
}  // namespace maorl
