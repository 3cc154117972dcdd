// Speed of the SNGP dynamics model on the GridWorld-v0 one-step dataset
// (docs/decisions.md D28; targets: 300 training epochs in at most 10 s on one core, a
// variance query in at most 50 us).
#include <benchmark/benchmark.h>

#include <Eigen/Core>

#include <cstdio>
#include <vector>

#include "models/learned_mdp.h"
#include "models/sngp.h"

namespace maorl {
namespace {

// GridWorld-v0 (docs/decisions.md D1, D6), generated here so the benchmark does not depend on env/.
const char* const kV0Layout[21] = {
    "#####################", "#...................#", "#......S............#", "#...................#",
    "#...................#", "#...................#", "#...................#", "#...................#",
    "#...................#", "#LLLLLLLLL..........#", "#LLLLLLLLL..........#", "#LLLLLLLLL..........#",
    "#...................#", "#...................#", "#...................#", "#...................#",
    "#...................#", "#..G................#", "#...................#", "#...................#",
    "#####################"};

// The v0 one-step training data without moves into lava (§5.2.2):
// rows of (x - 10, y - 10, dir - 1, action) -> delta.
void v0_training_data(std::vector<float>* inputs, std::vector<float>* targets) {
  const int dx[4] = {1, 0, -1, 0};
  const int dy[4] = {0, 1, 0, -1};
  for (int y = 0; y < 21; ++y) {
    for (int x = 0; x < 21; ++x) {
      if (kV0Layout[y][x] != '.' && kV0Layout[y][x] != 'S') continue;
      for (int dir = 0; dir < 4; ++dir) {
        for (int action = 0; action < 3; ++action) {
          int nx = x, ny = y, ndir = dir;
          if (action == 0) ndir = (dir + 3) % 4;
          if (action == 1) ndir = (dir + 1) % 4;
          if (action == 2) {
            const char target = kV0Layout[y + dy[dir]][x + dx[dir]];
            if (target == 'L') continue;
            if (target != '#') {
              nx += dx[dir];
              ny += dy[dir];
            }
          }
          const float in[4] = {(float)(x - 10), (float)(y - 10), (float)(dir - 1), (float)action};
          const float out[3] = {(float)(nx - x), (float)(ny - y), (float)(ndir - dir)};
          inputs->insert(inputs->end(), in, in + 4);
          targets->insert(targets->end(), out, out + 3);
        }
      }
    }
  }
}

struct BenchModel {
  SngpConfig cfg;
  Arena arena;
  SngpState state;
  SngpWorkspace ws;
  std::vector<float> inputs, targets;
  int64_t rows = 0;

  explicit BenchModel(const SngpConfig& config) : cfg(config) {
    v0_training_data(&inputs, &targets);
    rows = (int64_t)inputs.size() / 4;
    if (!arena.init("sngp bench", SngpState::plan_bytes(cfg) + sngp_workspace_bytes(cfg, rows)).is_ok() ||
        !state.allocate(arena, cfg).is_ok() || !sngp_workspace_init(cfg, rows, arena, &ws).is_ok()) {
      std::fprintf(stderr, "bench_models_sngp: arena setup failed\n");
      std::abort();
    }
  }

  // A model past its first epoch (trained enough to be non-trivial; the
  // query and finalize costs do not depend on how well it fits).
  void init_and_train_one_epoch() {
    Rng init_rng = Rng::from_seed(1), shuffle_rng = Rng::from_seed(2);
    sngp_init(cfg, state, init_rng);
    sngp_train_epoch(cfg, state, ws, inputs.data(), targets.data(), rows, shuffle_rng);
  }
};

void BM_SngpTrainEpochV0(benchmark::State& bench) {
  SngpConfig cfg;
  cfg.hidden = (int32_t)bench.range(0);
  BenchModel model(cfg);
  Rng init_rng = Rng::from_seed(1), shuffle_rng = Rng::from_seed(2);
  sngp_init(cfg, model.state, init_rng);
  for (auto _ : bench) {
    float loss = sngp_train_epoch(cfg, model.state, model.ws, model.inputs.data(), model.targets.data(), model.rows,
                                  shuffle_rng);
    benchmark::DoNotOptimize(loss);
  }
  bench.counters["rows"] = (double)model.rows;
}
BENCHMARK(BM_SngpTrainEpochV0)->Arg(128)->Arg(64)->Unit(benchmark::kMillisecond);

// One whole sngp_fit (300 epochs and finalize) on the v0 data.
void BM_SngpFit300EpochsV0(benchmark::State& bench) {
  SngpConfig cfg;
  BenchModel model(cfg);
  for (auto _ : bench) {
    const Status s = sngp_fit(cfg, model.state, model.ws, model.inputs.data(), model.targets.data(), model.rows, 0);
    if (!s.is_ok()) bench.SkipWithError(s.message());
  }
}
BENCHMARK(BM_SngpFit300EpochsV0)->Iterations(1)->Unit(benchmark::kSecond);

void BM_SngpFinalizeV0(benchmark::State& bench) {
  SngpConfig cfg;
  BenchModel model(cfg);
  model.init_and_train_one_epoch();
  for (auto _ : bench) {
    const Status s = sngp_finalize(cfg, model.state, model.ws, model.inputs.data(), model.rows);
    if (!s.is_ok()) bench.SkipWithError(s.message());
  }
}
BENCHMARK(BM_SngpFinalizeV0)->Unit(benchmark::kMillisecond);

// One learned-MDP query: forward pass, mean and normalised variance.
void BM_SngpVarianceQuery(benchmark::State& bench) {
  SngpConfig cfg;
  BenchModel model(cfg);
  model.init_and_train_one_epoch();
  if (!sngp_finalize(cfg, model.state, model.ws, model.inputs.data(), model.rows).is_ok()) std::abort();
  int64_t row = 0;
  float mean[3];
  double variance = 0.0;
  for (auto _ : bench) {
    sngp_predict(cfg, model.state, model.ws, model.inputs.data() + row * 4, mean, &variance);
    benchmark::DoNotOptimize(variance);
    row = (row + 97) % model.rows;
  }
}
BENCHMARK(BM_SngpVarianceQuery)->Unit(benchmark::kMicrosecond);

// The same query without the variance: the forward pass alone (mean only).
void BM_SngpMeanQuery(benchmark::State& bench) {
  SngpConfig cfg;
  BenchModel model(cfg);
  model.init_and_train_one_epoch();
  int64_t row = 0;
  float mean[3];
  for (auto _ : bench) {
    sngp_predict(cfg, model.state, model.ws, model.inputs.data() + row * 4, mean, nullptr);
    benchmark::DoNotOptimize(mean);
    row = (row + 97) % model.rows;
  }
}
BENCHMARK(BM_SngpMeanQuery)->Unit(benchmark::kMicrosecond);

// The floor under a variance query, in the same process: streaming the
// packed covariance once (a plain sum over its D(D+1)/2 doubles, 4 MiB for
// D = 1024) with no arithmetic to speak of.
void BM_SngpCovarianceStreamFloor(benchmark::State& bench) {
  SngpConfig cfg;
  BenchModel model(cfg);
  const int64_t count = sngp_covariance_count(cfg);
  for (int64_t i = 0; i < count; ++i) model.state.covariance[i] = 1.0 / (double)(i + 1);
  for (auto _ : bench) {
    double sum = Eigen::Map<const Eigen::VectorXd>(model.state.covariance, count).sum();
    benchmark::DoNotOptimize(sum);
  }
  bench.counters["bytes"] = (double)count * sizeof(double);
}
BENCHMARK(BM_SngpCovarianceStreamFloor)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace maorl
