#include "models/adam.h"

#include <Eigen/Core>
#include <cmath>

#include "core/status.h"

namespace maorl {

namespace {
using VectorMap = Eigen::Map<Eigen::ArrayXf, Eigen::Unaligned>;
using ConstVectorMap = Eigen::Map<const Eigen::ArrayXf, Eigen::Unaligned>;
}  // namespace

void adam_step(const AdamConfig& cfg, int64_t count, float* params, const float* grads, float* m, float* v,
               int64_t step) {
  MAORL_ASSERT(step >= 1);
  const double bias_correction1 = 1.0 - std::pow(cfg.beta1, (double)step);
  const double bias_correction2 = 1.0 - std::pow(cfg.beta2, (double)step);
  const float beta1 = (float)cfg.beta1;
  const float beta2 = (float)cfg.beta2;
  const float one_minus_beta1 = (float)(1.0 - cfg.beta1);
  const float one_minus_beta2 = (float)(1.0 - cfg.beta2);
  const float step_size = (float)(cfg.lr / bias_correction1);
  const float bias_correction2_sqrt = (float)std::sqrt(bias_correction2);
  const float eps = (float)cfg.eps;

  VectorMap p_map(params, count);
  ConstVectorMap g_map(grads, count);
  VectorMap m_map(m, count);
  VectorMap v_map(v, count);
  m_map = beta1 * m_map + one_minus_beta1 * g_map;
  v_map = beta2 * v_map + one_minus_beta2 * g_map.square();
  p_map -= step_size * m_map / (v_map.sqrt() / bias_correction2_sqrt + eps);
}

float clip_grad_norm(float* grads, int64_t count, float max_norm) {
  VectorMap g_map(grads, count);
  const float norm = std::sqrt(g_map.square().sum());
  const float clip_coefficient = max_norm / (norm + 1e-6f);
  if (clip_coefficient < 1.0f) g_map *= clip_coefficient;
  return norm;
}

}  // namespace maorl
