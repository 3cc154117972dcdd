// Adam (Kingma and Ba, 2015) with PyTorch's torch.optim.Adam semantics, and
// PyTorch's clip_grad_norm_: the optimiser of the Double DQN (Appendix A.1:
// Adam with learning rate 0.001, gradient clipping at norm 1).
//
// The moments m and v belong to the owner's state table (they change every
// step and must be in a snapshot); these functions only update them.
#pragma once

#include <cstdint>

namespace maorl {

// PyTorch's defaults (Appendix A.1 also uses lr = 0.001). The settings are
// doubles, as PyTorch's are Python floats: 1 - beta2 taken in float32 from
// 0.999f would be 0.00099998713, off by 1.3e-5 relative, while PyTorch
// rounds the double 1 - 0.999 to float once. The element updates are float32.
struct AdamConfig {
  double lr = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-8;
};

// One Adam update of `count` parameters, exactly PyTorch's single-tensor
// algorithm (no weight decay, no amsgrad):
//   m <- beta1 m + (1 - beta1) g
//   v <- beta2 v + (1 - beta2) g^2
//   p <- p - (lr / (1 - beta1^t)) * m / (sqrt(v) / sqrt(1 - beta2^t) + eps)
// where t = `step` is 1 on the first update (the caller increments its step
// counter before calling). The scalars (1 - beta, bias corrections, step
// size) are computed in double and rounded to float once, as PyTorch does;
// the element updates are float32.
void adam_step(const AdamConfig& cfg, int64_t count, float* params, const float* grads, float* m, float* v,
               int64_t step);

// torch.nn.utils.clip_grad_norm_(max_norm, norm_type = 2): computes the
// global Euclidean norm of `grads` and, when max_norm / (norm + 1e-6) < 1,
// scales every gradient by that factor. Returns the norm before clipping.
float clip_grad_norm(float* grads, int64_t count, float max_norm);

}  // namespace maorl
