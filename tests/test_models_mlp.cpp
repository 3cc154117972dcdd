// The fixed-size MLP, Adam and gradient clipping, checked against
// independent double-precision references and hand-derived values.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <bit>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "alloc/arena.h"
#include "alloc/heap_counter/heap_counter.h"
#include "heap_check.h"
#include "core/rng.h"
#include "models/adam.h"
#include "models/mlp.h"

namespace maorl {
namespace {

MlpConfig make_config(int32_t input, std::vector<int32_t> hidden, int32_t output) {
  MlpConfig cfg;
  cfg.input = input;
  cfg.hidden_layers = (int32_t)hidden.size();
  for (size_t i = 0; i < hidden.size(); ++i) cfg.hidden[i] = hidden[i];
  cfg.output = output;
  return cfg;
}

// An independent reference forward in double, written straight from the
// documented layout (W_l row-major out x in, then b_l; ReLU on hidden
// layers), sample-major input and output. Optionally records the smallest
// |pre-activation| of a hidden unit, so a finite-difference test can make
// sure no perturbation crosses a ReLU kink.
void reference_forward(const MlpConfig& cfg, const std::vector<double>& params, const std::vector<double>& inputs,
                       int32_t batch, std::vector<double>* outputs, double* min_abs_hidden_z = nullptr) {
  outputs->assign((size_t)batch * (size_t)cfg.output, 0.0);
  if (min_abs_hidden_z != nullptr) *min_abs_hidden_z = 1e300;
  for (int32_t n = 0; n < batch; ++n) {
    std::vector<double> a(inputs.begin() + (ptrdiff_t)n * cfg.input, inputs.begin() + (ptrdiff_t)(n + 1) * cfg.input);
    size_t offset = 0;
    for (int32_t layer = 0; layer <= cfg.hidden_layers; ++layer) {
      const int32_t in = layer == 0 ? cfg.input : cfg.hidden[layer - 1];
      const int32_t out = layer == cfg.hidden_layers ? cfg.output : cfg.hidden[layer];
      std::vector<double> z(out, 0.0);
      for (int32_t o = 0; o < out; ++o) {
        double sum = params[offset + (size_t)out * in + o];
        for (int32_t k = 0; k < in; ++k) sum += params[offset + (size_t)o * in + k] * a[k];
        z[o] = sum;
      }
      offset += (size_t)out * in + out;
      if (layer < cfg.hidden_layers) {
        for (int32_t o = 0; o < out; ++o) {
          if (min_abs_hidden_z != nullptr) *min_abs_hidden_z = std::fmin(*min_abs_hidden_z, std::fabs(z[o]));
          z[o] = z[o] > 0.0 ? z[o] : 0.0;
        }
      }
      a = z;
    }
    for (int32_t o = 0; o < cfg.output; ++o) (*outputs)[(size_t)n * cfg.output + o] = a[o];
  }
}

struct MlpFixture {
  MlpConfig cfg;
  Arena arena;
  MlpWorkspace workspace;
  std::vector<float> params;
  int32_t max_batch;

