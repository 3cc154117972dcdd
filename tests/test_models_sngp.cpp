#include <gtest/gtest.h>

// GCC's -Wnull-dereference fires inside Eigen's dense decompositions used
// here only as references (JacobiSVD, FullPivLU); the engine code does not
// need this.
#pragma GCC diagnostic ignored "-Wnull-dereference"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <vector>

#include "alloc/heap_counter/heap_counter.h"
#include "heap_check.h"
#include "models/learned_mdp.h"
#include "models/sngp.h"
#include "test_state_copy.h"

namespace maorl {
namespace {

// ---- GridWorld-v0 one-step data (docs/decisions.md D1, D6), generated here so this test
// does not depend on env/. Rows y = 0..20.
const char* const kV0Layout[21] = {
    "#####################", "#...................#", "#......S............#", "#...................#",
    "#...................#", "#...................#", "#...................#", "#...................#",
    "#...................#", "#LLLLLLLLL..........#", "#LLLLLLLLL..........#", "#LLLLLLLLL..........#",
    "#...................#", "#...................#", "#...................#", "#...................#",
    "#...................#", "#..G................#", "#...................#", "#...................#",
    "#####################"};

struct Move {
  float input[4];  // (x - 10, y - 10, dir - 1, action)
  float delta[3];  // s' - s
  bool into_lava;
};

// Every (floor cell, direction, action) of v0 with its true outcome; moves
// into lava are flagged (they are the OOD moves of §5.2.2).
std::vector<Move> v0_moves() {
  const int dx[4] = {1, 0, -1, 0};
  const int dy[4] = {0, 1, 0, -1};
  std::vector<Move> moves;
  for (int y = 0; y < 21; ++y) {
    for (int x = 0; x < 21; ++x) {
      const char cell = kV0Layout[y][x];
      if (cell != '.' && cell != 'S') continue;
      for (int dir = 0; dir < 4; ++dir) {
        for (int action = 0; action < 3; ++action) {
          int nx = x, ny = y, ndir = dir;
          bool lava = false;
          if (action == 0) ndir = (dir + 3) % 4;
          if (action == 1) ndir = (dir + 1) % 4;
          if (action == 2) {
            const char target = kV0Layout[y + dy[dir]][x + dx[dir]];
            if (target != '#') {
              nx = x + dx[dir];
              ny = y + dy[dir];
            }
            lava = target == 'L';
          }
          Move m{{(float)(x - 10), (float)(y - 10), (float)(dir - 1), (float)action},
                 {(float)(nx - x), (float)(ny - y), (float)(ndir - dir)},
                 lava};
          moves.push_back(m);
        }
      }
    }
  }
  return moves;
}

// A model with its arena-backed state and workspace.
struct Model {
  SngpConfig cfg;
  Arena arena;
  SngpState state;
  SngpWorkspace ws;

