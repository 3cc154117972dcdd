#include "models/mlp.h"

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <cstring>

namespace maorl {

namespace {

using MatrixRowMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using WeightMap = Eigen::Map<MatrixRowMajor, Eigen::Unaligned>;
using ConstWeightMap = Eigen::Map<const MatrixRowMajor, Eigen::Unaligned>;
// Workspace activations are feature-major: features x batch, row-major, so
// every product vectorises along the batch (32 samples = 4 AVX packets)
// rather than along a layer only 3 units wide.
using BatchMap = Eigen::Map<MatrixRowMajor, Eigen::Unaligned>;
using ConstBatchMap = Eigen::Map<const MatrixRowMajor, Eigen::Unaligned>;
// The caller's batches are sample-major (batch x features, row-major);
// to_feature_major and to_sample_major copy between the two.
using VectorMap = Eigen::Map<Eigen::VectorXf, Eigen::Unaligned>;
using ConstVectorMap = Eigen::Map<const Eigen::VectorXf, Eigen::Unaligned>;

// Every workspace buffer is one arena allocation, rounded up to the arena's alignment.
int64_t buffer_bytes(int64_t floats) { return align_up(floats * (int64_t)sizeof(float), kArenaAlignment); }

// Eigen's packet type at this build's instruction-set level (4, 8 or 16
// floats), and whether Eigen vectorises at all.
using Packet = Eigen::internal::packet_traits<float>::type;
constexpr int32_t kPacket = Eigen::internal::packet_traits<float>::size;
constexpr bool kVectorised = Eigen::internal::packet_traits<float>::Vectorizable;

// kRows rows of z = W a + b, packet by packet along the batch, and of the
// hidden activation relu(z) when activation is not null: the arithmetic of
// Eigen's lazyProduct for this shape (etor_product_packet_impl<RowMajor>),
// every output packet starting from +0 and accumulating pmadd(W(o, k), a(k,
// b..b+P), acc) in order k = 0, ..., in - 1, with Eigen's own pset1, ploadu
// and pmadd, so the fused or unfused multiply-add is the one Eigen would use
// at this level; then the bias as `z.colwise() += b` adds it, padd(z, b(o)),
// and the ReLU as `z.cwiseMax(0.0f)` takes it, pmax(z, 0). Eigen runs one
// dependent chain of multiply-adds at a time, which leaves the CPU waiting
// on their latency, and makes a pass of its own for the bias and one for
// the ReLU; here 2 kRows chains are in flight and the three are one pass
// (docs/performance.md, D79).
template <int32_t kRows>
void rows_by_packets(const float* w, const float* bias, const float* a, int32_t in, int32_t batch, float* z,
                     float* activation) {
  using Eigen::internal::padd;
  using Eigen::internal::pmadd;
  using Eigen::internal::pset1;
  const Packet zero = pset1<Packet>(0.0f);
  auto finish = [&](int32_t r, int32_t j, Packet acc) {
    const Packet value = padd(acc, pset1<Packet>(bias[r]));
    const int64_t at = (int64_t)r * batch + (int64_t)j * kPacket;
    Eigen::internal::pstoreu(z + at, value);
    if (activation != nullptr) Eigen::internal::pstoreu(activation + at, Eigen::internal::pmax(value, zero));
  };
  const int32_t packets = batch / kPacket;
  int32_t j = 0;
  for (; j + 2 <= packets; j += 2) {
    Packet acc[kRows][2];
    for (int32_t r = 0; r < kRows; ++r) acc[r][0] = acc[r][1] = zero;
    for (int32_t k = 0; k < in; ++k) {
      const float* column = a + (int64_t)k * batch + (int64_t)j * kPacket;
      const Packet x0 = Eigen::internal::ploadu<Packet>(column);
      const Packet x1 = Eigen::internal::ploadu<Packet>(column + kPacket);
      for (int32_t r = 0; r < kRows; ++r) {
        const Packet weight = pset1<Packet>(w[(int64_t)r * in + k]);
        acc[r][0] = pmadd(weight, x0, acc[r][0]);
        acc[r][1] = pmadd(weight, x1, acc[r][1]);
      }
    }
    for (int32_t r = 0; r < kRows; ++r) {
      finish(r, j, acc[r][0]);
      finish(r, j + 1, acc[r][1]);
    }
  }
  if (j < packets) {
    Packet acc[kRows];
    for (int32_t r = 0; r < kRows; ++r) acc[r] = zero;
    for (int32_t k = 0; k < in; ++k) {
      const Packet x = Eigen::internal::ploadu<Packet>(a + (int64_t)k * batch + (int64_t)j * kPacket);
      for (int32_t r = 0; r < kRows; ++r) acc[r] = pmadd(pset1<Packet>(w[(int64_t)r * in + k]), x, acc[r]);
    }
    for (int32_t r = 0; r < kRows; ++r) finish(r, j, acc[r]);
  }
}

// z = W a + b and, when activation is not null, activation = relu(z) (W out
// x in row-major, a in x batch and z out x batch row-major) when Eigen would
// compute every entry of each of its three expressions by packets: a
// vectorised build, a batch that is a whole number of packets and z and
// activation rows that are then all packet-aligned (arena buffers), so
// Eigen's traversals have neither a scalar head nor a scalar tail. Returns
// false otherwise, and the caller keeps Eigen's expressions.
// Mlp.ForwardIsTheEigenExpressionBitForBit checks the two agree on every
// shape it draws.
bool layer_by_packets(const float* w, const float* bias, const float* a, int32_t out, int32_t in, int32_t batch,
                      float* z, float* activation) {
  const uintptr_t packet_bytes = (uintptr_t)(kPacket * sizeof(float));
  if (!kVectorised || batch % kPacket != 0 || reinterpret_cast<uintptr_t>(z) % packet_bytes != 0 ||
      (activation != nullptr && reinterpret_cast<uintptr_t>(activation) % packet_bytes != 0)) {
    return false;
  }
  int32_t o = 0;
  for (; o + 4 <= out; o += 4) {
    rows_by_packets<4>(w + (int64_t)o * in, bias + o, a, in, batch, z + (int64_t)o * batch,
                       activation != nullptr ? activation + (int64_t)o * batch : nullptr);
  }
  const float* w_rest = w + (int64_t)o * in;
  float* z_rest = z + (int64_t)o * batch;
  float* activation_rest = activation != nullptr ? activation + (int64_t)o * batch : nullptr;
  switch (out - o) {
    case 3: rows_by_packets<3>(w_rest, bias + o, a, in, batch, z_rest, activation_rest); break;
    case 2: rows_by_packets<2>(w_rest, bias + o, a, in, batch, z_rest, activation_rest); break;
    case 1: rows_by_packets<1>(w_rest, bias + o, a, in, batch, z_rest, activation_rest); break;
    default: break;
  }
  return true;
}

// dL/dz_{l-1} = (W^T delta) * [z_{l-1} > 0] (PyTorch's threshold_backward:
// the derivative at 0 is taken as 0), with W out x in row-major and delta,
// z and the result features x batch row-major.
//
// The arithmetic is exactly that of Eigen's w.transpose().lazyProduct(delta)
// followed by a select, which this replaces: W^T is column-major and the
// destination row-major, so Eigen evaluates every entry as its own strided
// dot product, sum_k W(k, i) delta(k, b) from the k = 0 product in order k =
// 1, ..., out - 1 (the default-traversal redux), a scalar loop that took about
// 60% of the backward pass (docs/performance.md, D79). Here the same products
// are added in the same order, but along a whole row of the batch at once, so
// the compiler vectorises along b; with -ffp-contract=off the multiply and the
// add stay two roundings, as in Eigen. Mlp.BackwardIsTheEigenExpressionBitForBit
// compares the two on every shape it draws.
void backpropagate_through_layer(const float* w, const float* delta, const float* z_previous, int32_t out, int32_t in,
                                 int32_t batch, float* delta_previous) {
  for (int32_t i = 0; i < in; ++i) {
    float* row = delta_previous + (int64_t)i * batch;
    const float w0 = w[i];
    for (int32_t b = 0; b < batch; ++b) row[b] = w0 * delta[b];
    for (int32_t k = 1; k < out; ++k) {
      const float wk = w[(int64_t)k * in + i];
      const float* delta_k = delta + (int64_t)k * batch;
      for (int32_t b = 0; b < batch; ++b) row[b] = row[b] + wk * delta_k[b];
    }
    const float* z = z_previous + (int64_t)i * batch;
    for (int32_t b = 0; b < batch; ++b) row[b] = z[b] > 0.0f ? row[b] : 0.0f;
  }
}

// The copies between the callers' sample-major batches (batch x features)
// and the feature-major workspace (features x batch), one sample at a time.
// With the feature count fixed at compile time (the GridWorld's 3 inputs and
// 3 actions, and 1-4 generally) the compiler vectorises the interleaving;
// otherwise it is a strided scalar copy. A copy moves no bit.
template <int32_t kFeatures, bool kToFeatureMajor>
void copy_layout(const float* src, int32_t batch, int32_t features, float* dst) {
  const int32_t count = kFeatures > 0 ? kFeatures : features;
  for (int32_t b = 0; b < batch; ++b) {
    for (int32_t f = 0; f < count; ++f) {
      const int64_t sample_major = (int64_t)b * count + f;
      const int64_t feature_major = (int64_t)f * batch + b;
      if (kToFeatureMajor) {
        dst[feature_major] = src[sample_major];
      } else {
        dst[sample_major] = src[feature_major];
      }
    }
  }
}

template <bool kToFeatureMajor>
void copy_layout_for(const float* src, int32_t batch, int32_t features, float* dst) {
  switch (features) {
    case 1: std::memcpy(dst, src, sizeof(float) * (size_t)batch); break;
    case 2: copy_layout<2, kToFeatureMajor>(src, batch, features, dst); break;
    case 3: copy_layout<3, kToFeatureMajor>(src, batch, features, dst); break;
    case 4: copy_layout<4, kToFeatureMajor>(src, batch, features, dst); break;
    default: copy_layout<0, kToFeatureMajor>(src, batch, features, dst); break;
  }
}

void to_feature_major(const float* src, int32_t batch, int32_t features, float* dst) {
  copy_layout_for<true>(src, batch, features, dst);
}

void to_sample_major(const float* src, int32_t features, int32_t batch, float* dst) {
  copy_layout_for<false>(src, batch, features, dst);
}

// Every layer's widths and parameter offsets, worked out once per pass: the
// passes called mlp_weight_offset (a loop over the layers before) for every
// layer, which was not inlined and took about 5% of a DQN step (perf, D79).
struct LayerShape {
  int32_t in;
  int32_t out;
  int64_t weight;  // offset of W; b follows at weight + out * in
};

int32_t layer_shapes(const MlpConfig& cfg, LayerShape* shapes) {
  const int32_t count = cfg.hidden_layers + 1;
  int64_t offset = 0;
  for (int32_t layer = 0; layer < count; ++layer) {
    const int32_t in = mlp_layer_in(cfg, layer);
    const int32_t out = mlp_layer_out(cfg, layer);
    shapes[layer] = LayerShape{in, out, offset};
    offset += (int64_t)out * in + out;
  }
  return count;
}

}  // namespace

Status mlp_validate(const MlpConfig& cfg) {
  if (cfg.hidden_layers < 0 || cfg.hidden_layers > kMlpMaxHiddenLayers) {
    return Status::error("the network has %d hidden layers; between 0 and %d are supported", cfg.hidden_layers,
                         kMlpMaxHiddenLayers);
  }
  if (cfg.input < 1 || cfg.output < 1) {
    return Status::error("the network needs at least one input and one output (got %d inputs, %d outputs)",
                         cfg.input, cfg.output);
  }
  for (int32_t i = 0; i < cfg.hidden_layers; ++i) {
    if (cfg.hidden[i] < 1) {
      return Status::error("hidden layer %d of the network has width %d; every width must be at least 1", i,
                           cfg.hidden[i]);
    }
  }
  return Status::ok();
}

int32_t mlp_layer_in(const MlpConfig& cfg, int32_t layer) {
  MAORL_ASSERT(layer >= 0 && layer < mlp_layer_count(cfg));
  return layer == 0 ? cfg.input : cfg.hidden[layer - 1];
}

int32_t mlp_layer_out(const MlpConfig& cfg, int32_t layer) {
  MAORL_ASSERT(layer >= 0 && layer < mlp_layer_count(cfg));
  return layer == cfg.hidden_layers ? cfg.output : cfg.hidden[layer];
}

int64_t mlp_weight_offset(const MlpConfig& cfg, int32_t layer) {
  int64_t offset = 0;
  for (int32_t l = 0; l < layer; ++l) {
    const int64_t in = mlp_layer_in(cfg, l);
    const int64_t out = mlp_layer_out(cfg, l);
    offset += out * in + out;
  }
  return offset;
}

int64_t mlp_bias_offset(const MlpConfig& cfg, int32_t layer) {
  return mlp_weight_offset(cfg, layer) + (int64_t)mlp_layer_out(cfg, layer) * mlp_layer_in(cfg, layer);
}

int64_t mlp_param_count(const MlpConfig& cfg) { return mlp_weight_offset(cfg, mlp_layer_count(cfg)); }

int32_t mlp_max_width(const MlpConfig& cfg) {
  int32_t width = cfg.input > cfg.output ? cfg.input : cfg.output;
  for (int32_t i = 0; i < cfg.hidden_layers; ++i) width = cfg.hidden[i] > width ? cfg.hidden[i] : width;
  return width;
}

void mlp_init(const MlpConfig& cfg, float* params, Rng& rng) {
  for (int32_t layer = 0; layer < mlp_layer_count(cfg); ++layer) {
    const int64_t in = mlp_layer_in(cfg, layer);
    const int64_t out = mlp_layer_out(cfg, layer);
    // nn.Linear.reset_parameters: kaiming_uniform_(a = sqrt(5)) gives the
    // bound gain * sqrt(3 / fan_in) with gain = sqrt(2 / (1 + 5)), which is
    // 1 / sqrt(fan_in); the bias uses the same bound.
    const float bound = 1.0f / std::sqrt((float)in);
    float* w = params + mlp_weight_offset(cfg, layer);
    for (int64_t i = 0; i < out * in + out; ++i) w[i] = (2.0f * rng.uniform_float() - 1.0f) * bound;
  }
}

int64_t mlp_workspace_bytes(const MlpConfig& cfg, int32_t max_batch) {
  int64_t bytes = buffer_bytes((int64_t)cfg.input * max_batch);
  for (int32_t layer = 0; layer < mlp_layer_count(cfg); ++layer) {
    const int64_t out = mlp_layer_out(cfg, layer);
    bytes += buffer_bytes(out * max_batch);                               // pre-activation
    if (layer < cfg.hidden_layers) bytes += buffer_bytes(out * max_batch);  // activation
  }
  bytes += 2 * buffer_bytes((int64_t)mlp_max_width(cfg) * max_batch);
  return bytes;
}

Status mlp_workspace_init(const MlpConfig& cfg, int32_t max_batch, Arena& arena, MlpWorkspace* workspace) {
  MAORL_TRY(mlp_validate(cfg));
  if (max_batch < 1) return Status::error("the network workspace needs a batch size of at least 1 (got %d)", max_batch);
  *workspace = MlpWorkspace{};
  workspace->max_batch = max_batch;
  MAORL_TRY(arena.allocate((int64_t)cfg.input * max_batch, &workspace->input));
  for (int32_t layer = 0; layer < mlp_layer_count(cfg); ++layer) {
    const int64_t out = mlp_layer_out(cfg, layer);
    MAORL_TRY(arena.allocate(out * max_batch, &workspace->pre_activation[layer]));
    if (layer < cfg.hidden_layers) MAORL_TRY(arena.allocate(out * max_batch, &workspace->activation[layer]));
  }
  const int64_t width = mlp_max_width(cfg);
  MAORL_TRY(arena.allocate(width * max_batch, &workspace->delta[0]));
  MAORL_TRY(arena.allocate(width * max_batch, &workspace->delta[1]));
  return Status::ok();
}

void mlp_forward(const MlpConfig& cfg, const float* params, const float* inputs, int32_t batch,
                 MlpWorkspace& workspace, float* outputs) {
  MAORL_ASSERT(batch >= 1 && batch <= workspace.max_batch);
  workspace.batch = batch;
  to_feature_major(inputs, batch, cfg.input, workspace.input);

  LayerShape shapes[kMlpMaxLayers];
  const int32_t layers = layer_shapes(cfg, shapes);
  const float* previous = workspace.input;
  for (int32_t layer = 0; layer < layers; ++layer) {
    const int32_t in = shapes[layer].in;
    const int32_t out = shapes[layer].out;
    ConstWeightMap w(params + shapes[layer].weight, out, in);
    ConstVectorMap b(params + shapes[layer].weight + (int64_t)out * in, out);
    ConstBatchMap a_previous(previous, in, batch);
    BatchMap z(workspace.pre_activation[layer], out, batch);
    // z = W a + b, one sample per column.
    if (batch == 1) {
      // A single state (the greedy action of every environment step): a
      // matrix-vector product vectorised along each row of W is several
      // times faster than the batch path, which has nothing to vectorise
      // along. Both views are the same memory when the batch is 1.
      VectorMap z_vector(workspace.pre_activation[layer], out);
      z_vector.noalias() = w.lazyProduct(ConstVectorMap(previous, in));
      z_vector += b;
    } else {
      float* activation = layer < cfg.hidden_layers ? workspace.activation[layer] : nullptr;
      if (layer_by_packets(w.data(), b.data(), previous, out, in, batch, workspace.pre_activation[layer],
                           activation)) {
        if (activation != nullptr) previous = activation;
        continue;
      }
      z.noalias() = w.lazyProduct(a_previous);
      z.colwise() += b;
    }
    if (layer < cfg.hidden_layers) {
      BatchMap a(workspace.activation[layer], out, batch);
      a = z.cwiseMax(0.0f);
      previous = workspace.activation[layer];
    }
  }
  to_sample_major(workspace.pre_activation[cfg.hidden_layers], cfg.output, batch, outputs);
}

void mlp_backward(const MlpConfig& cfg, const float* params, int32_t batch, MlpWorkspace& workspace,
                  const float* grad_outputs, float* grad_params) {
  MAORL_ASSERT(batch == workspace.batch);
  // delta holds dL/dz_l for the layer being processed; the output layer is
  // linear, so dL/dz_L is the incoming gradient itself.
  int32_t current = 0;
  to_feature_major(grad_outputs, batch, cfg.output, workspace.delta[current]);

  LayerShape shapes[kMlpMaxLayers];
  const int32_t layers = layer_shapes(cfg, shapes);
  for (int32_t layer = layers - 1; layer >= 0; --layer) {
    const int32_t in = shapes[layer].in;
    const int32_t out = shapes[layer].out;
    const float* a_previous_data = layer == 0 ? workspace.input : workspace.activation[layer - 1];
    ConstBatchMap a_previous(a_previous_data, in, batch);
    ConstBatchMap delta(workspace.delta[current], out, batch);
    WeightMap grad_w(grad_params + shapes[layer].weight, out, in);
    VectorMap grad_b(grad_params + shapes[layer].weight + (int64_t)out * in, out);
    // dL/dW = delta a^T and dL/db = sum over the batch of delta.
    grad_w.noalias() = delta.lazyProduct(a_previous.transpose());
    grad_b.noalias() = delta.rowwise().sum();
    if (layer == 0) break;  // no gradient with respect to the network input is needed

    // dL/da_{l-1} = W^T delta, then through the ReLU.
    backpropagate_through_layer(params + shapes[layer].weight, workspace.delta[current],
                                workspace.pre_activation[layer - 1], out, in, batch, workspace.delta[1 - current]);
    current = 1 - current;
  }
}

}  // namespace maorl
