// Speed of the Double-DQN update (issue 4: at most 5 microseconds for one
// gradient step of the default 3 -> 32 -> 3 network on a batch of 32; the
// same update in PyTorch on this machine takes about 290) and of the
// single-state Q-value query every environment step makes.
#include <benchmark/benchmark.h>

#include <cstdint>

#include "alloc/arena.h"
#include "core/rng.h"
#include "models/dqn.h"
#include "models/offline_baselines.h"

namespace maorl {
namespace {

// A fixed random batch shaped like GridWorld transitions (coordinates in
// [-10, 10], directions in [-1, 2]).
struct BenchBatch {
  float state[32 * 3];
  int32_t action[32];
  float reward[32];
  float next_state[32 * 3];
  uint8_t done[32];
  float discount[32];
  DqnBatch view() const { return DqnBatch{state, action, reward, next_state, done, discount, 32}; }
};

void fill(BenchBatch& b, Rng& rng) {
  for (int i = 0; i < 32; ++i) {
    for (int k = 0; k < 3; ++k) {
      b.state[i * 3 + k] = (float)rng.uniform_int(19) - 9.0f;
      b.next_state[i * 3 + k] = (float)rng.uniform_int(19) - 9.0f;
    }
    b.action[i] = rng.uniform_int(3);
    b.reward[i] = rng.uniform_float() - 0.5f;
    b.done[i] = rng.uniform_int(10) == 0 ? 1 : 0;
    b.discount[i] = 0.98f * 0.98f;
  }
}

void BM_DqnTrainStep(benchmark::State& bench) {
  DqnConfig cfg;
  Arena arena;
  if (!arena.init("bench", DqnState::plan_bytes(cfg) + dqn_workspace_bytes(cfg)).is_ok()) bench.SkipWithError("arena");
  DqnState state;
  DqnWorkspace workspace;
  if (!state.allocate(arena, cfg).is_ok() || !dqn_workspace_init(cfg, arena, &workspace).is_ok()) {
    bench.SkipWithError("allocation");
    return;
  }
  Rng rng = Rng::from_stream(0, "bench");
  dqn_init(cfg, state, rng);
  BenchBatch batch;
  fill(batch, rng);
  const DqnBatch view = batch.view();
  for (auto _ : bench) {
    DqnStepStats stats = dqn_train_step(cfg, state, workspace, view);
    benchmark::DoNotOptimize(stats);
  }
}
BENCHMARK(BM_DqnTrainStep);

void BM_DqnQValues(benchmark::State& bench) {
  DqnConfig cfg;
  Arena arena;
  if (!arena.init("bench", DqnState::plan_bytes(cfg) + dqn_workspace_bytes(cfg)).is_ok()) bench.SkipWithError("arena");
  DqnState state;
  DqnWorkspace workspace;
  if (!state.allocate(arena, cfg).is_ok() || !dqn_workspace_init(cfg, arena, &workspace).is_ok()) {
    bench.SkipWithError("allocation");
    return;
  }
  Rng rng = Rng::from_stream(0, "bench");
  dqn_init(cfg, state, rng);
  float s[3] = {-3.0f, -8.0f, 1.0f};
  float q[3];
  for (auto _ : bench) {
    dqn_q_values(cfg, state.online, workspace, s, q);
    benchmark::DoNotOptimize(q);
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_DqnQValues);

// The offline baselines' gradient steps on the same batch (issue 19: each
// within 2x of BM_DqnTrainStep). CQL adds the log-sum-exp regulariser to the
// same forward and backward; BCQ adds a forward of the BC network on s' and a
// whole BC gradient step (forward, backward, clip, Adam) of a 3-32-3 network.
void BM_CqlTrainStep(benchmark::State& bench) {
  DqnConfig cfg;
  Arena arena;
  if (!arena.init("bench", DqnState::plan_bytes(cfg) + dqn_workspace_bytes(cfg)).is_ok()) bench.SkipWithError("arena");
  DqnState state;
  DqnWorkspace workspace;
  if (!state.allocate(arena, cfg).is_ok() || !dqn_workspace_init(cfg, arena, &workspace).is_ok()) {
    bench.SkipWithError("allocation");
    return;
  }
  Rng rng = Rng::from_stream(0, "bench");
  dqn_init(cfg, state, rng);
  BenchBatch batch;
  fill(batch, rng);
  const DqnBatch view = batch.view();
  for (auto _ : bench) {
    DqnStepStats stats = cql_train_step(cfg, 1.0f, state, workspace, view);
    benchmark::DoNotOptimize(stats);
  }
}
BENCHMARK(BM_CqlTrainStep);

void BM_BcqTrainStep(benchmark::State& bench) {
  DqnConfig cfg;
  BcConfig bc_cfg;
  bc_cfg.net = cfg.net;
  Arena arena;
  if (!arena
           .init("bench", DqnState::plan_bytes(cfg) + dqn_workspace_bytes(cfg) + BcState::plan_bytes(bc_cfg) +
                              bc_workspace_bytes(bc_cfg))
           .is_ok()) {
    bench.SkipWithError("arena");
  }
  DqnState state;
  DqnWorkspace workspace;
  BcState bc;
  BcWorkspace bc_ws;
  if (!state.allocate(arena, cfg).is_ok() || !dqn_workspace_init(cfg, arena, &workspace).is_ok() ||
      !bc.allocate(arena, bc_cfg).is_ok() || !bc_workspace_init(bc_cfg, arena, &bc_ws).is_ok()) {
    bench.SkipWithError("allocation");
    return;
  }
  Rng rng = Rng::from_stream(0, "bench");
  dqn_init(cfg, state, rng);
  bc_init(bc_cfg, bc, rng);
  BenchBatch batch;
  fill(batch, rng);
  const DqnBatch view = batch.view();
  const float log_tau = bcq_log_threshold(0.3);
  for (auto _ : bench) {
    DqnStepStats stats = bcq_train_step(cfg, state, workspace, bc_cfg, bc, bc_ws, log_tau, view, nullptr);
    benchmark::DoNotOptimize(stats);
  }
}
BENCHMARK(BM_BcqTrainStep);

// The pieces of a gradient step: one forward of the batch (a step does
// three: online on s, online and target on s') and one backward.
void BM_MlpForwardBatch32(benchmark::State& bench) {
  const MlpConfig cfg;
  Arena arena;
  MlpWorkspace workspace;
  if (!arena.init("bench", mlp_workspace_bytes(cfg, 32)).is_ok() ||
      !mlp_workspace_init(cfg, 32, arena, &workspace).is_ok()) {
    bench.SkipWithError("allocation");
    return;
  }
  float params[227];
  Rng rng = Rng::from_stream(0, "bench");
  mlp_init(cfg, params, rng);
  BenchBatch batch;
  fill(batch, rng);
  float out[32 * 3];
  for (auto _ : bench) {
    mlp_forward(cfg, params, batch.state, 32, workspace, out);
    benchmark::DoNotOptimize(out);
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_MlpForwardBatch32);

void BM_MlpBackwardBatch32(benchmark::State& bench) {
  const MlpConfig cfg;
  Arena arena;
  MlpWorkspace workspace;
  if (!arena.init("bench", mlp_workspace_bytes(cfg, 32)).is_ok() ||
      !mlp_workspace_init(cfg, 32, arena, &workspace).is_ok()) {
    bench.SkipWithError("allocation");
    return;
  }
  float params[227], grads[227];
  Rng rng = Rng::from_stream(0, "bench");
  mlp_init(cfg, params, rng);
  BenchBatch batch;
  fill(batch, rng);
  float out[32 * 3];
  mlp_forward(cfg, params, batch.state, 32, workspace, out);
  for (auto _ : bench) {
    mlp_backward(cfg, params, 32, workspace, out, grads);
    benchmark::DoNotOptimize(grads);
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_MlpBackwardBatch32);

}  // namespace
}  // namespace maorl
