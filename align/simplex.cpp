#include "align/simplex.h"

#include <algorithm>
#include <functional>

#include "core/status.h"

namespace maorl {
namespace {

// The canonical threshold over the set {y_i > tau_found}, summed in index
// order so both algorithms produce it the same way. The set is never empty:
// tau_found < max(y) whenever total > 0.
double canonical_threshold(const double* y, int64_t n, double total, double tau_found) {
  double sum = 0.0;
  int64_t count = 0;
  for (int64_t i = 0; i < n; ++i) {
    if (y[i] > tau_found) {
      sum += y[i];
      ++count;
    }
  }
  if (count == 0) {
    // tau_found rounded up onto max(y) (total negligible next to |y|): the
    // maximal elements are the support.
    const double top = *std::max_element(y, y + n);
    for (int64_t i = 0; i < n; ++i) {
      if (y[i] == top) {
        sum += y[i];
        ++count;
      }
    }
  }
  return (sum - total) / (double)count;
}

void apply_threshold(const double* y, int64_t n, double tau, double* out) {
  for (int64_t i = 0; i < n; ++i) out[i] = std::max(y[i] - tau, 0.0);
}

}  // namespace

double simplex_project_sort(const double* y, int64_t n, double total, double* scratch, double* out) {
  MAORL_ASSERT(n > 0 && total > 0.0);
  // Algorithm 1, line 2: sort descending.
  double* sorted = scratch;
  for (int64_t i = 0; i < n; ++i) sorted[i] = y[i];
  std::sort(sorted, sorted + n, std::greater<double>());
  // Algorithm 1, lines 3-4: the largest prefix length K whose threshold
  // (sum of the prefix - C) / K still leaves its last element positive.
  double prefix_sum = 0.0;
  double tau = sorted[0] - total;
  for (int64_t k = 0; k < n; ++k) {
    prefix_sum += sorted[k];
    const double candidate = (prefix_sum - total) / (double)(k + 1);
    if (sorted[k] - candidate > 0.0) tau = candidate;
  }
  tau = canonical_threshold(y, n, total, tau);
  // Algorithm 1, line 5.
  apply_threshold(y, n, tau, out);
  return tau;
}

double simplex_project_condat(const double* y, int64_t n, double total, double* scratch, double* out) {
  MAORL_ASSERT(n > 0 && total > 0.0);
  double* candidates = scratch;      // the set v of Condat's Algorithm 2
  double* discarded = scratch + n;   // the set v~
  int64_t candidate_count = 0;
  int64_t discarded_count = 0;
  // Step 1-2: one pass keeping v with rho = (sum v - C) / |v|; an element
  // that alone beats the running threshold restarts v from it.
  candidates[candidate_count++] = y[0];
  double rho = y[0] - total;
  for (int64_t i = 1; i < n; ++i) {
    const double value = y[i];
    if (value <= rho) continue;
    rho += (value - rho) / (double)(candidate_count + 1);
    if (rho > value - total) {
      candidates[candidate_count++] = value;
    } else {
      for (int64_t k = 0; k < candidate_count; ++k) discarded[discarded_count++] = candidates[k];
      candidate_count = 0;
      candidates[candidate_count++] = value;
      rho = value - total;
    }
  }
  // Step 3: discarded elements above the threshold rejoin v.
  for (int64_t k = 0; k < discarded_count; ++k) {
    const double value = discarded[k];
    if (value > rho) {
      candidates[candidate_count++] = value;
      rho += (value - rho) / (double)candidate_count;
    }
  }
  // Step 4: prune elements at or below the threshold until v is stable.
  int64_t previous_count = 0;
  do {
    previous_count = candidate_count;
    int64_t kept = 0;
    for (int64_t k = 0; k < previous_count; ++k) {
      const double value = candidates[k];
      if (value > rho) {
        candidates[kept++] = value;
      } else {
        const int64_t remaining = kept + (previous_count - 1 - k);
        MAORL_ASSERT(remaining > 0);
        rho += (rho - value) / (double)remaining;
      }
    }
    candidate_count = kept;
  } while (candidate_count < previous_count);
  const double tau = canonical_threshold(y, n, total, rho);
  apply_threshold(y, n, tau, out);
  return tau;
}

}  // namespace maorl
