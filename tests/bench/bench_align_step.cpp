// The align step on v0-like data: the sparse aligner against the dense Eigen
// reference (same M, N), and each phase alone.
//
// Data: 2-step GridWorld-like rows on the lattice x, y in [-9, 9] (M = 12,996),
// N = 10,000 ring rows from a rollout that follows a fixed per-state action
// sequence 80% of the time and a random one otherwise (a policy concentrates
// its visits). 300 warm-up steps put p in its sparse steady state.
//
// Environment knobs (defaults in brackets): ALIGN_BENCH_RANDOM [0.2] the
// random-action fraction, ALIGN_BENCH_WARMUP [300] warm-up steps,
// ALIGN_BENCH_LENGTHSCALE [1], ALIGN_BENCH_TRUNCATION [1e-3], and
// ALIGN_BENCH_ITERATIONS [3] PGD iterations per step.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <memory>
#include <vector>

#include "align/aligner.h"
#include "align/dense_reference.h"
#include "align/simplex.h"
#include "core/hash.h"
#include "core/rng.h"
#include "../test_align_data.h"

namespace maorl {
namespace {

constexpr int kHalf = 9;
constexpr int kSequences = 9;

struct Rollout {
  std::vector<float> rows;
  int half = kHalf;
  Rng rng = Rng::from_seed(42);
  int x = 0, y = 0, dir = 0;
  double random_fraction = std::getenv("ALIGN_BENCH_RANDOM") ? std::atof(std::getenv("ALIGN_BENCH_RANDOM")) : 0.2;
  int64_t index(int sx, int sy, int sd, int seq) const {
    return ((((int64_t)(sy + half) * (2 * half + 1) + (sx + half)) * 4 + sd) * kSequences + seq);
  }
  // The next rollout row, and the state moves to its end.
  const float* next() {
    int seq = (int)(hash_bytes(&x, sizeof(x), (uint64_t)(y * 4 + dir + 100)) % kSequences);
    if (rng.uniform_double() < random_fraction) seq = (int)rng.uniform_u64(kSequences);
    const float* row = rows.data() + index(x, y, dir, seq) * kTransitionWidth;
    x = (int)row[4];
    y = (int)row[5];
    dir = (int)row[6] + 1;
    return row;
  }
};

struct SparseSetup {
  AlignConfig config;
  AlignPlan plan;
  Arena arena;
  Aligner aligner;
  Rollout rollout;
};

SparseSetup* sparse_setup(int half) {
  static SparseSetup* cache[16] = {};
  if (cache[half] != nullptr) return cache[half];
  auto* s = new SparseSetup();
  s->rollout.half = half;
  s->rollout.rows = align_test::gridworld_rows(2, half);
  s->config.dataset_rows = (int64_t)s->rollout.rows.size() / kTransitionWidth;
  s->config.ring_capacity = 10000;
  if (std::getenv("ALIGN_BENCH_LENGTHSCALE")) s->config.lengthscale = std::atof(std::getenv("ALIGN_BENCH_LENGTHSCALE"));
  if (std::getenv("ALIGN_BENCH_TRUNCATION")) s->config.truncation = std::atof(std::getenv("ALIGN_BENCH_TRUNCATION"));
  if (std::getenv("ALIGN_BENCH_ITERATIONS")) s->config.iterations = std::atoi(std::getenv("ALIGN_BENCH_ITERATIONS"));
  Status status = aligner_plan(s->config, s->rollout.rows.data(), &s->plan);
  MAORL_ASSERT(status.is_ok());
  status = s->arena.init("bench-align", s->plan.total_bytes + 4096);
  MAORL_ASSERT(status.is_ok());
  status = aligner_init(s->config, s->plan, s->rollout.rows.data(), s->arena, &s->aligner);
  MAORL_ASSERT(status.is_ok());
  for (int i = 0; i < 10000; ++i) aligner_push_rollout(s->aligner, s->rollout.next(), 1.0);
  const int warmup = std::getenv("ALIGN_BENCH_WARMUP") ? std::atoi(std::getenv("ALIGN_BENCH_WARMUP")) : 300;
  for (int i = 0; i < warmup; ++i) {
    aligner_push_rollout(s->aligner, s->rollout.next(), 1.0);
    aligner_step(s->aligner);
    if ((i + 1) % 500 == 0) {
      std::fprintf(stderr, "warm-up step %d: support %lld, lr %g, mmd %g\n", i + 1,
                   (long long)s->aligner.state.support_size[0], aligner_learning_rate(s->aligner),
                   aligner_mmd(s->aligner, true));
    }
  }
  std::fprintf(stderr,
               "sparse M=%lld (l %g, tau %g): K_YY nnz %lld (mean row %.1f, max row %d, bound %d, palette %lld, "
               "segments %lld, sliced entries %lld, grouped %d: %lld groups, %lld entries), arena %.1f MB (state %.1f, constant %.1f, "
               "workspace %.1f), support %lld, truncated rows %lld\n",
               (long long)s->config.dataset_rows, s->config.lengthscale, s->config.truncation,
               (long long)s->plan.dataset_nnz, (double)s->plan.dataset_nnz / (double)s->config.dataset_rows,
               s->plan.max_dataset_row_nnz,
               s->plan.max_row_nnz, (long long)s->plan.kyy_palette_size, (long long)s->plan.kyy_segment_count, (long long)s->plan.kyy_chunk_entries,
               (int)s->plan.kyy_grouped, (long long)s->plan.kyy_group_count, (long long)s->plan.kyy_group_entries,
               s->plan.total_bytes / 1e6, s->plan.state_bytes / 1e6, s->plan.constant_bytes / 1e6,
               s->plan.workspace_bytes / 1e6, (long long)s->aligner.state.support_size[0],
               (long long)s->aligner.state.rows_truncated[0]);
  cache[half] = s;
  return s;
}

void set_counters(benchmark::State& state, const SparseSetup& s) {
  state.counters["M"] = (double)s.config.dataset_rows;
  state.counters["support"] = (double)s.aligner.state.support_size[0];
}

// The whole align step (all PGD iterations), with one new rollout row per step.
void BM_SparsePushAndStep(benchmark::State& state) {
  SparseSetup* s = sparse_setup((int)state.range(0));
  for (auto _ : state) {
    aligner_push_rollout(s->aligner, s->rollout.next(), 1.0);
    benchmark::DoNotOptimize(aligner_step(s->aligner));
  }
  set_counters(state, *s);
}
BENCHMARK(BM_SparsePushAndStep)->Arg(5)->Arg(9)->Unit(benchmark::kMicrosecond);

// The same, with K_YY p from the float CSR instead of the compact copy (the
// storage of the first version), in the same process on the same state.
void BM_SparsePushAndStepFloatCsr(benchmark::State& state) {
  SparseSetup* s = sparse_setup((int)state.range(0));
  s->aligner.config.compact_product = false;
  for (auto _ : state) {
    aligner_push_rollout(s->aligner, s->rollout.next(), 1.0);
    benchmark::DoNotOptimize(aligner_step(s->aligner));
  }
  s->aligner.config.compact_product = true;
  set_counters(state, *s);
}
BENCHMARK(BM_SparsePushAndStepFloatCsr)->Arg(9)->Unit(benchmark::kMicrosecond);

void BM_SparseStep(benchmark::State& state) {
  SparseSetup* s = sparse_setup((int)state.range(0));
  for (auto _ : state) benchmark::DoNotOptimize(aligner_step(s->aligner));
  set_counters(state, *s);
}
BENCHMARK(BM_SparseStep)->Arg(5)->Arg(9)->Unit(benchmark::kMicrosecond);

void BM_SparsePush(benchmark::State& state) {
  SparseSetup* s = sparse_setup((int)state.range(0));
  for (auto _ : state) aligner_push_rollout(s->aligner, s->rollout.next(), 1.0);
  set_counters(state, *s);
}
BENCHMARK(BM_SparsePush)->Arg(9)->Unit(benchmark::kMicrosecond);

void BM_PhaseKernelRow(benchmark::State& state) {
  SparseSetup* s = sparse_setup(9);
  std::vector<int32_t> columns((size_t)s->plan.max_row_nnz);
  std::vector<float> values((size_t)s->plan.max_row_nnz);
  bool truncated = false;
  for (auto _ : state) {
    benchmark::DoNotOptimize(aligner_kernel_row(s->aligner, s->rollout.next(), columns.data(), values.data(), &truncated));
  }
}
BENCHMARK(BM_PhaseKernelRow)->Unit(benchmark::kMicrosecond);

void BM_PhaseSelfTerm(benchmark::State& state) {
  SparseSetup* s = sparse_setup(9);
  for (auto _ : state) benchmark::DoNotOptimize(aligner_self_term_delta(s->aligner, s->rollout.next(), 1.0, -1));
}
BENCHMARK(BM_PhaseSelfTerm)->Unit(benchmark::kMicrosecond);

void BM_PhaseGradient(benchmark::State& state) {
  SparseSetup* s = sparse_setup(9);
  for (auto _ : state) aligner_compute_gradient(s->aligner);
}
BENCHMARK(BM_PhaseGradient)->Unit(benchmark::kMicrosecond);

void BM_PhaseGradientFloatCsr(benchmark::State& state) {
  SparseSetup* s = sparse_setup(9);
  s->aligner.config.compact_product = false;
  for (auto _ : state) aligner_compute_gradient(s->aligner);
  s->aligner.config.compact_product = true;
}
BENCHMARK(BM_PhaseGradientFloatCsr)->Unit(benchmark::kMicrosecond);

void BM_PhaseAdam(benchmark::State& state) {
  SparseSetup* s = sparse_setup(9);
  // A copy, so the timed updates do not disturb the shared state.
  std::vector<double> p(s->aligner.state.priorities, s->aligner.state.priorities + s->config.dataset_rows);
  for (auto _ : state) aligner_adam_update(s->aligner, 0.0);  // lr 0: moments move, p does not
  benchmark::DoNotOptimize(p.data());
}
BENCHMARK(BM_PhaseAdam)->Unit(benchmark::kMicrosecond);

void BM_PhaseProjectCondat(benchmark::State& state) {
  SparseSetup* s = sparse_setup(9);
  const int64_t m = s->config.dataset_rows;
  std::vector<double> y(s->aligner.state.priorities, s->aligner.state.priorities + m), out((size_t)m), scratch(2 * (size_t)m);
  for (int64_t i = 0; i < m; ++i) y[(size_t)i] += 0.01 * (double)(i % 7) - 0.03;
  for (auto _ : state) benchmark::DoNotOptimize(simplex_project_condat(y.data(), m, (double)m, scratch.data(), out.data()));
}
BENCHMARK(BM_PhaseProjectCondat)->Unit(benchmark::kMicrosecond);

void BM_PhaseProjectSort(benchmark::State& state) {
  SparseSetup* s = sparse_setup(9);
  const int64_t m = s->config.dataset_rows;
  std::vector<double> y(s->aligner.state.priorities, s->aligner.state.priorities + m), out((size_t)m), scratch(2 * (size_t)m);
  for (int64_t i = 0; i < m; ++i) y[(size_t)i] += 0.01 * (double)(i % 7) - 0.03;
  for (auto _ : state) benchmark::DoNotOptimize(simplex_project_sort(y.data(), m, (double)m, scratch.data(), out.data()));
}
BENCHMARK(BM_PhaseProjectSort)->Unit(benchmark::kMicrosecond);

void BM_PhaseProjectMichelot(benchmark::State& state) {
  SparseSetup* s = sparse_setup(9);
  const int64_t m = s->config.dataset_rows;
  std::vector<double> y(s->aligner.state.priorities, s->aligner.state.priorities + m), out((size_t)m), scratch(2 * (size_t)m);
  for (int64_t i = 0; i < m; ++i) y[(size_t)i] += 0.01 * (double)(i % 7) - 0.03;
  for (auto _ : state) benchmark::DoNotOptimize(simplex_project_michelot(y.data(), m, (double)m, scratch.data(), out.data()));
}
BENCHMARK(BM_PhaseProjectMichelot)->Unit(benchmark::kMicrosecond);

void BM_PhaseSamplingTable(benchmark::State& state) {
  SparseSetup* s = sparse_setup(9);
  for (auto _ : state) aligner_build_sampling_table(s->aligner);
}
BENCHMARK(BM_PhaseSamplingTable)->Unit(benchmark::kMicrosecond);

void BM_PhaseSample32(benchmark::State& state) {
  SparseSetup* s = sparse_setup(9);
  Rng rng = Rng::from_seed(7);
  int64_t batch[32];
  for (auto _ : state) {
    aligner_sample(s->aligner, rng, 32, batch);
    benchmark::DoNotOptimize(batch[0]);
  }
}
BENCHMARK(BM_PhaseSample32)->Unit(benchmark::kMicrosecond);

// The dense step (float K_YY and K_XY, b recomputed, dense K_YY p), same M, N.
void BM_DensePushAndStep(benchmark::State& state) {
  const int half = (int)state.range(0);
  Rollout rollout;
  rollout.half = half;
  rollout.rows = align_test::gridworld_rows(2, half);
  AlignConfig config;
  config.dataset_rows = (int64_t)rollout.rows.size() / kTransitionWidth;
  config.ring_capacity = 10000;
  if (std::getenv("ALIGN_BENCH_LENGTHSCALE")) config.lengthscale = std::atof(std::getenv("ALIGN_BENCH_LENGTHSCALE"));
  if (std::getenv("ALIGN_BENCH_TRUNCATION")) config.truncation = std::atof(std::getenv("ALIGN_BENCH_TRUNCATION"));
  if (std::getenv("ALIGN_BENCH_ITERATIONS")) config.iterations = std::atoi(std::getenv("ALIGN_BENCH_ITERATIONS"));
  auto dense = std::make_unique<DenseAligner<float>>();
  dense->init(config, rollout.rows.data());
  for (int i = 0; i < 10000; ++i) dense->push(rollout.next(), 1.0);
  for (auto _ : state) {
    dense->push(rollout.next(), 1.0);
    dense->step();
  }
  state.counters["M"] = (double)config.dataset_rows;
}
BENCHMARK(BM_DensePushAndStep)->Arg(5)->Arg(9)->Unit(benchmark::kMicrosecond)->Iterations(10);

}  // namespace
}  // namespace maorl
