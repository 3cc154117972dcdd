// A dense Eigen implementation of the same alignment step, for two uses:
// the oracle of the sparse aligner's tests (truncation 0, tiny M) and the
// baseline `maorl profile` and bench_align_step time the sparse step against.
//
// It stores K_YY (M x M) and K_XY (N x M, one dense row per ring slot) as
// dense matrices of Scalar, recomputes b = K_XY^T p_pi at every step, and
// runs the same Adam or fixed-step (pgd) + projection iterations with K_YY p
// as a dense product (solve is not mirrored: its tests use numpy's FISTA).
// Kernel values are rounded to float before being stored, exactly as the
// sparse aligner stores them, so with truncation 0 both see identical
// matrices. It allocates on the heap (it is a reference, not the engine).
#pragma once

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "align/aligner.h"
#include "align/kernel.h"
#include "align/simplex.h"

namespace maorl {

template <typename Scalar>
class DenseAligner {
 public:
  using Matrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using Vector = Eigen::Matrix<Scalar, Eigen::Dynamic, 1>;

  void init(const AlignConfig& config, const float* dataset_rows) {
    config_ = config;
    kernel_ = RbfKernel::make(config.lengthscale, config.truncation);
    m_ = config.dataset_rows;
    rows_.assign(dataset_rows, dataset_rows + m_ * kTransitionWidth);
    kyy_.resize(m_, m_);
    for (int64_t i = 0; i < m_; ++i) {
      double abs_sum = 0.0;
      for (int64_t j = 0; j < m_; ++j) {
        kyy_(i, j) = value(row(i), row(j));
        abs_sum += std::fabs((double)kyy_(i, j));
      }
      // pgd's step is 1 / (2 G), G the largest row sum |K_YY| (Gershgorin,
      // aligner_fixed_step); the same sum in the same column order.
      row_abs_sum_max_ = std::max(row_abs_sum_max_, abs_sum);
    }
    kxy_.setZero(config.ring_capacity, m_);
    weights_.setZero(config.ring_capacity);
    x_rows_.assign((size_t)(config.ring_capacity * kTransitionWidth), 0.0f);
    const double total = capacity_sum();
    p_.setConstant(m_, total / (double)m_);
    adam_m_.setZero(m_);
    adam_v_.setZero(m_);
    b_.setZero(m_);
    gradient_.setZero(m_);
    product_.setZero(m_);
    p_scalar_.setZero(m_);
    product_scalar_.setZero(m_);
    b_scalar_.setZero(m_);
    scratch_.setZero(simplex_condat_scratch_count(m_));
  }

  // The new kernel row, over all M columns.
  void push(const float* x, double weight) {
    const int64_t slot = size_ < config_.ring_capacity ? (head_ + size_) % config_.ring_capacity : head_;
    if (size_ == config_.ring_capacity) head_ = (head_ + 1) % config_.ring_capacity;
    else ++size_;
    for (int64_t j = 0; j < m_; ++j) kxy_(slot, j) = value(x, row(j));
    weights_(slot) = (Scalar)weight;
    for (int d = 0; d < kTransitionWidth; ++d) x_rows_[(size_t)(slot * kTransitionWidth + d)] = x[d];
    ++seen_;
  }

  void step() {
    // b = K_XY^T p_pi from scratch (empty slots have weight 0).
    b_scalar_.noalias() = kxy_.transpose() * weights_;
    b_ = b_scalar_.template cast<double>();
    const double learning_rate = config_.learning_rate_fixed > 0.0
                                     ? config_.learning_rate_fixed
                                     : std::max(0.001, 0.1 * (1.0 - (double)seen_ / capacity_sum()));
    for (int32_t it = 0; it < config_.iterations; ++it) {
      p_scalar_ = p_.template cast<Scalar>();
      product_scalar_.noalias() = kyy_ * p_scalar_;
      product_ = product_scalar_.template cast<double>();
      gradient_ = 2.0 * (product_ - b_);
      if (config_.optimizer == AlignOptimizer::kPgd) {
        const double step = 1.0 / (2.0 * std::max(1.0, row_abs_sum_max_));
        for (int64_t i = 0; i < m_; ++i) p_(i) -= step * gradient_(i);
        simplex_project_condat(p_.data(), m_, capacity_sum(), scratch_.data(), p_.data());
        continue;
      }
      ++adam_step_;
      beta_powers_[0] *= config_.adam_beta1;
      beta_powers_[1] *= config_.adam_beta2;
      const double c1 = 1.0 / (1.0 - beta_powers_[0]);
      const double c2 = 1.0 / (1.0 - beta_powers_[1]);
      for (int64_t i = 0; i < m_; ++i) {
        const double g = gradient_(i);
        adam_m_(i) = config_.adam_beta1 * adam_m_(i) + (1.0 - config_.adam_beta1) * g;
        adam_v_(i) = config_.adam_beta2 * adam_v_(i) + (1.0 - config_.adam_beta2) * g * g;
        p_(i) -= learning_rate * (adam_m_(i) * c1) / (std::sqrt(adam_v_(i) * c2) + config_.adam_epsilon);
      }
      simplex_project_condat(p_.data(), m_, capacity_sum(), scratch_.data(), p_.data());
    }
  }

  // L(p) of Eq. 4.1 with the dense matrices.
  double objective(const Eigen::VectorXd& p) const {
    const Eigen::VectorXd kp = kyy_.template cast<double>() * p;
    const Eigen::VectorXd w = weights_.template cast<double>();
    const Eigen::VectorXd kx = kxy_.template cast<double>().transpose() * w;
    double self = 0.0;
    for (int64_t i = 0; i < config_.ring_capacity; ++i) {
      if (weights_(i) == Scalar(0)) continue;
      for (int64_t j = 0; j < config_.ring_capacity; ++j) {
        if (weights_(j) == Scalar(0)) continue;
        self += (double)weights_(i) * (double)weights_(j) * (double)(float)kernel_.value(x_row(i), x_row(j));
      }
    }
    return p.dot(kp) + self - 2.0 * kx.dot(p);
  }

  const Eigen::VectorXd& priorities() const { return p_; }
  const Eigen::VectorXd& linear_term() const { return b_; }
  const Eigen::VectorXd& product() const { return product_; }
  const Eigen::VectorXd& gradient() const { return gradient_; }
  const Matrix& kyy() const { return kyy_; }
  // b from scratch without running a step.
  Eigen::VectorXd compute_linear_term() const {
    return (kxy_.transpose() * weights_).template cast<double>();
  }
  void set_priorities(const Eigen::VectorXd& p) { p_ = p; }

 private:
  double capacity_sum() const { return config_.capacity_sum > 0.0 ? config_.capacity_sum : (double)m_; }
  const float* row(int64_t i) const { return rows_.data() + i * kTransitionWidth; }
  const float* x_row(int64_t slot) const { return x_rows_.data() + slot * kTransitionWidth; }
  Scalar value(const float* u, const float* v) const { return (Scalar)(float)kernel_.value(u, v); }

  AlignConfig config_;
  RbfKernel kernel_;
  int64_t m_ = 0;
  std::vector<float> rows_;
  std::vector<float> x_rows_;
  Matrix kyy_;
  Matrix kxy_;
  Vector weights_;
  Eigen::VectorXd p_, adam_m_, adam_v_, b_, gradient_, product_, scratch_;
  Vector p_scalar_, product_scalar_, b_scalar_;
  int64_t head_ = 0, size_ = 0, seen_ = 0, adam_step_ = 0;
  double beta_powers_[2] = {1.0, 1.0};
  double row_abs_sum_max_ = 0.0;
};

}  // namespace maorl