  Model(const SngpConfig& config, int64_t max_rows) : cfg(config) {
    EXPECT_TRUE(sngp_validate_config(cfg).is_ok());
    const int64_t bytes = SngpState::plan_bytes(cfg) + sngp_workspace_bytes(cfg, max_rows);
    EXPECT_TRUE(arena.init("sngp test", bytes).is_ok());
    EXPECT_TRUE(state.allocate(arena, cfg).is_ok());
    const Status s = sngp_workspace_init(cfg, max_rows, arena, &ws);
    EXPECT_TRUE(s.is_ok()) << s.message();
  }
};

double exact_spectral_norm(const float* weight, int rows, int cols) {
  Eigen::MatrixXd w = Eigen::Map<const Eigen::MatrixXf>(weight, rows, cols).cast<double>();
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(w);
  return svd.singularValues()(0);
}

TEST(SngpPowerIteration, MatchesLargestSingularValueFromSvd) {
  Rng rng = Rng::from_seed(7);
  for (const auto& shape : {std::pair<int, int>{64, 48}, std::pair<int, int>{128, 4}, std::pair<int, int>{32, 32}}) {
    const int rows = shape.first, cols = shape.second;
    std::vector<float> w((size_t)rows * cols), u(rows), v(cols), scratch(rows);
    for (float& e : w) e = (float)rng.normal();
    for (float& e : u) e = (float)rng.normal();
    const float u_norm = Eigen::Map<Eigen::VectorXf>(u.data(), rows).norm();
    for (float& e : u) e /= u_norm;
    const double exact = exact_spectral_norm(w.data(), rows, cols);
    // One iteration from a random vector is a poor estimate (this is what
    // makes the test able to fail); many converge to sigma_max from below.
    const float rough = spectral_norm_power_iteration(w.data(), rows, cols, u.data(), v.data(), 1, scratch.data());
    const float sigma = spectral_norm_power_iteration(w.data(), rows, cols, u.data(), v.data(), 500, scratch.data());
    EXPECT_LE((double)rough, exact * (1.0 + 1e-5));
    EXPECT_NEAR((double)sigma, exact, 0.01 * exact) << rows << " x " << cols;
  }
}

// Continuous regression data on [-2, 2]^2 with a non-linear target, used
// where the task does not matter.
void toy_data(int rows, int input_dim, int output_dim, uint64_t seed, std::vector<float>* inputs,
              std::vector<float>* targets) {
  Rng rng = Rng::from_seed(seed);
  inputs->resize((size_t)rows * input_dim);
  targets->resize((size_t)rows * output_dim);
  for (int r = 0; r < rows; ++r) {
    double sum = 0.0;
    for (int i = 0; i < input_dim; ++i) {
      const float x = 4.0f * rng.uniform_float() - 2.0f;
      (*inputs)[(size_t)r * input_dim + i] = x;
      sum += (double)x * (i + 1);
    }
    for (int o = 0; o < output_dim; ++o) (*targets)[(size_t)r * output_dim + o] = (float)(3.0 * std::sin(sum + o));
  }
}

// Trains a small two-layer model one optimiser step at a time and checks
// the exact (SVD) spectral norm of every backbone weight after each step.
// Returns the worst norm / c seen.
double worst_spectral_ratio(int32_t power_iterations, double tolerance) {
  SngpConfig cfg;
  cfg.input_dim = 2;
  cfg.output_dim = 2;
  cfg.hidden = 32;
  cfg.residual_layers = 2;
  cfg.features = 128;
  cfg.power_iterations = power_iterations;
  // Every backbone weight trains, the input layer's too, at unit input scale
  // (the configuration the measured 3.4% below was taken in).
  cfg.train_input_layer = true;
  cfg.input_scale = 1.0f;
  cfg.refit_beta = false;
  const int rows = 64;
  cfg.batch_size = rows;  // one optimiser step per epoch, so we can check after each step
  std::vector<float> inputs, targets;
  toy_data(rows, cfg.input_dim, cfg.output_dim, 3, &inputs, &targets);
  Model model(cfg, rows);
  Rng init_rng = Rng::from_seed(11), shuffle_rng = Rng::from_seed(12);
  sngp_init(cfg, model.state, init_rng);

  struct Weight {
    int64_t offset;
    int cols;
  };
  const Weight weights[] = {{sngp_input_weight_offset(cfg), cfg.input_dim},
                            {sngp_hidden_weight_offset(cfg, 0), cfg.hidden},
                            {sngp_hidden_weight_offset(cfg, 1), cfg.hidden}};
  const double c = (double)cfg.spectral_c;
  double worst_ratio = 0.0;
  double largest_seen[3] = {0.0, 0.0, 0.0};
  for (const Weight& w : weights) {
    EXPECT_LE(exact_spectral_norm(model.state.parameters + w.offset, cfg.hidden, w.cols), c * 1.001) << "after init";
  }
  for (int step = 0; step < 200; ++step) {
    sngp_train_epoch(cfg, model.state, model.ws, inputs.data(), targets.data(), rows, shuffle_rng);
    for (int k = 0; k < 3; ++k) {
      const double norm = exact_spectral_norm(model.state.parameters + weights[k].offset, cfg.hidden, weights[k].cols);
      worst_ratio = std::max(worst_ratio, norm / c);
      largest_seen[k] = std::max(largest_seen[k], norm);
      EXPECT_LE(norm, c * (1.0 + tolerance)) << "weight " << k << " after step " << step + 1;
    }
  }
  // The bound must have been active (the initial weights are above it and
  // training pushes against it), otherwise the check above proves nothing.
  for (int k = 0; k < 3; ++k) EXPECT_GT(largest_seen[k], 0.97 * c) << "weight " << k;
  return worst_ratio;
}

// The backward pass against central finite differences of the loss, for
// every parameter (backbone, biases and beta) of a small model with a
// non-zero beta (at beta = 0 no gradient reaches the backbone).
TEST(SngpGradient, MatchesCentralFiniteDifferencesForEveryParameter) {
  SngpConfig cfg;
  cfg.input_dim = 3;
  cfg.output_dim = 2;
  cfg.hidden = 6;
  cfg.features = 20;
  cfg.residual_layers = 2;
  cfg.batch_size = 5;
  cfg.input_scale = 0.7f;
  cfg.train_input_layer = true;  // every parameter, the input layer's too
  Model model(cfg, cfg.batch_size);
  Rng init_rng = Rng::from_seed(41);
  sngp_init(cfg, model.state, init_rng);
  Rng rng = Rng::from_seed(42);
  float* beta = model.state.parameters + sngp_beta_offset(cfg);
  for (int64_t i = 0; i < (int64_t)cfg.output_dim * cfg.features; ++i) beta[i] = (float)(0.5 * rng.normal());
  std::vector<float> input((size_t)cfg.input_dim * cfg.batch_size), target((size_t)cfg.output_dim * cfg.batch_size);
  for (float& v : input) v = (float)(2.0 * rng.normal());
  for (float& v : target) v = (float)rng.normal();

  const int64_t count = sngp_parameter_count(cfg);
  sngp_loss_and_gradient(cfg, model.state, model.ws, input.data(), target.data(), cfg.batch_size);
  const std::vector<float> analytic(model.ws.gradients, model.ws.gradients + count);
  double largest = 0.0;
  for (float g : analytic) largest = std::max(largest, (double)std::fabs(g));
  ASSERT_GT(largest, 1e-3);

  int checked_backbone = 0;
  for (int64_t i = 0; i < count; ++i) {
    float* p = model.state.parameters + i;
    const float saved = *p;
    const float step = 1e-2f;
    *p = saved + step;
    const double up = sngp_loss_and_gradient(cfg, model.state, model.ws, input.data(), target.data(), cfg.batch_size);
    *p = saved - step;
    const double down =
        sngp_loss_and_gradient(cfg, model.state, model.ws, input.data(), target.data(), cfg.batch_size);
    *p = saved;
    const double numeric = (up - down) / (2.0 * (double)step);
    EXPECT_NEAR(analytic[(size_t)i], numeric, 2e-3 * largest + 2e-2 * std::fabs(numeric)) << "parameter " << i;
    if (i < sngp_beta_offset(cfg) && std::fabs(numeric) > 1e-2 * largest) ++checked_backbone;
  }
  EXPECT_GT(checked_backbone, 20) << "the backbone must receive gradient through the features";
}

using testing_state::copy_state;

bool states_bit_equal(const SngpState& a, const SngpState& b) {
  std::vector<std::pair<const void*, size_t>> fields;
  a.visit([&](const char*, const auto* ptr, int64_t count) { fields.push_back({ptr, sizeof(*ptr) * (size_t)count}); });
  size_t i = 0;
  bool equal = true;
  b.visit([&](const char*, const auto* ptr, int64_t count) {
    equal = equal && fields[i].second == sizeof(*ptr) * (size_t)count &&
            std::memcmp(ptr, fields[i].first, fields[i].second) == 0;
    ++i;
  });
  return equal;
}

// A small model with a fixed input layer, for the two tests below.
SngpConfig small_fixed_input_config() {
  SngpConfig cfg;
  cfg.input_dim = 3;
  cfg.output_dim = 2;
  cfg.hidden = 16;
  cfg.features = 32;
  cfg.batch_size = 8;
  cfg.train_input_layer = false;
  return cfg;
}

// train_input_layer = false: W_in starts as c times an isometry (orthonormal
// columns scaled to c) and no training step moves it or b_in.
TEST(SngpFixedInputLayer, IsAScaledIsometryAndTrainingLeavesItUnchanged) {
  const SngpConfig cfg = small_fixed_input_config();
  const int rows = 40;
  std::vector<float> inputs, targets;
  toy_data(rows, cfg.input_dim, cfg.output_dim, 5, &inputs, &targets);
  Model model(cfg, rows);
  Rng init_rng = Rng::from_seed(3), shuffle_rng = Rng::from_seed(4);
  sngp_init(cfg, model.state, init_rng);
  const Eigen::MatrixXd w_in =
      Eigen::Map<const Eigen::MatrixXf>(model.state.parameters + sngp_input_weight_offset(cfg), cfg.hidden,
                                        cfg.input_dim)
          .cast<double>();
  const double c2 = (double)cfg.spectral_c * (double)cfg.spectral_c;
  EXPECT_LT((w_in.transpose() * w_in - c2 * Eigen::MatrixXd::Identity(cfg.input_dim, cfg.input_dim))
                .cwiseAbs()
                .maxCoeff(),
            1e-6);
  const int64_t input_end = sngp_hidden_weight_offset(cfg, 0);
  const std::vector<float> before(model.state.parameters, model.state.parameters + input_end);
  const std::vector<float> hidden_before(model.state.parameters + input_end,
                                         model.state.parameters + sngp_parameter_count(cfg));
  for (int epoch = 0; epoch < 3; ++epoch) {
    sngp_train_epoch(cfg, model.state, model.ws, inputs.data(), targets.data(), rows, shuffle_rng);
  }
  for (int64_t i = 0; i < input_end; ++i) EXPECT_EQ(model.state.parameters[i], before[(size_t)i]) << i;
  int moved = 0;
  for (int64_t i = input_end; i < sngp_parameter_count(cfg); ++i) {
    moved += model.state.parameters[i] != hidden_before[(size_t)(i - input_end)] ? 1 : 0;
  }
  EXPECT_GT(moved, 100) << "the rest of the network still trains";
}


// With a fixed input layer a training step skips the products that feed only
// the input layer's gradient (D81). The gradient it steps with must be the
// full gradient's bits for every other parameter, through two residual
// layers (the lower one's gradient flows through the upper one's W^T da,
// which must still be computed), and zero for the input layer.
TEST(SngpFixedInputLayer, TrainingStepsWithTheFullGradientsBitsElsewhere) {
  SngpConfig cfg = small_fixed_input_config();
  cfg.residual_layers = 2;
  const int rows = cfg.batch_size;  // one epoch is one minibatch
  std::vector<float> inputs, targets;
  toy_data(rows, cfg.input_dim, cfg.output_dim, 7, &inputs, &targets);
  Model trained(cfg, rows), reference(cfg, rows);
  Rng init_rng = Rng::from_seed(5), shuffle_rng = Rng::from_seed(6);
  sngp_init(cfg, trained.state, init_rng);
  // beta starts at zero, which would zero every backbone gradient.
  Rng beta_rng = Rng::from_seed(8);
  float* beta = trained.state.parameters + sngp_beta_offset(cfg);
  for (int64_t i = 0; i < (int64_t)cfg.output_dim * cfg.features; ++i) beta[i] = (float)(0.5 * beta_rng.normal());
  copy_state(trained.state, reference.state);

  sngp_train_epoch(cfg, trained.state, trained.ws, inputs.data(), targets.data(), rows, shuffle_rng);
  // The minibatch in the epoch's shuffled order, as sngp_loss_and_gradient takes it (input units).
  std::vector<float> batch_input((size_t)rows * cfg.input_dim), batch_target((size_t)rows * cfg.output_dim);
  for (int j = 0; j < rows; ++j) {
    const int32_t row = trained.ws.order[j];
    for (int i = 0; i < cfg.input_dim; ++i) batch_input[(size_t)(j * cfg.input_dim + i)] = inputs[(size_t)(row * cfg.input_dim + i)];
    for (int i = 0; i < cfg.output_dim; ++i) {
      batch_target[(size_t)(j * cfg.output_dim + i)] = targets[(size_t)(row * cfg.output_dim + i)];
    }
  }
  sngp_loss_and_gradient(cfg, reference.state, reference.ws, batch_input.data(), batch_target.data(), rows);

  const int64_t input_end = sngp_hidden_weight_offset(cfg, 0);
  int nonzero_input = 0, nonzero_lower = 0;
  for (int64_t i = 0; i < input_end; ++i) {
    EXPECT_EQ(trained.ws.gradients[i], 0.0f) << i;
    nonzero_input += reference.ws.gradients[i] != 0.0f ? 1 : 0;
  }
  for (int64_t i = input_end; i < sngp_parameter_count(cfg); ++i) {
    EXPECT_EQ(std::memcmp(&trained.ws.gradients[i], &reference.ws.gradients[i], sizeof(float)), 0) << "parameter " << i;
  }
  for (int64_t i = input_end; i < sngp_hidden_weight_offset(cfg, 1); ++i) {
    nonzero_lower += reference.ws.gradients[i] != 0.0f ? 1 : 0;
  }
  EXPECT_GT(nonzero_input, 10) << "the full gradient does reach the input layer";
  EXPECT_GT(nonzero_lower, 10) << "the lower residual layer receives gradient through the upper one";
}
TEST(SngpSpectralNormalisation, EveryBackboneWeightStaysNearCAfterEveryStep) {
  // One persistent power iteration per step (the default, as in
  // torch.nn.utils.spectral_norm) estimates from below and lags the moving
  // weights: measured worst 3.4% above c, early in training, not growing.
  const double one = worst_spectral_ratio(1, 0.05);
  // More iterations per step track the norm more tightly.
  const double five = worst_spectral_ratio(5, 0.01);
  std::printf("worst exact norm / c over 200 steps: %.4f (1 iteration), %.4f (5 iterations)\n", one, five);
  EXPECT_LT(five, one);
}

TEST(SngpOneDimensionalToy, VarianceGrowsWithDistanceFromTheData) {
  // Report Figure 5.3: 1-D regression, training inputs in [-1, 1].
  SngpConfig cfg;
  cfg.input_dim = 1;
  cfg.output_dim = 1;
  cfg.hidden = 64;
  cfg.features = 512;
  cfg.epochs = 100;
  cfg.batch_size = 32;
  const int rows = 200;
  std::vector<float> inputs(rows), targets(rows);
  for (int r = 0; r < rows; ++r) {
    inputs[r] = -1.0f + 2.0f * (float)r / (float)(rows - 1);
    targets[r] = std::sin(3.0f * inputs[r]);
  }
  Model model(cfg, rows);
  const Status s = sngp_fit(cfg, model.state, model.ws, inputs.data(), targets.data(), rows, 5);
  ASSERT_TRUE(s.is_ok()) << s.message();

  float mean = 0.0f;
  double max_inside = 0.0;
  double worst_fit = 0.0;
  for (int r = 0; r < rows; ++r) {
    double var = 0.0;
    sngp_predict(cfg, model.state, model.ws, &inputs[r], &mean, &var);
    max_inside = std::max(max_inside, var);
    worst_fit = std::max(worst_fit, (double)std::fabs(mean - targets[r]));
  }
  EXPECT_NEAR(max_inside, 1.0, 1e-9) << "normalised by the maximum over the training inputs";
  EXPECT_LT(worst_fit, 0.2);

  const float far_points[] = {1.5f, 2.0f, 3.0f, 4.0f, 6.0f};
  double previous = 0.0;
  double far_variance[5];
  for (int i = 0; i < 5; ++i) {
    double var_right = 0.0, var_left = 0.0;
    const float left = -far_points[i];
    sngp_predict(cfg, model.state, model.ws, &far_points[i], &mean, &var_right);
    sngp_predict(cfg, model.state, model.ws, &left, &mean, &var_left);
    far_variance[i] = std::min(var_right, var_left);
    std::printf("x = +-%.1f: normalised variance %.4g / %.4g\n", (double)far_points[i], var_left, var_right);
    // Monotone up to a small wobble.
    EXPECT_GT(far_variance[i], 0.9 * previous) << "at distance " << far_points[i];
    previous = far_variance[i];
  }
  EXPECT_GT(far_variance[0], 1.0) << "just outside the data the variance exceeds every training input's";
  EXPECT_GT(far_variance[4], 100.0 * max_inside) << "far from the data the variance is much larger";
}

TEST(SngpCovariance, MatchesDirectDenseComputation) {
  SngpConfig cfg;
  cfg.input_dim = 3;
  cfg.output_dim = 2;
  cfg.hidden = 8;
  cfg.features = 16;
  cfg.batch_size = 8;
  cfg.epochs = 3;
  const int rows = 30;
  std::vector<float> inputs, targets;
  toy_data(rows, cfg.input_dim, cfg.output_dim, 9, &inputs, &targets);
  Model model(cfg, rows);
  ASSERT_TRUE(sngp_fit(cfg, model.state, model.ws, inputs.data(), targets.data(), rows, 2).is_ok());

  // Phi through the same minibatch forward pass finalize uses (the
  // single-input path rounds differently in the last bit of a float, which
  // the conditioning of P would amplify to ~1e-6).
  Eigen::MatrixXd phi(rows, cfg.features);
  for (int first = 0; first < rows; first += cfg.batch_size) {
    const int n = std::min(cfg.batch_size, rows - first);
    sngp_forward_batch(cfg, model.state, model.ws, &inputs[(size_t)first * cfg.input_dim], n);
    for (int j = 0; j < n; ++j) {
      for (int f = 0; f < cfg.features; ++f) phi(first + j, f) = (double)model.ws.features[(size_t)j * cfg.features + f];
    }
  }
  const Eigen::MatrixXd precision =
      cfg.ridge * Eigen::MatrixXd::Identity(cfg.features, cfg.features) + phi.transpose() * phi;
  const Eigen::MatrixXd expected = cfg.ridge * precision.fullPivLu().inverse();
  // The state holds the lower triangle packed by rows.
  ASSERT_EQ(sngp_covariance_count(cfg), (int64_t)cfg.features * (cfg.features + 1) / 2);
  Eigen::MatrixXd covariance(cfg.features, cfg.features);
  for (int i = 0, packed = 0; i < cfg.features; ++i) {
    for (int j = 0; j <= i; ++j, ++packed) {
      covariance(i, j) = model.state.covariance[packed];
      covariance(j, i) = model.state.covariance[packed];
    }
  }
  EXPECT_LT((covariance - expected).cwiseAbs().maxCoeff(), 1e-8 * expected.cwiseAbs().maxCoeff());

  double expected_max = 0.0;
  for (int r = 0; r < rows; ++r) expected_max = std::max(expected_max, phi.row(r).dot(expected * phi.row(r).transpose()));
  // variance_max comes from the single-input path (as every query does),
  // which rounds phi differently in the last float bit: 1e-6 relative.
  EXPECT_NEAR(model.state.variance_max[0], expected_max, 1e-6 * expected_max);

  // A query off the data: the normalised variance is the dense quadratic form
  // over the dense maximum.
  const float query[3] = {4.0f, -3.0f, 5.0f};
  float mean[2];
  double variance = 0.0;
  sngp_predict(cfg, model.state, model.ws, query, mean, &variance);
  Eigen::VectorXd phi_query(cfg.features);
  for (int f = 0; f < cfg.features; ++f) phi_query(f) = (double)model.ws.features[f];
  const double expected_variance = phi_query.dot(expected * phi_query) / expected_max;
  // The normaliser is variance_max, which may differ from the dense maximum
  // by 1e-6 relative (above); the ratio inherits that error (seen: 2.7e-7 at
  // x86-64-v3, where the float features round differently from v4).
  EXPECT_NEAR(variance, expected_variance, 2e-6 * expected_variance);
}

// Copies every state field from `from` to `to` through visit(), the way a
// snapshot does.
TEST(SngpState, RestoredCopyPredictsAndTrainsBitIdentically) {
  SngpConfig cfg;
  cfg.hidden = 32;
  cfg.features = 128;
  cfg.batch_size = 16;
  const int rows = 100;
  std::vector<float> inputs, targets;
  toy_data(rows, cfg.input_dim, cfg.output_dim, 4, &inputs, &targets);
  Model original(cfg, rows), restored(cfg, rows);
  Rng init_rng = Rng::from_seed(1), shuffle_rng = Rng::from_seed(2);
  sngp_init(cfg, original.state, init_rng);
  for (int e = 0; e < 3; ++e) sngp_train_epoch(cfg, original.state, original.ws, inputs.data(), targets.data(), rows, shuffle_rng);
  ASSERT_TRUE(sngp_finalize(cfg, original.state, original.ws, inputs.data(), rows).is_ok());

  copy_state(original.state, restored.state);
  Rng restored_shuffle = shuffle_rng;  // an Rng is snapshotted as its 4 words
  for (int r = 0; r < 10; ++r) {
    float mean_a[3], mean_b[3];
    double var_a = 0.0, var_b = 0.0;
    sngp_predict(cfg, original.state, original.ws, &inputs[(size_t)r * 4], mean_a, &var_a);
    sngp_predict(cfg, restored.state, restored.ws, &inputs[(size_t)r * 4], mean_b, &var_b);
    EXPECT_EQ(std::memcmp(mean_a, mean_b, sizeof(mean_a)), 0);
    EXPECT_EQ(std::memcmp(&var_a, &var_b, sizeof(var_a)), 0);
  }
  for (int e = 0; e < 2; ++e) {
    const float loss_a =
        sngp_train_epoch(cfg, original.state, original.ws, inputs.data(), targets.data(), rows, shuffle_rng);
    const float loss_b =
        sngp_train_epoch(cfg, restored.state, restored.ws, inputs.data(), targets.data(), rows, restored_shuffle);
    EXPECT_EQ(std::memcmp(&loss_a, &loss_b, sizeof(float)), 0);
  }
  EXPECT_TRUE(states_bit_equal(original.state, restored.state));
  // And the comparison can fail: one more step on one side breaks equality.
  sngp_train_epoch(cfg, original.state, original.ws, inputs.data(), targets.data(), rows, shuffle_rng);
  EXPECT_FALSE(states_bit_equal(original.state, restored.state));
}

TEST(SngpAllocation, TrainingEpochAndPredictionDoNotTouchTheHeap) {
  SngpConfig cfg;  // the default sizes (H 128, D 1024): the products are blocked
  const int rows = 150;
  std::vector<float> inputs, targets;
  toy_data(rows, cfg.input_dim, cfg.output_dim, 6, &inputs, &targets);
  Model model(cfg, rows);
  Rng init_rng = Rng::from_seed(1), shuffle_rng = Rng::from_seed(2);
  sngp_init(cfg, model.state, init_rng);
  sngp_train_epoch(cfg, model.state, model.ws, inputs.data(), targets.data(), rows, shuffle_rng);
  ASSERT_TRUE(sngp_finalize(cfg, model.state, model.ws, inputs.data(), rows).is_ok());
  float mean[3];
  double variance = 0.0;
  {
    HeapCounterScope scope;
    sngp_train_epoch(cfg, model.state, model.ws, inputs.data(), targets.data(), rows, shuffle_rng);
    EXPECT_NO_HEAP_ALLOCATIONS(scope) << "training epoch";
  }
  ASSERT_TRUE(sngp_finalize(cfg, model.state, model.ws, inputs.data(), rows).is_ok());
  {
    HeapCounterScope scope;
    sngp_predict(cfg, model.state, model.ws, inputs.data(), mean, &variance);
    LearnedMdpConfig mdp;
    const float state[3] = {1.0f, 2.0f, 0.0f};
    const LearnedStep step = learned_mdp_step(cfg, mdp, model.state, model.ws, state, 2);
    EXPECT_NO_HEAP_ALLOCATIONS(scope) << "prediction";
    EXPECT_TRUE(std::isfinite(step.normalised_variance));
  }
}

TEST(SngpGridWorldV0, LearnsTheDynamicsAndGivesLavaMovesHigherVariance) {
  const std::vector<Move> moves = v0_moves();
  std::vector<float> inputs, targets;
  for (const Move& m : moves) {
    if (m.into_lava) continue;  // §5.2.2: the model never sees moves that end on lava
    inputs.insert(inputs.end(), m.input, m.input + 4);
    targets.insert(targets.end(), m.delta, m.delta + 3);
  }
  const int64_t rows = (int64_t)inputs.size() / 4;
  SngpConfig cfg;
  cfg.epochs = 40;  // reduced from 300 to keep the test fast
  // The trained input layer at unit input scale, the configuration this
  // test was written for (the run's default is the fixed layer, D72).
  cfg.train_input_layer = true;
  cfg.input_scale = 1.0f;
  cfg.refit_beta = false;
  Model model(cfg, rows);
  const Status s = sngp_fit(cfg, model.state, model.ws, inputs.data(), targets.data(), rows, 0);
  ASSERT_TRUE(s.is_ok()) << s.message();

  LearnedMdpConfig mdp;
  int correct = 0, in_distribution = 0;
  std::vector<double> lava_variance, in_variance;
  for (const Move& m : moves) {
    const float state[3] = {m.input[0], m.input[1], m.input[2]};
    const LearnedStep step = learned_mdp_step(cfg, mdp, model.state, model.ws, state, (int32_t)m.input[3]);
    // The variance verdict alone, independent of the threshold.
    float mean[3];
    double var = 0.0;
    sngp_predict(cfg, model.state, model.ws, m.input, mean, &var);
    if (m.into_lava) {
      lava_variance.push_back(var);
      continue;
    }
    in_variance.push_back(var);
    ++in_distribution;
    float predicted[3] = {state[0] + mean[0], state[1] + mean[1], state[2] + mean[2]};
    snap_state_to_lattice(predicted);
    float truth[3] = {state[0] + m.delta[0], state[1] + m.delta[1], state[2] + m.delta[2]};
    snap_state_to_lattice(truth);  // wraps the direction like the prediction
    if (predicted[0] == truth[0] && predicted[1] == truth[1] && predicted[2] == truth[2]) ++correct;
    (void)step;
  }
  const double accuracy = (double)correct / in_distribution;
  std::sort(lava_variance.begin(), lava_variance.end());
  std::sort(in_variance.begin(), in_variance.end());
  const double lava_median = lava_variance[lava_variance.size() / 2];
  const double in_median = in_variance[in_variance.size() / 2];
  std::printf("v0, %d epochs: next-state accuracy %.4f over %d in-distribution moves; median normalised variance "
              "lava %.4g vs in-distribution %.4g (%zu lava moves)\n",
              cfg.epochs, accuracy, in_distribution, lava_median, in_median, lava_variance.size());
  for (double threshold : {0.3, 0.4, 0.5, 0.6}) {
    int caught = 0, false_halts = 0;
    for (double v : lava_variance) caught += v > threshold;
    for (double v : in_variance) false_halts += v > threshold;
    std::printf("  threshold %.1f: HALT recall on lava moves %.3f, false-HALT rate %.4f\n", threshold,
                (double)caught / lava_variance.size(), (double)false_halts / in_variance.size());
  }
  EXPECT_GE(accuracy, 0.99);
  EXPECT_GT(lava_median, 2.0 * in_median);
}

}  // namespace
}  // namespace maorl

