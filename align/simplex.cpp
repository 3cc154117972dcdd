#include "align/simplex.h"

#include <algorithm>
#include <cstring>
#include <functional>
#include <limits>

#include "core/status.h"

namespace maorl {
namespace {

// The canonical sum of a set of K values taken in index order (issue 15,
// D75): the r-th value goes to partial sum r % 4 while r < 4 floor(K / 4),
// the last K mod 4 to partial sum 0, and the result is (s0 + s1) + (s2 + s3).
// This is the order of sum_above over a compacted set, so Michelot's last
// pass (over exactly the final set) already holds it; the other two
// projections add their final set in this order too.
struct LaneSum {
  double partial[4] = {0.0, 0.0, 0.0, 0.0};
  int64_t count = 0;
  int64_t full = 0;  // 4 floor(K / 4)
  void add(double value) {
    partial[count < full ? count % 4 : 0] += value;
    ++count;
  }
  double total() const { return (partial[0] + partial[1]) + (partial[2] + partial[3]); }
};

// The canonical threshold over the set {y_i > tau_found}, summed in the
// canonical order so every algorithm produces it the same way. The set is
// never empty: tau_found < max(y) whenever total > 0.
double canonical_threshold(const double* y, int64_t n, double total, double tau_found) {
  int64_t size = 0;
  for (int64_t i = 0; i < n; ++i) size += y[i] > tau_found ? 1 : 0;
  LaneSum lanes;
  lanes.full = size - size % 4;
  for (int64_t i = 0; i < n; ++i) {
    if (y[i] > tau_found) lanes.add(y[i]);
  }
  double sum = lanes.total();
  int64_t count = lanes.count;
  if (count == 0) {
    // tau_found rounded up onto max(y) (total negligible next to |y|): the
    // maximal elements are the support.
    const double top = *std::max_element(y, y + n);
    int64_t ties = 0;
    for (int64_t i = 0; i < n; ++i) ties += y[i] == top ? 1 : 0;
    LaneSum maximal;
    maximal.full = ties - ties % 4;
    for (int64_t i = 0; i < n; ++i) {
      if (y[i] == top) maximal.add(y[i]);
    }
    sum = maximal.total();
    count = maximal.count;
  }
  return (sum - total) / (double)count;
}

void apply_threshold(const double* y, int64_t n, double tau, double* out) {
  for (int64_t i = 0; i < n; ++i) out[i] = std::max(y[i] - tau, 0.0);
}

// Sum and count of the values above t, in four interleaved partial sums
// (Michelot's passes), and the smallest value. Lane k takes values 4j + k
// and the last n mod 4 go to lane 0, so over a set whose values are all
// above t this is LaneSum's canonical order. Written with GCC's vector
// extension so the four lanes are one register (the scalar form was not
// vectorised); each add and compare is the same IEEE operation a scalar
// lane would do.
struct SumCount {
  double sum;
  int64_t count;
  double min;
};

SumCount sum_above(const double* __restrict y, int64_t n, double t) {
  typedef double Lanes __attribute__((vector_size(32)));
  typedef int64_t Masks __attribute__((vector_size(32)));
  constexpr double kInf = std::numeric_limits<double>::infinity();
  Lanes partial = {0.0, 0.0, 0.0, 0.0};
  Masks counts = {0, 0, 0, 0};
  Lanes mins = {kInf, kInf, kInf, kInf};
  const Lanes threshold = {t, t, t, t};
  int64_t i = 0;
  for (; i + 4 <= n; i += 4) {
    Lanes x;
    std::memcpy(&x, y + i, sizeof(x));
    const Masks above = x > threshold;    // all ones where x > t (never for NaN)
    const Masks bits = (Masks)x & above;  // x, or +0.0 where not above
    Lanes kept;
    std::memcpy(&kept, &bits, sizeof(kept));
    partial += kept;
    counts -= above;
    mins = x < mins ? x : mins;
  }
  double lane[4];
  double low[4];
  int64_t count[4];
  std::memcpy(lane, &partial, sizeof(lane));
  std::memcpy(low, &mins, sizeof(low));
  std::memcpy(count, &counts, sizeof(count));
  for (; i < n; ++i) {
    if (y[i] > t) {
      lane[0] += y[i];
      ++count[0];
    }
    low[0] = y[i] < low[0] ? y[i] : low[0];
  }
  return SumCount{(lane[0] + lane[1]) + (lane[2] + lane[3]), count[0] + count[1] + count[2] + count[3],
                  std::min(std::min(low[0], low[1]), std::min(low[2], low[3]))};
}

// Copies the values above t, in order (branch-free), returns how many.
int64_t keep_above(const double* y, int64_t n, double t, double* out) {  // out may be y (kept <= i)
  int64_t kept = 0;
  for (int64_t i = 0; i < n; ++i) {
    out[kept] = y[i];
    kept += y[i] > t ? 1 : 0;
  }
  return kept;
}

}  // namespace

double simplex_threshold_michelot(const double* y, int64_t n, double total, double* scratch) {
  MAORL_ASSERT(n > 0 && total > 0.0);
  // Michelot (1986): t_0 = (sum y - C) / n is a lower bound of the threshold
  // (sum max(y_i - t, 0) >= sum (y_i - t)); t_{k+1} = (sum_{y_i > t_k} y_i - C)
  // / |{y_i > t_k}| rises to it while the set shrinks, and the set stops
  // changing after a few passes. Each pass keeps the survivors (in index
  // order) in scratch, so later passes are shorter.
  constexpr int kPassesMax = 64;
  const SumCount first = sum_above(y, n, -std::numeric_limits<double>::infinity());
  double t = (first.sum - total) / (double)first.count;
  // Every value above t_0 (the usual case of an aligner step, whose support
  // is nearly every row): the first pass below would keep all n and sum them
  // in the same lanes as the pass above, so t_0 is already its result, bit
  // for bit (issue 15).
  if (first.count == n && first.min > t) return t;
  int64_t count = first.count;
  double* survivors = scratch;
  int64_t survivor_count = keep_above(y, n, t, survivors);
  bool converged = false;
  SumCount final_set{0.0, 0, 0.0};
  for (int pass = 0; pass < kPassesMax; ++pass) {
    const SumCount above = sum_above(survivors, survivor_count, t);
    if (above.count == 0 || above.count >= count) {
      converged = above.count > 0;
      final_set = above;
      break;
    }
    count = above.count;
    t = (above.sum - total) / (double)count;
    survivor_count = keep_above(survivors, survivor_count, t, survivors);
  }
  if (!converged) return simplex_threshold_condat(y, n, total, scratch);
  // The canonical threshold over {y_i > t}. The survivors were kept by
  // keep_above with this same t, so every survivor is above t and the last
  // pass summed exactly that set, in index order, in sum_above's lanes: the
  // canonical sum, term for term (no further pass).
  MAORL_ASSERT(final_set.count == survivor_count);
  return (final_set.sum - total) / (double)final_set.count;
}

double simplex_project_michelot(const double* y, int64_t n, double total, double* scratch, double* out) {
  const double tau = simplex_threshold_michelot(y, n, total, scratch);
  apply_threshold(y, n, tau, out);
  return tau;
}

double simplex_threshold_sort(const double* y, int64_t n, double total, double* scratch) {
  MAORL_ASSERT(n > 0 && total > 0.0);
  // The report's Algorithm 1, line 2: sort descending.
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
  return canonical_threshold(y, n, total, tau);
}

double simplex_project_sort(const double* y, int64_t n, double total, double* scratch, double* out) {
  const double tau = simplex_threshold_sort(y, n, total, scratch);
  apply_threshold(y, n, tau, out);  // Algorithm 1, line 5
  return tau;
}

double simplex_threshold_condat(const double* y, int64_t n, double total, double* scratch) {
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
  return canonical_threshold(y, n, total, rho);
}

double simplex_project_condat(const double* y, int64_t n, double total, double* scratch, double* out) {
  const double tau = simplex_threshold_condat(y, n, total, scratch);
  apply_threshold(y, n, tau, out);
  return tau;
}

// ---- weighted (row multiplicities, issue 13, D77) ------------------------------

namespace {

// The canonical weighted threshold over {y_i > tau_found}, in index order.
// The set is never empty in exact arithmetic; when rounding empties it
// (total negligible next to |y|) the maximal elements are the support, as
// in canonical_threshold.
double canonical_weighted_threshold(const double* y, const double* c, int64_t n, double total, double tau_found) {
  double sum = 0.0;
  double weight = 0.0;
  for (int64_t i = 0; i < n; ++i) {
    if (y[i] > tau_found) {
      sum += c[i] * y[i];
      weight += c[i];
    }
  }
  if (weight == 0.0) {
    const double top = *std::max_element(y, y + n);
    for (int64_t i = 0; i < n; ++i) {
      if (y[i] == top) {
        sum += c[i] * y[i];
        weight += c[i];
      }
    }
  }
  return (sum - total) / weight;
}

}  // namespace

double simplex_threshold_weighted_sort(const double* y, const double* c, int64_t n, double total,
                                       WeightedValue* scratch) {
  MAORL_ASSERT(n > 0 && total > 0.0);
  // Algorithm 1 on the expanded vector: in descending order, a value held c
  // times enters the prefix with all its copies at once. Within a run of k
  // copies of v after a prefix (P, W), v - (P + k v - C) / (W + k) has the
  // sign of W v - P + C for every k, so Algorithm 1's test keeps either
  // the whole run or none of it.
  for (int64_t i = 0; i < n; ++i) scratch[i] = WeightedValue{y[i], c[i]};
  std::sort(scratch, scratch + n, [](const WeightedValue& l, const WeightedValue& r) { return l.value > r.value; });
  double prefix_sum = 0.0;
  double prefix_weight = 0.0;
  double tau = scratch[0].value - total / scratch[0].weight;
  for (int64_t k = 0; k < n; ++k) {
    prefix_sum += scratch[k].weight * scratch[k].value;
    prefix_weight += scratch[k].weight;
    const double candidate = (prefix_sum - total) / prefix_weight;
    if (scratch[k].value - candidate > 0.0) tau = candidate;
  }
  return canonical_weighted_threshold(y, c, n, total, tau);
}

double simplex_threshold_weighted_michelot(const double* y, const double* c, int64_t n, double total,
                                           WeightedValue* scratch) {
  MAORL_ASSERT(n > 0 && total > 0.0);
  // Michelot's passes with weights: t_0 = (sum c y - C) / sum c is a lower
  // bound (sum c max(y - t, 0) >= sum c (y - t)), and t_{k+1} = (sum over
  // {y > t_k} of c y - C) / (sum over it of c) rises to the threshold while
  // the set shrinks; it stops when the set stops shrinking. After 64 passes
  // it falls back to the sort.
  constexpr int kPassesMax = 64;
  double sum = 0.0;
  double weight = 0.0;
  double low = std::numeric_limits<double>::infinity();
  for (int64_t i = 0; i < n; ++i) {
    sum += c[i] * y[i];
    weight += c[i];
    low = y[i] < low ? y[i] : low;
  }
  double t = (sum - total) / weight;
  // Every value above t_0 (no NaN: the sum would be NaN): the first pass
  // below would keep all n and return the canonical threshold at this t, so
  // return it now (issue 15, D78).
  if (low > t) return canonical_weighted_threshold(y, c, n, total, t);
  int64_t count = n;
  int64_t kept = 0;
  for (int64_t i = 0; i < n; ++i) {
    scratch[kept] = WeightedValue{y[i], c[i]};
    kept += y[i] > t ? 1 : 0;
  }
  for (int pass = 0; pass < kPassesMax; ++pass) {
    sum = 0.0;
    weight = 0.0;
    int64_t above = 0;
    for (int64_t i = 0; i < kept; ++i) {
      if (scratch[i].value > t) {
        sum += scratch[i].weight * scratch[i].value;
        weight += scratch[i].weight;
        ++above;
      }
    }
    if (above == 0) break;  // rounding emptied the set: the canonical pass decides
    if (above >= count) return canonical_weighted_threshold(y, c, n, total, t);
    count = above;
    t = (sum - total) / weight;
    int64_t next = 0;
    for (int64_t i = 0; i < kept; ++i) {
      scratch[next] = scratch[i];
      next += scratch[i].value > t ? 1 : 0;
    }
    kept = next;
  }
  return simplex_threshold_weighted_sort(y, c, n, total, scratch);
}

}  // namespace maorl
