// The RBF kernel on transition rows (§3.5.1, Eq. 3.5): a transition is the
// row [s0, s1, s2, a, ns0, ns1, ns2] of 7 floats, and two transitions are
// compared by k(u, v) = exp(-|u - v|^2 / (2 l^2)).
//
// Truncation: values below tau are treated as exactly zero. This is what
// makes K(Y, Y) and every row K(x, Y) sparse: k(u, v) >= tau holds exactly
// when |u - v| <= r with the cutoff radius r = l * sqrt(-2 ln tau). With
// tau = 0 nothing is truncated and r is infinite.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>

namespace maorl {

inline constexpr int kTransitionWidth = 7;  // s (3), a (1), s' (3)

struct RbfKernel {
  double lengthscale = 1.0;
  double truncation = 1e-3;
  double inverse_two_lengthscale_sq = 0.5;
  // Squared distance beyond which k < truncation (infinity when tau = 0).
  double cutoff_distance_sq = 0.0;

  static RbfKernel make(double lengthscale, double truncation) {
    RbfKernel kernel;
    kernel.lengthscale = lengthscale;
    kernel.truncation = truncation;
    kernel.inverse_two_lengthscale_sq = 1.0 / (2.0 * lengthscale * lengthscale);
    kernel.cutoff_distance_sq = truncation > 0.0 ? -2.0 * lengthscale * lengthscale * std::log(truncation) : std::numeric_limits<double>::infinity();
    return kernel;
  }

  double cutoff_radius() const { return std::sqrt(cutoff_distance_sq); }

  static double distance_sq(const float* u, const float* v) {
    double sum = 0.0;
    for (int d = 0; d < kTransitionWidth; ++d) {
      const double diff = (double)u[d] - (double)v[d];
      sum += diff * diff;
    }
    return sum;
  }

  // k with truncation as a function of the squared distance alone.
  double value_from_distance_sq(double d2) const {
    if (d2 > cutoff_distance_sq) return 0.0;
    const double k = std::exp(-d2 * inverse_two_lengthscale_sq);
    return k >= truncation ? k : 0.0;
  }

  // k(u, v) with truncation; symmetric bit for bit because (a - b)^2 == (b - a)^2.
  double value(const float* u, const float* v) const { return value_from_distance_sq(distance_sq(u, v)); }
};

}  // namespace maorl