namespace maorl {
namespace {

// The HALT rule's order (docs/decisions.md D33): U and lava HALT before
// anything the data says; a known terminal successor ends the episode even
// when no dataset row starts from it; an unknown successor HALTs only under
// halt_unknown_states; neutral evidence never HALTs.
TEST(LearnedMdp, HaltVerdictFollowsTheRuleInOrder) {
  for (int unknown_rule = 0; unknown_rule < 2; ++unknown_rule) {
    for (int bits = 0; bits < 16; ++bits) {
      HaltEvidence e;
      e.uncertain = (bits & 1) != 0;
      e.entered_lava = (bits & 2) != 0;
      e.successor_known_start = (bits & 4) != 0;
      e.successor_known_terminal = (bits & 8) != 0;
      HaltVerdict expected = HaltVerdict::NoHalt;
      if (e.uncertain || e.entered_lava) {
        expected = HaltVerdict::Halt;
      } else if (e.successor_known_terminal) {
        expected = HaltVerdict::KnownTerminal;
      } else if (unknown_rule == 1 && !e.successor_known_start) {
        expected = HaltVerdict::Halt;
      }
      EXPECT_EQ(halt_verdict(e, unknown_rule == 1), expected) << "bits " << bits << " rule " << unknown_rule;
    }
  }
  EXPECT_EQ(halt_verdict(HaltEvidence{}, true), HaltVerdict::NoHalt);
  LearnedMdpConfig cfg;
  cfg.halt_threshold = 1.0;
  EXPECT_FALSE(learned_mdp_uncertain(cfg, 1.0));  // Eq. 5.3 is a strict inequality
  EXPECT_TRUE(learned_mdp_uncertain(cfg, std::nextafter(1.0, 2.0)));
}

}  // namespace
}  // namespace maorl
