// The three optimisers of aligner_step (align.optimizer, docs/alignment.md
// "Optimisers") and the rollout-mass reading (align.rollout_mass), each
// against an independent dense computation in this file.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <numeric>
#include <vector>

#include "align/aligner.h"
#include "core/rng.h"
#include "test_align_data.h"
#include "test_align_fixture.h"

namespace maorl {
namespace {

using align_test::Fixture;
using align_test::make;

// The 300-row lattice x, y in [-2, 2] with one-step rows, and a rollout that
// lives in one corner, so the optimum is far from the uniform start.
std::unique_ptr<Fixture> corner_problem(AlignConfig config) {
  config.ring_capacity = 200;
  config.truncation = 0.0;  // dense K: the reference below sees the same matrix
  config.lengthscale = 0.8;
  config.reward_boost = 2.0;
  auto f = make(config, align_test::gridworld_rows(1, 2));
  Rng rng = Rng::from_seed(7);
  const int64_t m = f->config.dataset_rows;
  for (int pushed = 0; pushed < 150;) {
    const int64_t i = (int64_t)rng.uniform_u64((uint64_t)m);
    const float* row = f->rows.data() + i * kTransitionWidth;
    if (row[0] > 0.5f || row[1] > 0.5f) continue;
    aligner_push_rollout(f->aligner, row, pushed % 10 == 0 ? 2.0 : 1.0);
    ++pushed;
  }
  return f;
}

// The dense K_YY and b of the fixture, from the kernel formula (float-rounded
// like the aligner stores them) and the ring.
void dense_problem(const Fixture& f, std::vector<double>* k, std::vector<double>* b) {
  const Aligner& a = f.aligner;
  const int64_t m = aligner_active_rows(a);
  k->assign((size_t)(m * m), 0.0);
  b->assign((size_t)m, 0.0);
  const double inv = 1.0 / (2.0 * f.config.lengthscale * f.config.lengthscale);
  auto kernel = [&](const float* u, const float* v) {
    double d2 = 0.0;
    for (int d = 0; d < kTransitionWidth; ++d) d2 += ((double)u[d] - (double)v[d]) * ((double)u[d] - (double)v[d]);
    return (double)(float)std::exp(-d2 * inv);
  };
  for (int64_t i = 0; i < m; ++i) {
    for (int64_t j = 0; j < m; ++j) (*k)[(size_t)(i * m + j)] = kernel(aligner_y_row(a, i), aligner_y_row(a, j));
  }
  for (int64_t r = 0; r < a.state.ring_size[0]; ++r) {
    const int64_t slot = (a.state.ring_head[0] + r) % a.plan.sizes.ring_capacity;
    const float* x = a.state.ring_rows + slot * kTransitionWidth;
    for (int64_t j = 0; j < m; ++j) (*b)[(size_t)j] += a.state.ring_weights[slot] * kernel(x, aligner_y_row(a, j));
  }
}

double dense_objective(const std::vector<double>& k, const std::vector<double>& b, const std::vector<double>& p) {
  const size_t m = p.size();
  double value = 0.0;
  for (size_t i = 0; i < m; ++i) {
    double row = 0.0;
    for (size_t j = 0; j < m; ++j) row += k[i * m + j] * p[j];
    value += p[i] * row - 2.0 * b[i] * p[i];
  }
  return value;
}

// (K v)_i for the dense row-major K.
std::vector<double> dense_times(const std::vector<double>& k, const std::vector<double>& v) {
  const size_t m = v.size();
  std::vector<double> out(m);
  for (size_t i = 0; i < m; ++i) out[i] = std::inner_product(k.begin() + (long)(i * m), k.begin() + (long)((i + 1) * m), v.begin(), 0.0);
  return out;
}

// lambda_max of the dense symmetric K by power iteration.
double largest_eigenvalue(const std::vector<double>& k, size_t m, int iterations) {
  std::vector<double> v(m, 1.0);
  double lambda = 0.0;
  for (int it = 0; it < iterations; ++it) {
    const std::vector<double> w = dense_times(k, v);
    lambda = std::sqrt(std::inner_product(w.begin(), w.end(), w.begin(), 0.0));
    for (size_t i = 0; i < m; ++i) v[i] = w[i] / lambda;
  }
  return lambda;
}

// Sort-based Euclidean projection onto {p >= 0, sum p = total}, written here
// again so the reference shares no code with the engine.
std::vector<double> project(std::vector<double> v, double total) {
  std::vector<double> sorted = v;
  std::sort(sorted.begin(), sorted.end(), [](double l, double r) { return l > r; });
  double cumulative = 0.0, theta = 0.0;
  for (size_t i = 0; i < sorted.size(); ++i) {
    cumulative += sorted[i];
    const double t = (cumulative - total) / (double)(i + 1);
    if (i + 1 == sorted.size() || sorted[i + 1] <= t) {
      theta = t;
      break;
    }
  }
  for (double& x : v) x = std::max(0.0, x - theta);
  return v;
}

// The constrained optimum by many plain projected-gradient steps with the
// step 1 / (2 lambda_max), lambda_max by power iteration on the dense K.
std::vector<double> reference_optimum(const std::vector<double>& k, const std::vector<double>& b, double total) {
  const size_t m = b.size();
  const double step = 1.0 / (2.0 * largest_eigenvalue(k, m, 500));
  std::vector<double> p(m, total / (double)m), g(m);
  for (int it = 0; it < 40000; ++it) {
    const std::vector<double> kp = dense_times(k, p);
    for (size_t i = 0; i < m; ++i) g[i] = p[i] - step * 2.0 * (kp[i] - b[i]);
    p = project(g, total);
  }
  return p;
}

std::vector<double> priorities(const Aligner& a) {
  return std::vector<double>(a.state.priorities, a.state.priorities + aligner_active_rows(a));
}

TEST(AlignOptimizers, SolveReachesTheConstrainedOptimum) {
  AlignConfig config;
  config.optimizer = AlignOptimizer::kSolve;
  config.solve_iterations_max = 20000;
  config.tolerance = 1e-12;
  auto f = corner_problem(config);
  std::vector<double> k, b;
  dense_problem(*f, &k, &b);
  const double total = aligner_capacity_sum(f->aligner);
  const std::vector<double> optimum = reference_optimum(k, b, total);
  const AlignStepStats stats = aligner_step(f->aligner);
  EXPECT_GT(stats.iterations_run, 10);
  const double reached = dense_objective(k, b, priorities(f->aligner));
  const double best = dense_objective(k, b, optimum);
  // The objective without its constant p_pi^T K_XX p_pi is negative here;
  // compare the MMD values (objective + constant), which are >= 0.
  const double constant = aligner_rollout_self_term(f->aligner);
  EXPECT_NEAR(reached + constant, best + constant, 1e-4 * std::fabs(best + constant));
  // And the aligner's own objective agrees with the dense one.
  std::vector<double> p = priorities(f->aligner);
  EXPECT_NEAR(aligner_objective(f->aligner, p.data()), reached + constant, 1e-6 * std::fabs(reached + constant) + 1e-9);
}

TEST(AlignOptimizers, SolveStopsAtTheTolerance) {
  AlignConfig config;
  config.optimizer = AlignOptimizer::kSolve;
  config.solve_iterations_max = 20000;
  config.tolerance = 1e-3;
  auto loose = corner_problem(config);
  const AlignStepStats loose_stats = aligner_step(loose->aligner);
  EXPECT_LT(loose_stats.relative_change, 1e-3);
  config.tolerance = 1e-8;
  auto tight = corner_problem(config);
  const AlignStepStats tight_stats = aligner_step(tight->aligner);
  EXPECT_LT(loose_stats.iterations_run, tight_stats.iterations_run);
  config.solve_iterations_max = 3;
  auto capped = corner_problem(config);
  EXPECT_EQ(aligner_step(capped->aligner).iterations_run, 3);
}

TEST(AlignOptimizers, FixedStepIsSafeAndDescends) {
  AlignConfig config;
  config.optimizer = AlignOptimizer::kPgd;
  config.iterations = 1;
  auto f = corner_problem(config);
  std::vector<double> k, b;
  dense_problem(*f, &k, &b);
  // G bounds lambda_max(K): the step 1 / (2 G) is at most 1 / L.
  const size_t m = b.size();
  const double lambda = largest_eigenvalue(k, m, 300);
  EXPECT_LE(aligner_fixed_step(f->aligner), 1.0 / (2.0 * lambda) * (1.0 + 1e-9));
  // With a step at most 1 / L projected gradient never increases L(p).
  double previous = dense_objective(k, b, priorities(f->aligner));
  for (int step = 0; step < 50; ++step) {
    const std::vector<double> before = priorities(f->aligner);
    aligner_step(f->aligner);
    const std::vector<double> after = priorities(f->aligner);
    // One step is exactly P(p - eta * 2 (K p - b)) of the dense problem.
    std::vector<double> expected = dense_times(k, before);
    const double eta = aligner_fixed_step(f->aligner);
    for (size_t i = 0; i < m; ++i) expected[i] = before[i] - eta * 2.0 * (expected[i] - b[i]);
    expected = project(expected, aligner_capacity_sum(f->aligner));
    for (size_t i = 0; i < m; ++i) ASSERT_NEAR(after[i], expected[i], 1e-9 * aligner_capacity_sum(f->aligner)) << i;
    const double now = dense_objective(k, b, after);
    EXPECT_LE(now, previous + 1e-9 * std::fabs(previous));
    previous = now;
  }
}

TEST(AlignOptimizers, OodRowsRaiseTheGershgorinBound) {
  AlignConfig config;
  config.optimizer = AlignOptimizer::kPgd;
  config.ood_capacity = 4;
  config.truncation = 1e-3;
  auto f = make(config, align_test::gridworld_rows(1, 2));
  Aligner& a = f->aligner;
  const double before = a.state.kyy_row_abs_sum_max[0];
  // Row sums of the dataset block, recomputed here.
  double largest = 0.0;
  for (int64_t i = 0; i < f->config.dataset_rows; ++i) {
    double sum = 0.0;
    for (int64_t e = a.kyy_row_start[i]; e < a.kyy_row_start[i + 1]; ++e) sum += std::fabs((double)a.kyy_values[e]);
    largest = std::max(largest, sum);
  }
  EXPECT_EQ(before, largest);
  // An OOD row on top of a dataset row adds about 1 to that row's sum.
  float row[kTransitionWidth];
  std::copy(f->rows.begin(), f->rows.begin() + kTransitionWidth, row);
  row[4] += 0.05f;
  bool inserted = false;
  ASSERT_TRUE(aligner_add_ood(a, row, &inserted).is_ok());
  ASSERT_TRUE(inserted);
  EXPECT_GT(a.state.kyy_row_abs_sum[0], 1.5);
  EXPECT_GE(a.state.kyy_row_abs_sum_max[0], before);
  EXPECT_EQ(a.state.kyy_row_abs_sum_max[0],
            *std::max_element(a.state.kyy_row_abs_sum, a.state.kyy_row_abs_sum + aligner_active_rows(a)));
}

TEST(AlignOptimizers, MatchedRolloutMassSumsToC) {
  AlignConfig config;
  config.rollout_mass_match = true;
  auto f = corner_problem(config);
  Aligner& a = f->aligner;
  const double scale = aligner_rollout_mass_scale(a);
  const double weights = aligner_rollout_weight_sum(a);
  EXPECT_EQ(weights, 135.0 + 2.0 * 15.0);
  EXPECT_NEAR(scale * weights, aligner_capacity_sum(a), 1e-12 * aligner_capacity_sum(a));
  // The gradient is 2 (K p - s b): compare with the unscaled aligner.
  AlignConfig ones = config;
  ones.rollout_mass_match = false;
  auto g = corner_problem(ones);
  EXPECT_EQ(aligner_rollout_mass_scale(g->aligner), 1.0);
  aligner_compute_gradient(a);
  aligner_compute_gradient(g->aligner);
  const int64_t m = aligner_active_rows(a);
  for (int64_t i = 0; i < m; ++i) {
    const double expected = 2.0 * (a.product[i] - scale * a.state.linear_term[i]);
    ASSERT_EQ(a.gradient[i], expected) << i;
    ASSERT_EQ(g->aligner.gradient[i], 2.0 * (g->aligner.product[i] - g->aligner.state.linear_term[i])) << i;
  }
  // The normalised MMD (Eq. 3.7) does not depend on the scale; Eq. 4.1 does.
  EXPECT_NEAR(aligner_mmd(a, true), aligner_mmd(g->aligner, true), 1e-12);
  EXPECT_NE(aligner_mmd(a, false), aligner_mmd(g->aligner, false));
}

}  // namespace
}  // namespace maorl