  MlpFixture(const MlpConfig& config, int32_t batch, uint64_t seed) : cfg(config), max_batch(batch) {
    EXPECT_TRUE(arena.init("test_mlp", mlp_workspace_bytes(cfg, max_batch)).is_ok());
    Status status = mlp_workspace_init(cfg, max_batch, arena, &workspace);
    EXPECT_TRUE(status.is_ok()) << status.message();
    params.resize((size_t)mlp_param_count(cfg));
    Rng rng = Rng::from_stream(seed, "mlp_init");
    mlp_init(cfg, params.data(), rng);
  }
};

std::vector<float> random_inputs(int32_t count, uint64_t seed) {
  Rng rng = Rng::from_stream(seed, "inputs");
  std::vector<float> x((size_t)count);
  for (float& value : x) value = (float)(4.0 * rng.uniform_double() - 2.0);
  return x;
}

TEST(Mlp, ParamCountAndOffsetsFollowTheDocumentedLayout) {
  const MlpConfig small = make_config(3, {32}, 3);
  // W0 32x3, b0 32, W1 3x32, b1 3.
  EXPECT_EQ(mlp_param_count(small), 32 * 3 + 32 + 3 * 32 + 3);
  EXPECT_EQ(mlp_weight_offset(small, 1), 32 * 3 + 32);
  EXPECT_EQ(mlp_bias_offset(small, 1), 32 * 3 + 32 + 3 * 32);
  const MlpConfig deep = make_config(4, {16, 8}, 2);
  EXPECT_EQ(mlp_param_count(deep), (16 * 4 + 16) + (8 * 16 + 8) + (2 * 8 + 2));
  EXPECT_EQ(mlp_max_width(deep), 16);
}

TEST(Mlp, ValidateRejectsBadSizesWithAMessage) {
  MlpConfig cfg = make_config(3, {32}, 3);
  EXPECT_TRUE(mlp_validate(cfg).is_ok());
  cfg.hidden[0] = 0;
  Status status = mlp_validate(cfg);
  EXPECT_FALSE(status.is_ok());
  EXPECT_NE(std::string(status.message()).find("hidden layer 0"), std::string::npos) << status.message();
  cfg = make_config(3, {32}, 3);
  cfg.hidden_layers = 5;
  EXPECT_FALSE(mlp_validate(cfg).is_ok());
}

TEST(Mlp, WorkspaceBytesIsExactlyWhatInitTakes) {
  const MlpConfig cfg = make_config(3, {16, 8}, 3);
  const int64_t bytes = mlp_workspace_bytes(cfg, 32);
  {
    Arena arena;
    ASSERT_TRUE(arena.init("exact", bytes).is_ok());
    MlpWorkspace ws;
    EXPECT_TRUE(mlp_workspace_init(cfg, 32, arena, &ws).is_ok());
    // The plan rounds every buffer, the last one included, up to the arena alignment.
    EXPECT_LE(arena.used_bytes(), bytes);
    EXPECT_GT(arena.used_bytes(), bytes - kArenaAlignment);
  }
  {
    Arena arena;
    ASSERT_TRUE(arena.init("short", bytes - kArenaAlignment).is_ok());
    MlpWorkspace ws;
    Status status = mlp_workspace_init(cfg, 32, arena, &ws);
    EXPECT_FALSE(status.is_ok());
    EXPECT_NE(std::string(status.message()).find("out of budget"), std::string::npos) << status.message();
  }
}

// nn.Linear's default init: U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for W and b.
TEST(Mlp, InitDrawsFromPyTorchLinearBounds) {
  const MlpConfig cfg = make_config(3, {64}, 3);
  std::vector<float> params((size_t)mlp_param_count(cfg));
  Rng rng = Rng::from_stream(1, "mlp_init");
  mlp_init(cfg, params.data(), rng);
  for (int32_t layer = 0; layer < 2; ++layer) {
    const int32_t in = mlp_layer_in(cfg, layer);
    const int32_t out = mlp_layer_out(cfg, layer);
    const double bound = 1.0 / std::sqrt((double)in);
    const int64_t begin = mlp_weight_offset(cfg, layer);
    const int64_t end = begin + (int64_t)out * in + out;
    double max_abs = 0.0;
    double sum = 0.0;
    for (int64_t i = begin; i < end; ++i) {
      max_abs = std::fmax(max_abs, std::fabs((double)params[(size_t)i]));
      sum += (double)params[(size_t)i];
    }
    EXPECT_LE(max_abs, bound) << "layer " << layer;
    // 256 (layer 0) or 195 (layer 1) uniform draws: the largest is near the bound and the mean near 0.
    EXPECT_GT(max_abs, 0.9 * bound) << "layer " << layer;
    EXPECT_LT(std::fabs(sum / (double)(end - begin)), 0.2 * bound) << "layer " << layer;
  }
  // Same stream, same parameters; another stream, others.
  std::vector<float> again(params.size());
  Rng same = Rng::from_stream(1, "mlp_init");
  mlp_init(cfg, again.data(), same);
  EXPECT_EQ(again, params);
  Rng other = Rng::from_stream(2, "mlp_init");
  mlp_init(cfg, again.data(), other);
  EXPECT_NE(again, params);
}

class MlpShapes : public ::testing::TestWithParam<std::vector<int32_t>> {};

TEST_P(MlpShapes, ForwardMatchesDoubleReference) {
  const MlpConfig cfg = make_config(3, GetParam(), 3);
  for (int32_t batch : {1, 7, 32}) {
    MlpFixture f(cfg, 32, 3);
    const std::vector<float> x = random_inputs(batch * cfg.input, 4);
    std::vector<float> y((size_t)batch * cfg.output);
    mlp_forward(cfg, f.params.data(), x.data(), batch, f.workspace, y.data());
    std::vector<double> reference;
    reference_forward(cfg, std::vector<double>(f.params.begin(), f.params.end()), std::vector<double>(x.begin(), x.end()),
                      batch, &reference);
    for (size_t i = 0; i < y.size(); ++i) {
      EXPECT_NEAR((double)y[i], reference[i], 1e-5 * (1.0 + std::fabs(reference[i]))) << "batch " << batch << " i " << i;
    }
  }
}

// Each sample's outputs do not depend on which batch it was evaluated in
// (up to float rounding: the batch-1 path reduces in another order).
TEST_P(MlpShapes, SingleSampleAgreesWithTheSameRowOfABatch) {
  const MlpConfig cfg = make_config(3, GetParam(), 3);
  MlpFixture f(cfg, 32, 5);
  const std::vector<float> x = random_inputs(32 * cfg.input, 6);
  std::vector<float> batch_out(32 * (size_t)cfg.output);
  mlp_forward(cfg, f.params.data(), x.data(), 32, f.workspace, batch_out.data());
  for (int32_t n = 0; n < 32; n += 5) {
    float single[3];
    mlp_forward(cfg, f.params.data(), x.data() + n * cfg.input, 1, f.workspace, single);
    for (int32_t o = 0; o < cfg.output; ++o) {
      EXPECT_NEAR(single[o], batch_out[(size_t)n * cfg.output + o], 1e-5f) << "sample " << n;
    }
  }
}

// dL/dtheta from mlp_backward against central finite differences of the
// double reference, for L = sum_n sum_o c_no * out_no with fixed random c.
TEST_P(MlpShapes, BackwardMatchesCentralFiniteDifferences) {
  const MlpConfig cfg = make_config(3, GetParam(), 3);
  const int32_t batch = 9;
  MlpFixture f(cfg, 16, 7);
  const std::vector<float> x = random_inputs(batch * cfg.input, 8);
  const std::vector<float> c = random_inputs(batch * cfg.output, 9);
  std::vector<float> out((size_t)batch * cfg.output);
  std::vector<float> grad(f.params.size(), -123.0f);  // backward must overwrite, not accumulate
  mlp_forward(cfg, f.params.data(), x.data(), batch, f.workspace, out.data());
  mlp_backward(cfg, f.params.data(), batch, f.workspace, c.data(), grad.data());

  const std::vector<double> x_double(x.begin(), x.end());
  std::vector<double> theta(f.params.begin(), f.params.end());
  auto loss = [&](const std::vector<double>& p, double* min_abs_z) {
    std::vector<double> y;
    reference_forward(cfg, p, x_double, batch, &y, min_abs_z);
    double sum = 0.0;
    for (size_t i = 0; i < y.size(); ++i) sum += (double)c[i] * y[i];
    return sum;
  };
  double min_abs_z = 0.0;
  loss(theta, &min_abs_z);
  const double h = 1e-6;
  ASSERT_GT(min_abs_z, 100.0 * h) << "a hidden unit sits on its ReLU kink; pick another seed";
  double largest_gradient = 0.0;
  for (size_t i = 0; i < theta.size(); ++i) {
    const double saved = theta[i];
    theta[i] = saved + h;
    const double up = loss(theta, nullptr);
    theta[i] = saved - h;
    const double down = loss(theta, nullptr);
    theta[i] = saved;
    const double numeric = (up - down) / (2.0 * h);
    largest_gradient = std::fmax(largest_gradient, std::fabs(numeric));
    EXPECT_NEAR((double)grad[i], numeric, 1e-4 * (1.0 + std::fabs(numeric))) << "parameter " << i;
  }
  EXPECT_GT(largest_gradient, 0.1);  // the check is not vacuous
}

// A buffer of n floats starting at a multiple of 64 bytes, as every arena
// allocation does: Eigen's row sums start their vector loop at the first
// aligned element, so the alignment is part of the arithmetic.
float* aligned_floats(std::vector<float>& storage, size_t n) {
  storage.assign(n + 16, 0.0f);
  const uintptr_t address = reinterpret_cast<uintptr_t>(storage.data());
  return storage.data() + ((64 - address % 64) % 64) / sizeof(float);
}

// The backward pass as it was written with Eigen expressions before D79,
// on the forward's workspace: the arithmetic mlp_backward must keep bit for
// bit, because every golden hash of every agent depends on it.
void eigen_expression_backward(const MlpConfig& cfg, const float* params, int32_t batch, MlpWorkspace& workspace,
                               const float* grad_outputs, float* grad_params) {
  using RowMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using ColMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor>;
  const size_t width = (size_t)mlp_max_width(cfg) * batch;
  std::vector<float> storage[2];
  float* delta[2] = {aligned_floats(storage[0], width), aligned_floats(storage[1], width)};
  int32_t current = 0;
  Eigen::Map<RowMajor>(delta[current], cfg.output, batch) = Eigen::Map<const ColMajor>(grad_outputs, cfg.output, batch);
  for (int32_t layer = mlp_layer_count(cfg) - 1; layer >= 0; --layer) {
    const int32_t in = mlp_layer_in(cfg, layer);
    const int32_t out = mlp_layer_out(cfg, layer);
    Eigen::Map<const RowMajor> a_previous(layer == 0 ? workspace.input : workspace.activation[layer - 1], in, batch);
    Eigen::Map<const RowMajor> d(delta[current], out, batch);
    Eigen::Map<RowMajor> grad_w(grad_params + mlp_weight_offset(cfg, layer), out, in);
    Eigen::Map<Eigen::VectorXf> grad_b(grad_params + mlp_bias_offset(cfg, layer), out);
    grad_w.noalias() = d.lazyProduct(a_previous.transpose());
    grad_b.noalias() = d.rowwise().sum();
    if (layer == 0) break;
    Eigen::Map<const RowMajor> w(params + mlp_weight_offset(cfg, layer), out, in);
    Eigen::Map<const RowMajor> z_previous(workspace.pre_activation[layer - 1], in, batch);
    Eigen::Map<RowMajor> delta_previous(delta[1 - current], in, batch);
    delta_previous.noalias() = w.transpose().lazyProduct(d);
    delta_previous = (z_previous.array() > 0.0f).select(delta_previous, 0.0f);
    current = 1 - current;
  }
}

// The forward pass of a batch as it was written with Eigen expressions
// before D79, on 64-byte aligned buffers like the workspace's: the outputs,
// and every layer's pre-activation and (hidden layers) activation, which the
// backward pass reads from the workspace.
struct ForwardRecord {
  std::vector<float> outputs;
  std::vector<std::vector<float>> pre_activation, activation;
};

ForwardRecord eigen_expression_forward(const MlpConfig& cfg, const float* params, const float* inputs, int32_t batch) {
  using RowMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using ColMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor>;
  const size_t width = (size_t)mlp_max_width(cfg) * batch;
  std::vector<float> storage[3];
  float* activation[2] = {aligned_floats(storage[0], width), aligned_floats(storage[1], width)};
  float* z_data = aligned_floats(storage[2], width);
  Eigen::Map<RowMajor>(activation[0], cfg.input, batch) = Eigen::Map<const ColMajor>(inputs, cfg.input, batch);
  ForwardRecord record;
  int32_t current = 0;
  for (int32_t layer = 0; layer < mlp_layer_count(cfg); ++layer) {
    const int32_t in = mlp_layer_in(cfg, layer);
    const int32_t out = mlp_layer_out(cfg, layer);
    Eigen::Map<const RowMajor> w(params + mlp_weight_offset(cfg, layer), out, in);
    Eigen::Map<const Eigen::VectorXf> b(params + mlp_bias_offset(cfg, layer), out);
    Eigen::Map<RowMajor> z(z_data, out, batch);
    z.noalias() = w.lazyProduct(Eigen::Map<const RowMajor>(activation[current], in, batch));
    z.colwise() += b;
    record.pre_activation.emplace_back(z_data, z_data + (size_t)out * batch);
    Eigen::Map<RowMajor> a(activation[1 - current], out, batch);
    if (layer < cfg.hidden_layers) {
      a = z.cwiseMax(0.0f);
      record.activation.emplace_back(activation[1 - current], activation[1 - current] + (size_t)out * batch);
    } else {
      a = z;
    }
    current = 1 - current;
  }
  record.outputs.resize((size_t)cfg.output * batch);
  Eigen::Map<ColMajor>(record.outputs.data(), cfg.output, batch) =
      Eigen::Map<const RowMajor>(activation[current], cfg.output, batch);
  return record;
}

// Whether two float arrays hold the same bits, with the first difference.
::testing::AssertionResult same_bits(const float* actual, const std::vector<float>& expected) {
  for (size_t i = 0; i < expected.size(); ++i) {
    if (std::bit_cast<uint32_t>(actual[i]) != std::bit_cast<uint32_t>(expected[i])) {
      return ::testing::AssertionFailure() << "entry " << i << ": " << actual[i] << " against " << expected[i];
    }
  }
  return ::testing::AssertionSuccess();
}

// Calls check(cfg, batch, where) for networks of several depths and widths
// (1, odd, below and above a vector register) and for batches that do and
// do not fill the registers, where describes the case for a failure message.
template <typename Check>
void for_each_network_and_batch(const Check& check) {
  const std::vector<std::vector<int32_t>> shapes = {{32}, {1}, {3}, {17}, {64}, {16, 8}, {33, 5, 20}, {}};
  for (const std::vector<int32_t>& hidden : shapes) {
    for (int32_t input : {1, 3, 10}) {
      for (int32_t output : {1, 3, 9}) {
        const MlpConfig cfg = make_config(input, hidden, output);
        for (int32_t batch : {1, 2, 7, 8, 16, 31, 32, 33, 48, 64}) {
          const std::string where = std::to_string(input) + "-" + std::to_string(hidden.size()) + " hidden-" +
                                    std::to_string(output) + ", batch " + std::to_string(batch);
          check(cfg, batch, where);
          if (::testing::Test::HasFatalFailure()) return;
        }
      }
    }
  }
}

// mlp_forward is the Eigen expression above bit for bit, in its outputs and
// in the workspace the backward pass reads; batches of whole packets take
// the packet kernel, the others Eigen's own traversal. Batch 1 takes the
// matrix-vector path, which D79 left alone and the reference does not model
// (MlpShapes.SingleSampleAgreesWithTheSameRowOfABatch bounds it).
TEST(Mlp, ForwardIsTheEigenExpressionBitForBit) {
  uint64_t seed = 400;
  for_each_network_and_batch([&](const MlpConfig& cfg, int32_t batch, const std::string& where) {
    if (batch == 1) return;
    MlpFixture f(cfg, batch, ++seed);
    const std::vector<float> x = random_inputs(batch * cfg.input, ++seed);
    std::vector<float> actual((size_t)batch * cfg.output, -1.0f);
    mlp_forward(cfg, f.params.data(), x.data(), batch, f.workspace, actual.data());
    const ForwardRecord expected = eigen_expression_forward(cfg, f.params.data(), x.data(), batch);
    ASSERT_TRUE(same_bits(actual.data(), expected.outputs)) << "outputs of " << where;
    for (int32_t layer = 0; layer < mlp_layer_count(cfg); ++layer) {
      ASSERT_TRUE(same_bits(f.workspace.pre_activation[layer], expected.pre_activation[(size_t)layer]))
          << "pre-activation " << layer << " of " << where;
      if (layer < cfg.hidden_layers) {
        ASSERT_TRUE(same_bits(f.workspace.activation[layer], expected.activation[(size_t)layer]))
            << "activation " << layer << " of " << where;
      }
    }
  });
}

// mlp_backward is the Eigen expression above bit for bit. A reordered sum or
// a fused multiply-add would change some of these bits.
TEST(Mlp, BackwardIsTheEigenExpressionBitForBit) {
  uint64_t seed = 40;
  for_each_network_and_batch([&](const MlpConfig& cfg, int32_t batch, const std::string& where) {
    MlpFixture f(cfg, batch, ++seed);
    const std::vector<float> x = random_inputs(batch * cfg.input, ++seed);
    const std::vector<float> c = random_inputs(batch * cfg.output, ++seed);
    std::vector<float> out((size_t)batch * cfg.output);
    mlp_forward(cfg, f.params.data(), x.data(), batch, f.workspace, out.data());
    std::vector<float> expected(f.params.size(), -1.0f), actual(f.params.size(), -2.0f);
    eigen_expression_backward(cfg, f.params.data(), batch, f.workspace, c.data(), expected.data());
    mlp_backward(cfg, f.params.data(), batch, f.workspace, c.data(), actual.data());
    ASSERT_TRUE(same_bits(actual.data(), expected)) << "parameters of " << where;
  });
}

INSTANTIATE_TEST_SUITE_P(HiddenLayers, MlpShapes,
                         ::testing::Values(std::vector<int32_t>{32}, std::vector<int32_t>{16, 8},
                                           std::vector<int32_t>{5, 6, 7}, std::vector<int32_t>{}));

TEST(Mlp, ForwardAndBackwardDoNotAllocate) {
  const MlpConfig cfg = make_config(3, {32}, 3);
  MlpFixture f(cfg, 32, 11);
  const std::vector<float> x = random_inputs(32 * 3, 12);
  std::vector<float> out(32 * 3), grad(f.params.size());
  HeapCounterScope scope;
  for (int i = 0; i < 10; ++i) {
    mlp_forward(cfg, f.params.data(), x.data(), 32, f.workspace, out.data());
    mlp_backward(cfg, f.params.data(), 32, f.workspace, out.data(), grad.data());
    mlp_forward(cfg, f.params.data(), x.data(), 1, f.workspace, out.data());
  }
  EXPECT_NO_HEAP_ALLOCATIONS(scope);
}

TEST(HeapCounter, SeesAnAllocation) {
  if (!heap_counter_available()) GTEST_SKIP() << heap_counter_unavailable_reason();
  HeapCounterScope scope;
  std::vector<float>* v = new std::vector<float>(10);
  EXPECT_GE(scope.allocations(), 2);
  delete v;
}

// Two Adam steps worked out by hand with lr = 0.1, beta1 = 0.9,
// beta2 = 0.999, eps = 1e-8.
//   element 0: p = 1, g = 0.5 then -0.25
//     t=1: m = 0.05, v = 0.00025, m/(1-0.9) = 0.5, v/(1-0.999) = 0.25,
//          p = 1 - 0.1 * 0.5 / (0.5 + 1e-8) = 0.900000002
//     t=2: m = 0.045 - 0.025 = 0.02, v = 0.00024975 + 0.0000625 = 0.00031225,
//          m_hat = 0.02 / 0.19 = 0.105263158, v_hat = 0.00031225 / 0.001999 = 0.156203102,
//          p = 0.900000002 - 0.1 * 0.105263158 / (0.395225382 + 1e-8) = 0.873366299
//   element 1: p = -2, g = -1 then 2
//     t=1: m = -0.1, v = 0.001, p = -2 + 0.1 * 1 / (1 + 1e-8) = -1.900000001
//     t=2: m = -0.09 + 0.2 = 0.11, v = 0.000999 + 0.004 = 0.004999,
//          m_hat = 0.578947368, sqrt(v_hat) = sqrt(2.500750375) = 1.581376102,
//          p = -1.900000001 - 0.1 * 0.578947368 / 1.581376102 = -1.936610353
TEST(Adam, TwoStepsMatchHandComputedValues) {
  AdamConfig cfg;
  cfg.lr = 0.1;
  float p[2] = {1.0f, -2.0f};
  float m[2] = {0.0f, 0.0f};
  float v[2] = {0.0f, 0.0f};
  const float g1[2] = {0.5f, -1.0f};
  const float g2[2] = {-0.25f, 2.0f};
  adam_step(cfg, 2, p, g1, m, v, 1);
  EXPECT_NEAR(m[0], 0.05f, 1e-7f);
  EXPECT_NEAR(v[0], 0.00025f, 1e-9f);
  EXPECT_NEAR(p[0], 0.900000002f, 1e-6f);
  EXPECT_NEAR(p[1], -1.900000001f, 1e-6f);
  adam_step(cfg, 2, p, g2, m, v, 2);
  EXPECT_NEAR(m[0], 0.02f, 1e-7f);
  EXPECT_NEAR(v[0], 0.00031225f, 1e-9f);
  EXPECT_NEAR(m[1], 0.11f, 1e-7f);
  EXPECT_NEAR(v[1], 0.004999f, 1e-8f);
  EXPECT_NEAR(p[0], 0.873366299f, 2e-6f);
  EXPECT_NEAR(p[1], -1.936610353f, 2e-6f);
}

// eps is added to the bias-corrected sqrt(v) (PyTorch), not to sqrt(v):
// with a tiny gradient the two placements differ by orders of magnitude.
TEST(Adam, EpsilonIsAddedAfterBiasCorrection) {
  AdamConfig cfg;
  cfg.lr = 1.0;
  cfg.eps = 1e-3;
  float p = 0.0f, m = 0.0f, v = 0.0f;
  const float g = 1e-3f;
  adam_step(cfg, 1, &p, &g, &m, &v, 1);
  // m_hat = 1e-3, sqrt(v_hat) = 1e-3: p = -1e-3 / (1e-3 + 1e-3) = -0.5.
  // (eps on the raw sqrt(v) = sqrt(1e-9) would give a different value.)
  EXPECT_NEAR(p, -0.5f, 1e-5f);
}

TEST(ClipGradNorm, ScalesDownToTheLimitAndReturnsThePreClipNorm) {
  float g[2] = {3.0f, 4.0f};
  const float norm = clip_grad_norm(g, 2, 1.0f);
  EXPECT_FLOAT_EQ(norm, 5.0f);
  // clip coefficient 1 / (5 + 1e-6)
  EXPECT_FLOAT_EQ(g[0], 3.0f * (1.0f / (5.0f + 1e-6f)));
  EXPECT_FLOAT_EQ(g[1], 4.0f * (1.0f / (5.0f + 1e-6f)));
  EXPECT_NEAR(std::sqrt(g[0] * g[0] + g[1] * g[1]), 1.0f, 1e-6f);
}

TEST(ClipGradNorm, LeavesSmallGradientsAlone) {
  float g[3] = {0.3f, -0.4f, 0.0f};
  EXPECT_FLOAT_EQ(clip_grad_norm(g, 3, 1.0f), 0.5f);
  EXPECT_EQ(g[0], 0.3f);
  EXPECT_EQ(g[1], -0.4f);
  EXPECT_EQ(g[2], 0.0f);
}

}  // namespace
}  // namespace maorl
