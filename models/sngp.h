// Spectral-normalised Gaussian process (SNGP; Liu et al. 2020, report §2.3.3,
// §5.2, Appendix A.2): the uncertainty-aware dynamics model of the learned
// MDP. A residual backbone whose weights are kept below spectral norm c, a
// random-Fourier-feature approximation of an RBF-kernel Gaussian process on
// top, and a Laplace (ridge) posterior covariance computed once after
// training.
//
//   h_0   = W_in x + b_in                         (linear input projection)
//   h_l   = h_{l-1} + relu(W_l h_{l-1} + b_l)     (l = 1..residual_layers)
//   phi   = cos(W_rff h_L + b_rff)                (D fixed random features)
//   mean  = beta phi                              (output_dim x D, no bias)
//   var   = phi^T Sigma phi / variance_max        (Sigma = ridge P^{-1})
//
// The dynamics model maps x = (s, a) = (x - 10, y - 10, dir - 1, action) to
// delta = s' - s (T(s, a) = s + delta, Eq. 5.3); the same machinery with
// output_dim 1 is the reward model of the mborl baseline. docs/sngp.md
// records every choice the report leaves open.
#pragma once

#include <cstdint>

#include "alloc/arena.h"
#include "core/rng.h"
#include "core/state_table.h"
#include "core/status.h"

