#include "models/sngp.h"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "models/adam.h"

namespace maorl {

namespace {

using Eigen::Index;
using MatrixMap = Eigen::Map<Eigen::MatrixXf>;
using ConstMatrixMap = Eigen::Map<const Eigen::MatrixXf>;
using VectorMap = Eigen::Map<Eigen::VectorXf>;
using ConstVectorMap = Eigen::Map<const Eigen::VectorXf>;
using MatrixDMap = Eigen::Map<Eigen::MatrixXd>;
using ConstMatrixDMap = Eigen::Map<const Eigen::MatrixXd>;
using VectorDMap = Eigen::Map<Eigen::VectorXd>;

constexpr double kTwoPi = 6.283185307179586476925;
// torch.nn.functional.normalize's epsilon, used by torch's spectral_norm.
constexpr float kNormaliseEpsilon = 1e-12f;
// Bound on the backbone width, so sngp_init can keep its power-iteration
// scratch vector on the stack.
constexpr int32_t kMaxHidden = 4096;

// Every matrix product is issued to Eigen in blocks of at most 128 in each
// dimension, for two reasons. (1) Eigen's GEMM splits the depth dimension,
// and the rows into panels, at sizes it derives from the CPU's cache sizes
// at run time, and the panel boundaries change which kernel path (and so
// which summation order) a row gets. With depth <= 128 no depth split
// happens on any CPU with an L1 of 16 KiB or more, and 128 rows stay one
// panel block on any L2 of 256 KiB or more, so the bits depend only on the
// pinned instruction set; our own blocks are summed in a fixed order.
// (2) Eigen packs its operands on the stack when they fit in 128 KiB
// (EIGEN_STACK_ALLOCATION_LIMIT) and on the heap otherwise; 128 x 128
// floats (64 KiB) or doubles (128 KiB) always fit, so training and
// prediction never allocate.
constexpr Index kProductBlock = 128;

template <typename Dst, typename Lhs, typename Rhs>
void blocked_product(Dst&& dst, const Lhs& lhs, const Rhs& rhs, bool accumulate) {
  const Index m = lhs.rows();
  const Index k = lhs.cols();
  const Index n = rhs.cols();
  MAORL_ASSERT(rhs.rows() == k && dst.rows() == m && dst.cols() == n);
  if (k == 0) {
    if (!accumulate) dst.setZero();
    return;
  }
  for (Index j = 0; j < n; j += kProductBlock) {
    const Index nj = std::min(kProductBlock, n - j);
    for (Index i = 0; i < m; i += kProductBlock) {
      const Index mi = std::min(kProductBlock, m - i);
      auto dst_block = dst.block(i, j, mi, nj);
      for (Index p = 0; p < k; p += kProductBlock) {
        const Index kp = std::min(kProductBlock, k - p);
        if (!accumulate && p == 0) {
          dst_block.noalias() = lhs.block(i, p, mi, kp) * rhs.block(p, j, kp, nj);
        } else {
          dst_block.noalias() += lhs.block(i, p, mi, kp) * rhs.block(p, j, kp, nj);
        }
      }
    }
  }
}

int32_t normalised_weight_count(const SngpConfig& cfg) {
  return cfg.residual_layers + (cfg.normalise_input_layer ? 1 : 0);
}

// The k-th spectrally normalised weight: the input layer (if normalised)
// first, then the residual layers in order.
struct NormalisedWeight {
  int64_t weight_offset;
  int32_t cols;
  int64_t u_offset;
  int64_t v_offset;
};

NormalisedWeight normalised_weight(const SngpConfig& cfg, int32_t k) {
  NormalisedWeight w{};
  const int32_t first_hidden = cfg.normalise_input_layer ? 1 : 0;
  w.u_offset = (int64_t)k * cfg.hidden;
  if (cfg.normalise_input_layer && k == 0) {
    w.weight_offset = sngp_input_weight_offset(cfg);
    w.cols = cfg.input_dim;
    w.v_offset = 0;
  } else {
    const int32_t layer = k - first_hidden;
    w.weight_offset = sngp_hidden_weight_offset(cfg, layer);
    w.cols = cfg.hidden;
    w.v_offset = (cfg.normalise_input_layer ? cfg.input_dim : 0) + (int64_t)layer * cfg.hidden;
  }
  return w;
}

// Draws a unit vector with N(0, 1) entries, as torch's spectral_norm
// initialises u and v.
void random_unit_vector(float* out, int32_t count, Rng& rng) {
  for (int32_t i = 0; i < count; ++i) out[i] = (float)rng.normal();
  VectorMap vec(out, count);
  vec /= std::max(vec.norm(), kNormaliseEpsilon);
}

// torch.nn.Linear's default: kaiming_uniform(a = sqrt(5)) on the weight is
// U(-1/sqrt(fan_in), 1/sqrt(fan_in)), and the bias uses the same bound.
void linear_init(float* weight, float* bias, int32_t rows, int32_t cols, Rng& rng) {
  const float bound = 1.0f / std::sqrt((float)cols);
  for (int64_t i = 0; i < (int64_t)rows * cols; ++i) weight[i] = (2.0f * rng.uniform_float() - 1.0f) * bound;
  for (int32_t i = 0; i < rows; ++i) bias[i] = (2.0f * rng.uniform_float() - 1.0f) * bound;
}

// The workspace is one carve() list (alloc/arena.h): its plan and its allocation cannot disagree.
Status carve_workspace(const SngpConfig& cfg, int64_t max_train_rows, Arena* arena, SngpWorkspace* ws,
                       int64_t* bytes) {
  const int64_t batch = cfg.batch_size;
  const int64_t h = cfg.hidden;
  const int64_t d = cfg.features;
  ws->max_train_rows = max_train_rows;
  MAORL_TRY(carve(arena, max_train_rows, &ws->order, bytes));
  MAORL_TRY(carve(arena, cfg.input_dim * batch, &ws->batch_input, bytes));
  MAORL_TRY(carve(arena, cfg.output_dim * batch, &ws->batch_target, bytes));
  MAORL_TRY(carve(arena, (cfg.residual_layers + 1) * h * batch, &ws->hidden, bytes));
  MAORL_TRY(carve(arena, cfg.residual_layers * h * batch, &ws->preactivation, bytes));
  MAORL_TRY(carve(arena, d * batch, &ws->rff_sin, bytes));
  MAORL_TRY(carve(arena, d * batch, &ws->features, bytes));
  MAORL_TRY(carve(arena, d * batch, &ws->feature_grad, bytes));
  MAORL_TRY(carve(arena, cfg.output_dim * batch, &ws->output, bytes));
  MAORL_TRY(carve(arena, cfg.output_dim * batch, &ws->output_grad, bytes));
  MAORL_TRY(carve(arena, d * cfg.output_dim, &ws->beta_rows, bytes));
  MAORL_TRY(carve(arena, d * cfg.output_dim, &ws->beta_rows_grad, bytes));
  MAORL_TRY(carve(arena, h * batch, &ws->hidden_grad, bytes));
  MAORL_TRY(carve(arena, h * batch, &ws->preactivation_grad, bytes));
  MAORL_TRY(carve(arena, sngp_parameter_count(cfg), &ws->gradients, bytes));
  MAORL_TRY(carve(arena, h, &ws->power_scratch, bytes));
  MAORL_TRY(carve(arena, d * batch, &ws->features_double, bytes));
  MAORL_TRY(carve(arena, d * d, &ws->precision, bytes));
  MAORL_TRY(carve(arena, d * d, &ws->inverse, bytes));
  MAORL_TRY(carve(arena, max_train_rows, &ws->training_variance, bytes));
  MAORL_TRY(carve(arena, d * cfg.output_dim, &ws->feature_targets, bytes));
  return Status::ok();
}

// phi^T Sigma phi for a symmetric d x d Sigma stored as its lower triangle
// packed by rows (sngp_covariance_count), in one front-to-back pass:
//   phi^T Sigma phi = sum_i phi_i (Sigma_ii phi_i + 2 sum_{j<i} Sigma_ij phi_j).
// A query is bound by memory traffic: the packed triangle of a D = 1024
// double matrix is 4 MiB, ~50 us just to stream on the machine of record,
// and one contiguous pass stays within ~15% of that, where a symmetric
// matrix-vector product on the full matrix took more than twice as long
// (docs/performance.md). Sigma stays in double: its condition number reaches
// ~1e11 after full training, in-distribution variances are ~1e-7 while
// Sigma's entries are O(1), and a float copy gave variances off by a factor
// of 100.
double packed_quadratic_form(const double* sigma_rows, const double* phi, Index d) {
  double total = 0.0;
  const double* row = sigma_rows;
  for (Index i = 0; i < d; ++i) {
    const double off_diagonal =
        i > 0 ? Eigen::Map<const Eigen::VectorXd>(row, i).dot(Eigen::Map<const Eigen::VectorXd>(phi, i)) : 0.0;
    total += phi[i] * (row[i] * phi[i] + 2.0 * off_diagonal);
    row += i + 1;
  }
  return total;
}

// beta (output_dim x D, column-major, so one output's weights are strided)
// into D x output_dim, where they are contiguous.
void copy_beta_rows(const SngpConfig& cfg, const float* params, float* beta_rows) {
  const float* beta = params + sngp_beta_offset(cfg);
  const int64_t d = cfg.features;
  for (int64_t i = 0; i < d; ++i) {
    for (int32_t k = 0; k < cfg.output_dim; ++k) beta_rows[k * d + i] = beta[i * cfg.output_dim + k];
  }
}

// Forward pass of n <= batch_size columns of ws.batch_input. Leaves h_0..h_L
// and the pre-activations in ws (for the backward pass), phi in
// ws.features, sin(z) in ws.rff_sin when keep_sin, and beta phi in ws.output.
void forward(const SngpConfig& cfg, const SngpState& state, SngpWorkspace& ws, int32_t n, bool keep_sin) {
  const int32_t h = cfg.hidden;
  const int64_t block = (int64_t)h * cfg.batch_size;
  const float* params = state.parameters;

  ConstMatrixMap x(ws.batch_input, cfg.input_dim, n);
  ConstMatrixMap w_in(params + sngp_input_weight_offset(cfg), h, cfg.input_dim);
  ConstVectorMap b_in(params + sngp_input_bias_offset(cfg), h);
  MatrixMap h0(ws.hidden, h, n);
  // The input layer is a linear projection with no activation, as in the
  // reference library's ResNet backbone.
  blocked_product(h0, w_in, x, false);
  h0.colwise() += b_in;

  for (int32_t l = 0; l < cfg.residual_layers; ++l) {
    ConstMatrixMap w(params + sngp_hidden_weight_offset(cfg, l), h, h);
    ConstVectorMap b(params + sngp_hidden_bias_offset(cfg, l), h);
    ConstMatrixMap h_prev(ws.hidden + l * block, h, n);
    MatrixMap a(ws.preactivation + l * block, h, n);
    MatrixMap h_next(ws.hidden + (l + 1) * block, h, n);
    // Residual block h <- h + relu(W h + b) (§2.3.3).
    blocked_product(a, w, h_prev, false);
    a.colwise() += b;
    h_next.array() = h_prev.array() + a.array().cwiseMax(0.0f);
  }

  // Random Fourier features phi = cos(W_rff h_L + b_rff); z is built in
  // ws.features and replaced by its cosine.
  ConstMatrixMap h_last(ws.hidden + cfg.residual_layers * block, h, n);
  ConstMatrixMap w_rff(state.rff_weight, cfg.features, h);
  ConstVectorMap b_rff(state.rff_phase, cfg.features);
  MatrixMap z(ws.features, cfg.features, n);
  blocked_product(z, w_rff, h_last, false);
  z.colwise() += b_rff;
  if (keep_sin) MatrixMap(ws.rff_sin, cfg.features, n).array() = z.array().sin();
  z.array() = z.array().cos();

  // mean = beta phi. beta has only output_dim (3) rows, far too few for a
  // matrix-product kernel (which spent more time packing phi than
  // multiplying), so each output is a dot product along the D features with
  // a contiguous copy of beta's row.
  copy_beta_rows(cfg, params, ws.beta_rows);
  const Index d = cfg.features;
  for (int32_t j = 0; j < n; ++j) {
    ConstVectorMap phi_j(ws.features + (int64_t)j * d, d);
    for (int32_t k = 0; k < cfg.output_dim; ++k) {
      ws.output[(int64_t)j * cfg.output_dim + k] = ConstVectorMap(ws.beta_rows + (int64_t)k * d, d).dot(phi_j);
    }
  }
}

float prior_scale(const SngpConfig& cfg) {
  return cfg.beta_prior_sum ? cfg.beta_prior_weight
                            : cfg.beta_prior_weight / (float)((int64_t)cfg.output_dim * cfg.features);
}

// Forward and backward of the minibatch in ws.batch_input/batch_target:
// returns the loss and leaves d loss / d parameters in ws.gradients.
// From dz (in ws.feature_grad) back through the random features and the
// residual backbone into the parameters' gradients. Without
// `input_layer_gradient` the input layer's gradient is left at zero and the
// products that only feed it (W_1^T da into dh_0, then dh_0 x^T) are not
// computed: training with a fixed input layer discards them (train_batch),
// and every other gradient is the same bits either way (D81).
void backward_backbone(const SngpConfig& cfg, const SngpState& state, SngpWorkspace& ws, int32_t n,
                       bool input_layer_gradient) {
  const int32_t h = cfg.hidden;
  const int32_t d = cfg.features;
  const int64_t block = (int64_t)h * cfg.batch_size;
  const float* params = state.parameters;
  float* grads = ws.gradients;
  MatrixMap dz(ws.feature_grad, d, n);

  // Into the last hidden layer: dh_L = W_rff^T dz (the fixed features get no
  // gradient of their own).
  ConstMatrixMap w_rff(state.rff_weight, d, h);
  MatrixMap dh(ws.hidden_grad, h, n);
  blocked_product(dh, w_rff.transpose(), dz, false);

  // Residual blocks, last to first: dh_{l-1} = dh_l + W_l^T (dh_l * [a_l > 0]).
  MatrixMap da(ws.preactivation_grad, h, n);
  for (int32_t l = cfg.residual_layers - 1; l >= 0; --l) {
    ConstMatrixMap a(ws.preactivation + l * block, h, n);
    ConstMatrixMap h_prev(ws.hidden + l * block, h, n);
    ConstMatrixMap w(params + sngp_hidden_weight_offset(cfg, l), h, h);
    da.array() = (a.array() > 0.0f).select(dh.array(), 0.0f);
    MatrixMap grad_w(grads + sngp_hidden_weight_offset(cfg, l), h, h);
    blocked_product(grad_w, da, h_prev.transpose(), false);
    VectorMap(grads + sngp_hidden_bias_offset(cfg, l), h) = da.rowwise().sum();
    if (l > 0 || input_layer_gradient) blocked_product(dh, w.transpose(), da, true);
  }

  if (!input_layer_gradient) {
    std::fill(grads + sngp_input_weight_offset(cfg), grads + sngp_hidden_weight_offset(cfg, 0), 0.0f);
    return;
  }
  ConstMatrixMap x(ws.batch_input, cfg.input_dim, n);
  MatrixMap grad_w_in(grads + sngp_input_weight_offset(cfg), h, cfg.input_dim);
  blocked_product(grad_w_in, dh, x.transpose(), false);
  VectorMap(grads + sngp_input_bias_offset(cfg), h) = dh.rowwise().sum();
}

float loss_and_gradient(const SngpConfig& cfg, const SngpState& state, SngpWorkspace& ws, int32_t n,
                        bool input_layer_gradient) {
  const int32_t d = cfg.features;
  const int32_t o = cfg.output_dim;
  const float* params = state.parameters;
  float* grads = ws.gradients;

  forward(cfg, state, ws, n, true);

  // Loss = mean over the n x o entries of (y - t)^2 + prior (reference
  // trainer: MSELoss(reduction = 'mean') + 0.5 MSELoss(beta, 0)).
  MatrixMap y(ws.output, o, n);
  ConstMatrixMap t(ws.batch_target, o, n);
  MatrixMap dy(ws.output_grad, o, n);
  dy = y - t;
  const float mse = dy.squaredNorm() / (float)((int64_t)n * o);
  dy *= 2.0f / (float)((int64_t)n * o);

  ConstMatrixMap beta(params + sngp_beta_offset(cfg), o, d);
  const float scale = prior_scale(cfg);
  const float loss = mse + scale * beta.squaredNorm();

  // d loss / d beta = dy phi^T + 2 scale beta, and through the cosine
  // dz = -sin(z) * (beta^T dy). Both have the output_dim (3) rows of beta as
  // one dimension, so they are written as vector operations along the D
  // features (contiguous in phi, dz and the transposed copy of beta that the
  // forward pass left in ws.beta_rows), summing over the minibatch in
  // column order.
  MatrixMap grad_rows(ws.beta_rows_grad, d, o);
  grad_rows.setZero();
  for (int32_t j = 0; j < n; ++j) {
    ConstVectorMap phi_j(ws.features + (int64_t)j * d, d);
    VectorMap dz_j(ws.feature_grad + (int64_t)j * d, d);
    for (int32_t k = 0; k < o; ++k) {
      const float dy_kj = dy(k, j);
      grad_rows.col(k) += dy_kj * phi_j;
      if (k == 0) {
        dz_j = dy_kj * ConstVectorMap(ws.beta_rows, d);
      } else {
        dz_j += dy_kj * ConstVectorMap(ws.beta_rows + (int64_t)k * d, d);
      }
    }
    dz_j.array() = -(ConstVectorMap(ws.rff_sin + (int64_t)j * d, d).array() * dz_j.array());
  }
  MatrixMap grad_beta(grads + sngp_beta_offset(cfg), o, d);
  grad_beta = grad_rows.transpose() + (2.0f * scale) * beta;

  backward_backbone(cfg, state, ws, n, input_layer_gradient);
  return loss;
}

// One minibatch: forward, loss, backward into ws.gradients, Adam, spectral
// normalisation. Returns the minibatch loss.
float train_batch(const SngpConfig& cfg, SngpState& state, SngpWorkspace& ws, int32_t n) {
  // A fixed input layer gets zero gradients, which leave Adam's moments and
  // the parameters unchanged.
  const float loss = loss_and_gradient(cfg, state, ws, n, cfg.train_input_layer);
  float* params = state.parameters;
  AdamConfig adam;
  adam.lr = cfg.lr;
  state.adam_step[0] += 1;
  adam_step(adam, sngp_parameter_count(cfg), params, ws.gradients, state.adam_m, state.adam_v, state.adam_step[0]);

  // §2.3.3: spectral normalisation after every gradient step.
  sngp_spectral_normalise(cfg, state, ws, cfg.power_iterations);
  return loss;
}

// Copies rows [first, first + n) of `order` (or the identity when order is
// null) into the column-major minibatch buffers.
void gather_batch(const SngpConfig& cfg, SngpWorkspace& ws, const float* inputs, const float* targets,
                  const int32_t* order, int64_t first, int32_t n) {
  for (int32_t j = 0; j < n; ++j) {
    const int64_t row = order != nullptr ? order[first + j] : first + j;
    for (int32_t i = 0; i < cfg.input_dim; ++i) {
      ws.batch_input[(int64_t)j * cfg.input_dim + i] = cfg.input_scale * inputs[row * cfg.input_dim + i];
    }
    if (targets != nullptr) {
      for (int32_t i = 0; i < cfg.output_dim; ++i) {
        ws.batch_target[(int64_t)j * cfg.output_dim + i] = targets[row * cfg.output_dim + i];
      }
    }
  }
}

// Zeroes `gram` (and `feature_targets` when not null), then passes over the
// training inputs in row order, one minibatch at a time, adding Phi^T Phi to
// gram's lower triangle in double, 128-blocks in a fixed order, and, with
// targets, Phi^T Y to feature_targets (D x output_dim). sngp_finalize's
// precision and sngp_refit_beta's system share it, so both see the same sums.
void accumulate_feature_gram(const SngpConfig& cfg, const SngpState& state, SngpWorkspace& ws, const float* inputs,
                             const float* targets, int64_t rows, MatrixDMap& gram, MatrixDMap* feature_targets) {
  const Index d = cfg.features;
  const int32_t o = cfg.output_dim;
  gram.setZero();
  if (feature_targets != nullptr) feature_targets->setZero();
  for (int64_t first = 0; first < rows; first += cfg.batch_size) {
    const int32_t n = (int32_t)std::min<int64_t>(cfg.batch_size, rows - first);
    gather_batch(cfg, ws, inputs, feature_targets != nullptr ? targets : nullptr, nullptr, first, n);
    forward(cfg, state, ws, n, false);
    MatrixDMap phi(ws.features_double, d, n);
    phi = ConstMatrixMap(ws.features, d, n).cast<double>();
    for (Index i = 0; i < d; i += kProductBlock) {
      const Index mi = std::min(kProductBlock, d - i);
      for (Index j = 0; j <= i; j += kProductBlock) {
        const Index nj = std::min(kProductBlock, d - j);
        blocked_product(gram.block(i, j, mi, nj), phi.middleRows(i, mi), phi.middleRows(j, nj).transpose(), true);
      }
    }
    if (feature_targets == nullptr) continue;
    for (int32_t k = 0; k < o; ++k) {
      for (int32_t j = 0; j < n; ++j) {
        const double target = (double)ws.batch_target[(int64_t)j * o + k];
        feature_targets->col(k) += target * phi.col(j);
      }
    }
  }
}

}  // namespace

int64_t sngp_input_weight_offset(const SngpConfig&) { return 0; }
int64_t sngp_input_bias_offset(const SngpConfig& cfg) { return (int64_t)cfg.hidden * cfg.input_dim; }
int64_t sngp_hidden_weight_offset(const SngpConfig& cfg, int32_t layer) {
  return sngp_input_bias_offset(cfg) + cfg.hidden + (int64_t)layer * ((int64_t)cfg.hidden * cfg.hidden + cfg.hidden);
}
int64_t sngp_hidden_bias_offset(const SngpConfig& cfg, int32_t layer) {
  return sngp_hidden_weight_offset(cfg, layer) + (int64_t)cfg.hidden * cfg.hidden;
}
int64_t sngp_beta_offset(const SngpConfig& cfg) { return sngp_hidden_weight_offset(cfg, cfg.residual_layers); }
int64_t sngp_parameter_count(const SngpConfig& cfg) {
  return sngp_beta_offset(cfg) + (int64_t)cfg.output_dim * cfg.features;
}
int64_t sngp_covariance_count(const SngpConfig& cfg) { return (int64_t)cfg.features * (cfg.features + 1) / 2; }
int64_t sngp_power_u_count(const SngpConfig& cfg) { return (int64_t)normalised_weight_count(cfg) * cfg.hidden; }
int64_t sngp_power_v_count(const SngpConfig& cfg) {
  return (cfg.normalise_input_layer ? cfg.input_dim : 0) + (int64_t)cfg.residual_layers * cfg.hidden;
}

// A field added to SngpConfig changes its size; this fails until the field
// joins the text below, so the model cache cannot key two different fits
// alike.
static_assert(sizeof(SngpConfig) == 88, "every SngpConfig field must be in sngp_config_text");

int sngp_config_text(const SngpConfig& c, char* out, size_t capacity) {
  const int n = std::snprintf(
      out, capacity,
      "input_dim = %d\noutput_dim = %d\nhidden = %d\nresidual_layers = %d\nfeatures = %d\nspectral_c = %a\n"
      "power_iterations = %d\ninit_power_iterations = %d\nnormalise_input_layer = %d\ntrain_input_layer = %d\n"
      "lr = %a\nbatch_size = %d\nepochs = %d\nridge = %a\nbeta_prior_weight = %a\nbeta_prior_sum = %d\n"
      "input_scale = %a\nvariance_normaliser_quantile = %a\nrefit_beta = %d\n",
      c.input_dim, c.output_dim, c.hidden, c.residual_layers, c.features, (double)c.spectral_c, c.power_iterations,
      c.init_power_iterations, (int)c.normalise_input_layer, (int)c.train_input_layer, (double)c.lr, c.batch_size,
      c.epochs, c.ridge, (double)c.beta_prior_weight, (int)c.beta_prior_sum, (double)c.input_scale,
      c.variance_normaliser_quantile, (int)c.refit_beta);
  return n < 0 || (size_t)n >= capacity ? -1 : n;
}

Status sngp_validate_config(const SngpConfig& cfg) {
  if (cfg.input_dim < 1 || cfg.output_dim < 1 || cfg.hidden < 1 || cfg.features < 1 || cfg.residual_layers < 0) {
    return Status::error(
        "SNGP sizes must be positive (input_dim %d, output_dim %d, hidden %d, features %d) and residual_layers "
        "non-negative (%d)",
        cfg.input_dim, cfg.output_dim, cfg.hidden, cfg.features, cfg.residual_layers);
  }
  if (cfg.hidden > kMaxHidden) {
    return Status::error("SNGP hidden width %d is above the supported maximum %d", cfg.hidden, kMaxHidden);
  }
  if (!cfg.train_input_layer && cfg.hidden < cfg.input_dim) {
    return Status::error("SNGP hidden width %d is below the input dimension %d, which a fixed isometric input layer needs",
                         cfg.hidden, cfg.input_dim);
  }
  if (cfg.batch_size < 1 || cfg.epochs < 0) {
    return Status::error("SNGP batch_size must be at least 1 (got %d) and epochs non-negative (got %d)",
                         cfg.batch_size, cfg.epochs);
  }
  if (!(cfg.spectral_c > 0.0f) || cfg.power_iterations < 1 || cfg.init_power_iterations < 1) {
    return Status::error(
        "SNGP spectral_c must be positive (got %g) and power_iterations, init_power_iterations at least 1 (got %d, "
        "%d)",
        (double)cfg.spectral_c, cfg.power_iterations, cfg.init_power_iterations);
  }
  if (!(cfg.input_scale > 0.0f) || !std::isfinite(cfg.input_scale) || !(cfg.variance_normaliser_quantile > 0.0) ||
      !(cfg.variance_normaliser_quantile <= 1.0)) {
    return Status::error("SNGP input_scale must be positive and finite (got %g) and variance_normaliser_quantile in "
                         "(0, 1] (got %g)",
                         (double)cfg.input_scale, cfg.variance_normaliser_quantile);
  }
  if (!(cfg.lr > 0.0f) || !(cfg.ridge > 0.0) || !(cfg.beta_prior_weight >= 0.0f)) {
    return Status::error("SNGP lr (%g) and ridge (%g) must be positive and beta_prior_weight (%g) non-negative",
                         (double)cfg.lr, cfg.ridge, (double)cfg.beta_prior_weight);
  }
  return Status::ok();
}

int64_t sngp_workspace_bytes(const SngpConfig& cfg, int64_t max_train_rows) {
  SngpWorkspace ws;
  int64_t bytes = 0;
  (void)carve_workspace(cfg, max_train_rows, nullptr, &ws, &bytes);
  return bytes;
}

Status sngp_workspace_init(const SngpConfig& cfg, int64_t max_train_rows, Arena& arena, SngpWorkspace* out) {
  MAORL_TRY(sngp_validate_config(cfg));
  if (max_train_rows < 0 || max_train_rows > INT32_MAX) {
    return Status::error("SNGP workspace: max_train_rows %lld is outside [0, 2^31)", (long long)max_train_rows);
  }
  int64_t bytes = 0;
  *out = SngpWorkspace{};
  // The arena's message names the arena and the shortfall; plan with
  // sngp_workspace_bytes to size it.
  return carve_workspace(cfg, max_train_rows, &arena, out, &bytes);
}

float spectral_norm_power_iteration(const float* weight, int32_t rows, int32_t cols, float* u, float* v,
                                    int32_t iterations, float* scratch) {
  ConstMatrixMap w(weight, rows, cols);
  VectorMap u_vec(u, rows);
  VectorMap v_vec(v, cols);
  VectorMap wv(scratch, rows);
  for (int32_t it = 0; it < iterations; ++it) {
    v_vec.noalias() = w.transpose() * u_vec;
    v_vec /= std::max(v_vec.norm(), kNormaliseEpsilon);
    wv.noalias() = w * v_vec;
    u_vec = wv / std::max(wv.norm(), kNormaliseEpsilon);
  }
  wv.noalias() = w * v_vec;
  return u_vec.dot(wv);
}

void sngp_spectral_normalise(const SngpConfig& cfg, SngpState& state, SngpWorkspace& ws, int32_t iterations) {
  for (int32_t k = 0; k < normalised_weight_count(cfg); ++k) {
    const NormalisedWeight nw = normalised_weight(cfg, k);
    float* weight = state.parameters + nw.weight_offset;
    const float sigma = spectral_norm_power_iteration(weight, cfg.hidden, nw.cols, state.power_u + nw.u_offset,
                                                      state.power_v + nw.v_offset, iterations, ws.power_scratch);
    // §2.3.3: W <- c W / sigma only when the estimate exceeds c.
    if (sigma > cfg.spectral_c) {
      MatrixMap(weight, cfg.hidden, nw.cols) *= cfg.spectral_c / sigma;
    }
  }
}

void sngp_init(const SngpConfig& cfg, SngpState& state, Rng& init_rng) {
  const int32_t h = cfg.hidden;
  float* params = state.parameters;
  // Draw order (documented in docs/sngp.md): input layer, residual layers,
  // random-feature weights, phases, power-iteration vectors.
  linear_init(params + sngp_input_weight_offset(cfg), params + sngp_input_bias_offset(cfg), h, cfg.input_dim,
              init_rng);
  for (int32_t l = 0; l < cfg.residual_layers; ++l) {
    linear_init(params + sngp_hidden_weight_offset(cfg, l), params + sngp_hidden_bias_offset(cfg, l), h, h,
                init_rng);
  }
  if (!cfg.train_input_layer) {
    // A fixed input layer: Gram-Schmidt on the columns just drawn (in
    // double, in column order), scaled to c, so W_in^T W_in = c^2 I.
    float* w_in = params + sngp_input_weight_offset(cfg);
    MAORL_ASSERT(cfg.input_dim <= h);
    for (int32_t col = 0; col < cfg.input_dim; ++col) {
      float* v = w_in + (int64_t)col * h;
      for (int32_t prev = 0; prev < col; ++prev) {
        const float* u = w_in + (int64_t)prev * h;
        double dot = 0.0;
        for (int32_t i = 0; i < h; ++i) dot += (double)u[i] * (double)v[i];
        dot /= (double)cfg.spectral_c * (double)cfg.spectral_c;
        for (int32_t i = 0; i < h; ++i) v[i] = (float)((double)v[i] - dot * (double)u[i]);
      }
      double norm = 0.0;
      for (int32_t i = 0; i < h; ++i) norm += (double)v[i] * (double)v[i];
      const double scale = (double)cfg.spectral_c / std::sqrt(norm);
      for (int32_t i = 0; i < h; ++i) v[i] = (float)((double)v[i] * scale);
    }
  }
  for (int64_t i = 0; i < (int64_t)cfg.features * h; ++i) state.rff_weight[i] = (float)init_rng.normal();
  for (int32_t i = 0; i < cfg.features; ++i) state.rff_phase[i] = (float)(kTwoPi * init_rng.uniform_double());
  // beta starts at zero (the reference draws N(0, 1), which makes the
  // initial outputs about sqrt(D / 2) ~ 23 in size; zero starts the fit at
  // the prior mean).
  for (int64_t i = 0; i < (int64_t)cfg.output_dim * cfg.features; ++i) params[sngp_beta_offset(cfg) + i] = 0.0f;
  for (int32_t k = 0; k < normalised_weight_count(cfg); ++k) {
    const NormalisedWeight nw = normalised_weight(cfg, k);
    random_unit_vector(state.power_u + nw.u_offset, h, init_rng);
    random_unit_vector(state.power_v + nw.v_offset, nw.cols, init_rng);
  }
  for (int64_t i = 0; i < sngp_parameter_count(cfg); ++i) {
    state.adam_m[i] = 0.0f;
    state.adam_v[i] = 0.0f;
  }
  state.adam_step[0] = 0;
  state.epochs_done[0] = 0;
  for (int64_t i = 0; i < sngp_covariance_count(cfg); ++i) state.covariance[i] = 0.0;
  state.variance_max[0] = 0.0;
  state.trained[0] = 0;

  // Converge the persistent vectors on the initial weights and apply the
  // bound, so it holds before the first step (one iteration per step then
  // tracks the slowly changing weights). A scratch vector on the stack
  // avoids needing a workspace at init; it is 64-byte aligned like every
  // arena buffer, because Eigen's vectorised reductions peel a number of
  // leading elements that depends on the address's alignment
  // (docs/architecture.md, "Determinism").
  alignas(64) float scratch_stack[kMaxHidden];
  MAORL_ASSERT(h <= kMaxHidden);
  for (int32_t k = 0; k < normalised_weight_count(cfg); ++k) {
    const NormalisedWeight nw = normalised_weight(cfg, k);
    float* weight = params + nw.weight_offset;
    const float sigma = spectral_norm_power_iteration(weight, h, nw.cols, state.power_u + nw.u_offset,
                                                      state.power_v + nw.v_offset, cfg.init_power_iterations,
                                                      scratch_stack);
    if (sigma > cfg.spectral_c) MatrixMap(weight, h, nw.cols) *= cfg.spectral_c / sigma;
  }
}

float sngp_train_epoch(const SngpConfig& cfg, SngpState& state, SngpWorkspace& ws, const float* inputs,
                       const float* targets, int64_t rows, Rng& shuffle_rng) {
  MAORL_ASSERT(rows > 0 && rows <= ws.max_train_rows);
  // Training invalidates the covariance of the previous finalize.
  state.trained[0] = 0;
  for (int64_t i = 0; i < rows; ++i) ws.order[i] = (int32_t)i;
  for (int64_t i = rows - 1; i > 0; --i) {
    const int64_t j = (int64_t)shuffle_rng.uniform_u64((uint64_t)i + 1);
    const int32_t tmp = ws.order[i];
    ws.order[i] = ws.order[j];
    ws.order[j] = tmp;
  }
  double loss_sum = 0.0;
  int64_t batches = 0;
  for (int64_t first = 0; first < rows; first += cfg.batch_size) {
    const int32_t n = (int32_t)std::min<int64_t>(cfg.batch_size, rows - first);
    gather_batch(cfg, ws, inputs, targets, ws.order, first, n);
    loss_sum += (double)train_batch(cfg, state, ws, n);
    ++batches;
  }
  state.epochs_done[0] += 1;
  return (float)(loss_sum / (double)batches);
}

Status sngp_finalize(const SngpConfig& cfg, SngpState& state, SngpWorkspace& ws, const float* inputs,
                     int64_t rows) {
  if (rows < 1) return Status::error("SNGP finalize needs at least one training input (got %lld)", (long long)rows);
  const Index d = cfg.features;
  MatrixDMap precision(ws.precision, d, d);
  // P = ridge I + sum over training inputs of phi phi^T (shared by all
  // outputs, as in the reference library).
  accumulate_feature_gram(cfg, state, ws, inputs, nullptr, rows, precision, nullptr);
  precision.diagonal().array() += cfg.ridge;

  // Sigma = ridge P^{-1} from the Cholesky factor, computed in place.
  Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>, Eigen::Lower> llt(precision);
  if (llt.info() != Eigen::Success) {
    return Status::error(
        "SNGP precision matrix (%lld x %lld, ridge %g, %lld training inputs) is not positive definite; increase "
        "the ridge",
        (long long)d, (long long)d, cfg.ridge, (long long)rows);
  }
  MatrixDMap inverse(ws.inverse, d, d);
  inverse.setIdentity();
  inverse *= cfg.ridge;
  llt.solveInPlace(inverse);
  // Pack the lower triangle by rows, averaging the two triangles so the
  // stored Sigma is exactly symmetric.
  int64_t packed = 0;
  for (Index i = 0; i < d; ++i) {
    for (Index j = 0; j <= i; ++j) state.covariance[packed++] = 0.5 * (inverse(i, j) + inverse(j, i));
  }

  // The normaliser: a high quantile (by default the largest) of
  // phi^T Sigma phi over the training inputs, computed with the same
  // single-input path sngp_predict uses.
  state.trained[0] = 1;
  state.variance_max[0] = 1.0;
  float mean_scratch[64];
  MAORL_ASSERT(cfg.output_dim <= 64 && rows <= ws.max_train_rows);
  for (int64_t row = 0; row < rows; ++row) {
    sngp_predict(cfg, state, ws, inputs + row * cfg.input_dim, mean_scratch, &ws.training_variance[row]);
  }
  // The smallest training variance with at least a fraction q of the
  // training variances at or below it; q = 1 selects the maximum.
  int64_t rank = (int64_t)std::ceil(cfg.variance_normaliser_quantile * (double)rows) - 1;
  rank = std::min<int64_t>(rows - 1, std::max<int64_t>(0, rank));
  std::nth_element(ws.training_variance, ws.training_variance + rank, ws.training_variance + rows);
  const double variance_max = ws.training_variance[rank];
  if (!(variance_max > 0.0) || !std::isfinite(variance_max)) {
    state.trained[0] = 0;
    return Status::error("SNGP finalize: the largest training variance is %g, not a positive finite number",
                         variance_max);
  }
  state.variance_max[0] = variance_max;
  return Status::ok();
}

Status sngp_fit(const SngpConfig& cfg, SngpState& state, SngpWorkspace& ws, const float* inputs,
                const float* targets, int64_t rows, uint64_t run_seed, const SngpEpochHook* hook) {
  MAORL_TRY(sngp_validate_config(cfg));
  if (rows < 1 || rows > ws.max_train_rows) {
    return Status::error("SNGP fit: %lld training rows, but the workspace was sized for 1..%lld", (long long)rows,
                         (long long)ws.max_train_rows);
  }
  Rng init_rng = Rng::from_stream(run_seed, "sngp.init");
  Rng shuffle_rng = Rng::from_stream(run_seed, "sngp.shuffle");
  sngp_init(cfg, state, init_rng);
  for (int32_t epoch = 0; epoch < cfg.epochs; ++epoch) {
    const float loss = sngp_train_epoch(cfg, state, ws, inputs, targets, rows, shuffle_rng);
    if (!std::isfinite(loss)) {
      return Status::error("SNGP training diverged: loss %g at epoch %d; lower the learning rate (%g)",
                           (double)loss, epoch, (double)cfg.lr);
    }
    if (hook != nullptr && hook->on_epoch != nullptr) hook->on_epoch(hook->context, epoch + 1, cfg.epochs);
  }
  if (cfg.refit_beta) MAORL_TRY(sngp_refit_beta(cfg, state, ws, inputs, targets, rows));
  return sngp_finalize(cfg, state, ws, inputs, rows);
}

Status sngp_refit_beta(const SngpConfig& cfg, SngpState& state, SngpWorkspace& ws, const float* inputs,
                       const float* targets, int64_t rows) {
  if (rows < 1 || rows > ws.max_train_rows) {
    return Status::error("SNGP refit: %lld training rows, but the workspace was sized for 1..%lld", (long long)rows,
                         (long long)ws.max_train_rows);
  }
  const Index d = cfg.features;
  const int32_t o = cfg.output_dim;
  MatrixDMap gram(ws.precision, d, d);
  MatrixDMap feature_targets(ws.feature_targets, d, o);
  // Phi^T Phi (lower triangle) and Phi^T Y over the training inputs.
  accumulate_feature_gram(cfg, state, ws, inputs, targets, rows, gram, &feature_targets);
  // The loss mean((y - t)^2) + s |beta|^2 over rows x o entries has its
  // minimum where (Phi^T Phi + s rows o I) beta^T = Phi^T Y.
  const double lambda = (double)prior_scale(cfg) * (double)rows * (double)o;
  gram.diagonal().array() += std::max(lambda, cfg.ridge);
  Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>, Eigen::Lower> llt(gram);
  if (llt.info() != Eigen::Success) {
    return Status::error("SNGP refit of beta: the %lld x %lld system is not positive definite (lambda %g)",
                         (long long)d, (long long)d, lambda);
  }
  llt.solveInPlace(feature_targets);
  float* beta = state.parameters + sngp_beta_offset(cfg);
  for (Index i = 0; i < d; ++i) {
    for (int32_t k = 0; k < o; ++k) beta[(int64_t)i * o + k] = (float)feature_targets(i, k);
  }
  return Status::ok();
}

float sngp_loss_and_gradient(const SngpConfig& cfg, const SngpState& state, SngpWorkspace& ws,
                             const float* batch_input, const float* batch_target, int32_t rows) {
  MAORL_ASSERT(rows >= 1 && rows <= cfg.batch_size);
  for (int64_t i = 0; i < (int64_t)rows * cfg.input_dim; ++i) ws.batch_input[i] = cfg.input_scale * batch_input[i];
  for (int64_t i = 0; i < (int64_t)rows * cfg.output_dim; ++i) ws.batch_target[i] = batch_target[i];
  return loss_and_gradient(cfg, state, ws, rows, true);
}

void sngp_forward_batch(const SngpConfig& cfg, const SngpState& state, SngpWorkspace& ws, const float* batch_input,
                        int32_t rows) {
  MAORL_ASSERT(rows >= 1 && rows <= cfg.batch_size);
  // Element-wise, so batch_input may be ws.batch_input itself.
  for (int64_t i = 0; i < (int64_t)rows * cfg.input_dim; ++i) ws.batch_input[i] = cfg.input_scale * batch_input[i];
  forward(cfg, state, ws, rows, false);
}

void sngp_predict(const SngpConfig& cfg, const SngpState& state, SngpWorkspace& ws, const float* input,
                  float* mean_out, double* normalised_variance_out) {
  // Read every input before writing: `input` may be ws.batch_input itself.
  for (int32_t i = 0; i < cfg.input_dim; ++i) ws.batch_input[i] = cfg.input_scale * input[i];
  forward(cfg, state, ws, 1, false);
  for (int32_t i = 0; i < cfg.output_dim; ++i) mean_out[i] = ws.output[i];
  if (normalised_variance_out == nullptr) return;
  MAORL_ASSERT(state.trained[0] == 1 && "sngp_predict: variance requested before sngp_finalize");
  const Index d = cfg.features;
  VectorDMap phi(ws.features_double, d);
  phi = ConstVectorMap(ws.features, d).cast<double>();
  *normalised_variance_out = packed_quadratic_form(state.covariance, ws.features_double, d) / state.variance_max[0];
}

}  // namespace maorl
