// A fixed-size multilayer perceptron: the Q-network of the Double DQN
// (Appendix A.1: one hidden layer of 32 ReLU units, 3 inputs, 3 actions).
//
// The layer sizes come from the configuration and are fixed at init. The
// network owns no memory: its parameters are one flat float array held by
// whoever owns the state (DqnState), and the activations live in an
// MlpWorkspace carved from an arena, so forward and backward never allocate.
//
// Parameter layout, layer by layer l = 0 .. hidden_layers:
//   W_l  out_l x in_l, ROW-MAJOR (PyTorch's nn.Linear.weight layout, so a
//        state_dict exports element for element), then
//   b_l  out_l.
// Hidden layers apply ReLU; the output layer is linear (Q-values).
//
// Batches are row-major (batch x features), i.e. one sample per row, the way
// PyTorch hands a minibatch to nn.Linear. The workspace keeps activations
// feature-major (features x batch, row-major) so that every product
// vectorises along the batch (32 samples) instead of along a 3-wide layer;
// forward transposes the input in and the output out (a few hundred floats).
//
// Arithmetic is float32 throughout. Every matrix product is an Eigen
// coefficient-based (lazy) product, whose reduction order depends only on the
// sizes and the instruction-set level, never on the CPU's cache sizes (Eigen's
// blocked GEMM picks its blocking from the cache sizes at run time, which
// would make the bits machine dependent).
#pragma once

#include <cstdint>

#include "alloc/arena.h"
#include "core/rng.h"
#include "core/status.h"

namespace maorl {

inline constexpr int32_t kMlpMaxHiddenLayers = 4;
inline constexpr int32_t kMlpMaxLayers = kMlpMaxHiddenLayers + 1;  // hidden layers + the output layer

struct MlpConfig {
  int32_t input = 3;
  int32_t hidden_layers = 1;
  int32_t hidden[kMlpMaxHiddenLayers] = {32, 0, 0, 0};
  int32_t output = 3;
};

// Checks the sizes a user configured (layer count in range, every width >= 1).
Status mlp_validate(const MlpConfig& cfg);

// Number of linear layers (hidden layers + output layer).
inline int32_t mlp_layer_count(const MlpConfig& cfg) { return cfg.hidden_layers + 1; }
// Input and output width of linear layer `layer`.
int32_t mlp_layer_in(const MlpConfig& cfg, int32_t layer);
int32_t mlp_layer_out(const MlpConfig& cfg, int32_t layer);
// Offset of W_layer (and of b_layer = W offset + out*in) in the flat parameter array.
int64_t mlp_weight_offset(const MlpConfig& cfg, int32_t layer);
int64_t mlp_bias_offset(const MlpConfig& cfg, int32_t layer);
int64_t mlp_param_count(const MlpConfig& cfg);
// The widest layer (input, hidden or output), which sizes the backward buffers.
int32_t mlp_max_width(const MlpConfig& cfg);

// PyTorch nn.Linear default initialisation (kaiming_uniform_ with a = sqrt(5)
// for W, which is exactly U(-1/sqrt(fan_in), 1/sqrt(fan_in)), and the same
// bound for b). Draws W_0 row by row, then b_0, then W_1, ...
void mlp_init(const MlpConfig& cfg, float* params, Rng& rng);

// Scratch memory for one forward/backward pass of up to max_batch samples.
// It is not state: forward overwrites everything backward reads.
struct MlpWorkspace {
  int32_t max_batch = 0;
  int32_t batch = 0;                        // batch size of the last forward
  // All buffers are feature-major: features x batch, row-major.
  float* input = nullptr;                     // copy of the last forward's input, in x batch
  float* pre_activation[kMlpMaxLayers] = {};  // z_l = W_l a_{l-1} + b_l, out_l x batch
  float* activation[kMlpMaxLayers] = {};      // a_l = relu(z_l) for hidden layers (unused for the output layer)
  float* delta[2] = {};                       // dL/dz ping-pong buffers, max_width x batch
};

int64_t mlp_workspace_bytes(const MlpConfig& cfg, int32_t max_batch);
Status mlp_workspace_init(const MlpConfig& cfg, int32_t max_batch, Arena& arena, MlpWorkspace* workspace);

// outputs (batch x output, row-major) = network(inputs (batch x input, row-major)).
// Stores the activations in the workspace for a following mlp_backward.
void mlp_forward(const MlpConfig& cfg, const float* params, const float* inputs, int32_t batch,
                 MlpWorkspace& workspace, float* outputs);

// Back-propagates grad_outputs (dL/d outputs, batch x output, row-major)
// through the activations stored by the last mlp_forward (which must have
// used the same params and batch) and OVERWRITES grad_params with dL/dparams
// (same layout as params). It does not accumulate, unlike PyTorch's .grad.
void mlp_backward(const MlpConfig& cfg, const float* params, int32_t batch, MlpWorkspace& workspace,
                  const float* grad_outputs, float* grad_params);

}  // namespace maorl
