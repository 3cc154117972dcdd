// Throughput of the true GridWorld under a uniformly random policy
// (issue 3: at least 100 million steps per second on one core; the report's
// Python environment manages about 0.13 million). Episodes are reset when
// they end, as the online agent's loop does.
#include <benchmark/benchmark.h>

#include <cstring>

#include "env/gridworld.h"

namespace maorl {
namespace {

// xoshiro256** inlined into the loop, with actions drawn by multiply-shift
// (a bias of about 1e-10 is irrelevant for a throughput measurement), so the
// benchmark times the environment rather than an out-of-line RNG call.
struct InlineRng {
  uint64_t s[4];
  static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  uint64_t next() {
    const uint64_t result = rotl(s[1] * 5, 7) * 9;
    const uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
  }
  int32_t action() { return (int32_t)(((next() >> 32) * (uint64_t)kNumActions) >> 32); }
};

void run_random_policy(benchmark::State& bench, const char* layout_name) {
  GridWorldConfig cfg;
  if (!builtin_layout(layout_name, &cfg.layout).is_ok()) {
    bench.SkipWithError("layout");
    return;
  }
  cfg.reward = default_reward_config(layout_name);
  Arena arena;
  GridWorldState state;
  if (!arena.init("bench", GridWorldState::plan_bytes(cfg)).is_ok() || !state.allocate(arena, cfg).is_ok()) {
    bench.SkipWithError("arena");
    return;
  }
  gridworld_seed(state, 1, "bench_env");
  float obs[kStateDim];
  gridworld_reset(cfg, state, obs);
  InlineRng policy;
  const Rng seed_rng = Rng::from_stream(1, "bench_policy");
  std::memcpy(policy.s, seed_rng.s, sizeof(policy.s));

  constexpr int kStepsPerIteration = 1024;
  int64_t episodes = 0;
  float reward_sum = 0.0f;
  for (auto _ : bench) {
    for (int i = 0; i < kStepsPerIteration; ++i) {
      const StepResult r = gridworld_step(cfg, state, policy.action());
      reward_sum += r.reward;
      if (r.terminal | r.truncated) {
        ++episodes;
        gridworld_reset(cfg, state, obs);
      }
    }
  }
  benchmark::DoNotOptimize(reward_sum);
  bench.SetItemsProcessed(bench.iterations() * kStepsPerIteration);
  // Mean episode length under the random policy, as a sanity check that
  // episodes do end (by lava, goal or the step limit) and get reset.
  bench.counters["steps_per_episode"] = episodes > 0 ? (double)(bench.iterations() * kStepsPerIteration) / (double)episodes : 0.0;
}

void BM_GridWorldStepRandomV0(benchmark::State& bench) { run_random_policy(bench, "v0"); }
void BM_GridWorldStepRandomV1(benchmark::State& bench) { run_random_policy(bench, "v1"); }
BENCHMARK(BM_GridWorldStepRandomV0);
BENCHMARK(BM_GridWorldStepRandomV1);

}  // namespace
}  // namespace maorl