namespace maorl {

struct SngpConfig {
  int32_t input_dim = 4;        // (x - 10, y - 10, dir - 1, action)
  int32_t output_dim = 3;       // delta = s' - s
  int32_t hidden = 128;         // backbone width H
  int32_t residual_layers = 1;  // Appendix A.2: "Hidden Layers 1"
  int32_t features = 1024;      // Appendix A.2: "Units in linear RFF Approximation 1024"
  float spectral_c = 0.9f;      // Appendix A.2: "Spectral Normalisation 0.9"
  int32_t power_iterations = 1;        // per optimiser step, with persistent vectors
  int32_t init_power_iterations = 100;  // at init, so the bound holds from the first step
  bool normalise_input_layer = true;   // the reference library normalises the input layer too
  // When false the input layer stays at its initial value, a random
  // projection with orthonormal columns scaled to spectral_c: an exact
  // multiple of an isometry, so training cannot contract an input direction
  // (spectral normalisation bounds only the largest singular value).
  // docs/sngp.md, "HALT quality".
  bool train_input_layer = false;  // the run's default (docs/decisions.md D72)
  float lr = 1e-3f;             // Adam, as the reference trainer's default
  int32_t batch_size = 64;
  int32_t epochs = 300;         // Appendix A.2: "Training Epochs 300"
  double ridge = 1e-6;          // Appendix A.2: "Ridge Penalty 10^-6"
  // Loss = mean squared error + beta_prior_weight * mean(beta^2): the
  // reference trainer's "0.5 * MSELoss(beta, 0)", a mean over the
  // output_dim x features entries of beta (set beta_prior_sum to use the sum).
  float beta_prior_weight = 0.5f;
  bool beta_prior_sum = false;
  // Inputs are multiplied by input_scale before the input layer. The input
  // layer is spectrally normalised and the RFF kernel has unit length scale
  // in h-space, so this sets the GP's length scale to about 1 / input_scale
  // input units (one lattice step at 1). docs/sngp.md, "HALT quality".
  float input_scale = 1.5f;  // the run's default (D72)
  // variance_max (the normaliser of Eq. 5.3's variance) is this quantile of
  // phi^T Sigma phi over the training inputs; 1 is the maximum (the report's
  // choice), lower values make the threshold independent of the single most
  // isolated training input.
  double variance_normaliser_quantile = 1.0;
  // After the last epoch, replace beta by the exact minimiser of the same
  // loss with the backbone fixed (the loss is quadratic in beta: a ridge
  // regression on the final features), so the mean does not depend on how
  // far SGD got on the output layer. docs/sngp.md, "HALT quality".
  bool refit_beta = true;  // the run's default (D72)
};

// Number of trainable floats (backbone weights and biases, then beta) and
// the offsets of each block in SngpState::parameters.
int64_t sngp_parameter_count(const SngpConfig& cfg);
int64_t sngp_input_weight_offset(const SngpConfig& cfg);
int64_t sngp_input_bias_offset(const SngpConfig& cfg);
int64_t sngp_hidden_weight_offset(const SngpConfig& cfg, int32_t layer);
int64_t sngp_hidden_bias_offset(const SngpConfig& cfg, int32_t layer);
int64_t sngp_beta_offset(const SngpConfig& cfg);
// Power-iteration vectors: one left vector of length H per normalised weight
// and one right vector of that weight's column count.
int64_t sngp_power_u_count(const SngpConfig& cfg);
int64_t sngp_power_v_count(const SngpConfig& cfg);
// The posterior covariance Sigma is symmetric and stored as its lower
// triangle packed by rows: row i (Sigma_i0 .. Sigma_ii) starts at i(i+1)/2,
// D(D+1)/2 doubles in all. A variance query streams it once, front to back.
int64_t sngp_covariance_count(const SngpConfig& cfg);

// Everything that changes while a model is trained or loaded. Matrices are
// column-major (Eigen's default). `parameters` holds, in order: W_in (H x I),
// b_in (H), then per residual layer W_l (H x H), b_l (H), then beta
// (output_dim x D). The random features are state, not configuration: they
// come from the run's RNG and a restored model must reuse them. `covariance`
// is packed (sngp_covariance_count).
#define MAORL_SNGP_STATE(X)                                      \
  X(float, parameters, ::maorl::sngp_parameter_count(cfg))       \
  X(float, adam_m, ::maorl::sngp_parameter_count(cfg))           \
  X(float, adam_v, ::maorl::sngp_parameter_count(cfg))           \
  X(int64_t, adam_step, 1)                                       \
  X(int64_t, epochs_done, 1)                                     \
  X(float, power_u, ::maorl::sngp_power_u_count(cfg))            \
  X(float, power_v, ::maorl::sngp_power_v_count(cfg))            \
  X(float, rff_weight, (int64_t)cfg.features * cfg.hidden)       \
  X(float, rff_phase, cfg.features)                              \
  X(double, covariance, ::maorl::sngp_covariance_count(cfg))     \
  X(double, variance_max, 1)                                     \
  X(uint8_t, trained, 1)
MAORL_DECLARE_STATE(SngpState, SngpConfig, MAORL_SNGP_STATE)

// Scratch buffers, fully overwritten before they are read; not state.
struct SngpWorkspace {
  int64_t max_train_rows = 0;
  int32_t* order = nullptr;  // the epoch's shuffled row order
  float* batch_input = nullptr;    // I x B
  float* batch_target = nullptr;   // O x B
  float* hidden = nullptr;         // (L + 1) blocks of H x B: h_0 .. h_L
  float* preactivation = nullptr;  // L blocks of H x B: W_l h_{l-1} + b_l
  float* rff_sin = nullptr;        // D x B: sin(z), kept for the backward pass
  float* features = nullptr;       // D x B: phi = cos(z)
  float* feature_grad = nullptr;   // D x B: dloss/dz
  float* output = nullptr;         // O x B
  float* output_grad = nullptr;    // O x B
  float* beta_rows = nullptr;      // D x O: beta transposed, so each output's row is contiguous
  float* beta_rows_grad = nullptr; // D x O: dloss/dbeta transposed
  float* hidden_grad = nullptr;    // H x B
  float* preactivation_grad = nullptr;  // H x B
  float* gradients = nullptr;      // sngp_parameter_count
  float* power_scratch = nullptr;  // H
  double* features_double = nullptr;  // D x B, for the precision matrix
  double* precision = nullptr;        // D x D, used by sngp_finalize only
  double* inverse = nullptr;               // D x D: ridge P^{-1} before packing, used by sngp_finalize only
  double* training_variance = nullptr;     // max_train_rows, used by sngp_finalize only
  double* feature_targets = nullptr;       // D x output_dim: Phi^T Y, used by sngp_refit_beta only
};

int64_t sngp_workspace_bytes(const SngpConfig& cfg, int64_t max_train_rows);
Status sngp_workspace_init(const SngpConfig& cfg, int64_t max_train_rows, Arena& arena, SngpWorkspace* out);

// Checks sizes and ranges; every other function assumes a valid config.
Status sngp_validate_config(const SngpConfig& cfg);
// Every field of cfg as "name = value" lines, floats exact (%a): the part
// of a fit's identity that is its configuration (the model cache keys on
// it, docs/decisions.md D88). Returns the length, or -1 if it does not fit.
int sngp_config_text(const SngpConfig& cfg, char* out, size_t capacity);

// Backbone like torch.nn.Linear (U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for
// weights and biases), W_rff ~ N(0, 1), b_rff ~ U(0, 2 pi), beta = 0, random
// unit power-iteration vectors, then init_power_iterations iterations and
// the spectral rescale, so every backbone weight starts with norm <= c.
void sngp_init(const SngpConfig& cfg, SngpState& state, Rng& init_rng);

// One pass over the rows in an order shuffled by `shuffle_rng` (Fisher-Yates
// from the identity); each minibatch is one Adam step followed by spectral
// normalisation. `inputs` is rows x input_dim row-major, `targets` rows x
// output_dim row-major. Returns the mean over minibatches of the loss.
float sngp_train_epoch(const SngpConfig& cfg, SngpState& state, SngpWorkspace& ws, const float* inputs,
                       const float* targets, int64_t rows, Rng& shuffle_rng);

// Precision P = ridge I + Phi^T Phi over all training inputs, covariance
// Sigma = ridge P^{-1} by Cholesky, variance_max = the
// variance_normaliser_quantile quantile (default: the maximum) over the
// training inputs of phi^T Sigma phi. Fails if P is not positive definite.
Status sngp_finalize(const SngpConfig& cfg, SngpState& state, SngpWorkspace& ws, const float* inputs,
                     int64_t rows);

// beta <- argmin over beta of the training loss with the backbone fixed:
// (Phi^T Phi + lambda I) beta^T = Phi^T Y with lambda = the prior's weight
// times rows x output_dim (mean form; see beta_prior_sum). Uses ws.precision
// as scratch, so call it before sngp_finalize. Fails if the system is not
// positive definite.
Status sngp_refit_beta(const SngpConfig& cfg, SngpState& state, SngpWorkspace& ws, const float* inputs,
                       const float* targets, int64_t rows);

// Told after every training epoch (epochs_done of cfg.epochs), so a caller
// can report progress; it sees counts only and changes nothing of the fit.
struct SngpEpochHook {
  void (*on_epoch)(void* context, int32_t epochs_done, int32_t epochs) = nullptr;
  void* context = nullptr;
};

// sngp_init, cfg.epochs epochs, sngp_refit_beta when cfg.refit_beta, and
// sngp_finalize, with the named streams
// "sngp.init" and "sngp.shuffle" derived from run_seed.
Status sngp_fit(const SngpConfig& cfg, SngpState& state, SngpWorkspace& ws, const float* inputs,
                const float* targets, int64_t rows, uint64_t run_seed, const SngpEpochHook* hook = nullptr);

// Mean (output_dim floats) and, when the model is finalised and the pointer
// is not null, the normalised predictive variance of one input.
void sngp_predict(const SngpConfig& cfg, const SngpState& state, SngpWorkspace& ws, const float* input,
                  float* mean_out, double* normalised_variance_out);

// Forward pass of a minibatch (input_dim x rows, column-major, rows <=
// batch_size, in input units: input_scale is applied here as in training)
// into ws.output and ws.features; exposed for tests.
void sngp_forward_batch(const SngpConfig& cfg, const SngpState& state, SngpWorkspace& ws, const float* batch_input,
                        int32_t rows);

// The training loss of one minibatch (input_dim x rows and output_dim x
// rows, column-major, rows <= batch_size, inputs in input units) and its
// gradient with respect to SngpState::parameters, left in ws.gradients
// (same layout); nothing is updated. Exposed for tests.
float sngp_loss_and_gradient(const SngpConfig& cfg, const SngpState& state, SngpWorkspace& ws,
                             const float* batch_input, const float* batch_target, int32_t rows);

// Power iteration for the largest singular value of the rows x cols
// column-major `weight`, updating the persistent unit vectors u (rows) and
// v (cols) in place, as torch.nn.utils.spectral_norm does:
//   v <- W^T u / |W^T u|,  u <- W v / |W v|,  sigma = u^T W v.
// `scratch` holds `rows` floats. Returns sigma.
float spectral_norm_power_iteration(const float* weight, int32_t rows, int32_t cols, float* u, float* v,
                                    int32_t iterations, float* scratch);

// The spectral normalisation step after every optimiser step: estimates
// each backbone weight's norm and rescales W <- W c / sigma when sigma > c.
void sngp_spectral_normalise(const SngpConfig& cfg, SngpState& state, SngpWorkspace& ws, int32_t iterations);

}  // namespace maorl
