// Euclidean projection onto the scaled simplex {p >= 0, 1^T p = C} (Eq. 4.5).
//
// Three algorithms that must agree (a test holds them to 1e-12 relative):
//   - simplex_project_sort: the report's Algorithm 1 (Held et al. 1974; Duchi et al. 2008),
//     sort descending and take the largest prefix whose threshold keeps it
//     positive. O(M log M).
//   - simplex_project_condat: Condat (2016), "Fast projection onto the simplex
//     and the l1 ball", Condat's own Algorithm 2 (not the report's Algorithm 2,
//     the MAORL loop): one online pass that keeps a candidate
//     set, a pass over the discarded elements, then pruning. Observed O(M)
//     (the report's §4.3.2 cites the heap method of van den Berg and Friedlander with O(M + K log M); Condat's
//     method serves the same purpose with a smaller constant).
//   - simplex_project_michelot: below; the aligner's default, being several
//     times faster than Condat's branchy pass at M = 13k (docs/alignment.md).
//
// All end with the same canonical threshold: tau = (sum of y_i > tau_found
// minus C) / count, the set summed in one fixed order (index order in four
// interleaved partial sums, D75), so two results differ only when the found
// thresholds straddle an input value to within rounding.
// Neither allocates; the caller provides the scratch (from an arena).
#pragma once

#include <cstdint>

namespace maorl {

// Scratch doubles each projection needs for an input of length n.
inline int64_t simplex_sort_scratch_count(int64_t n) { return n; }
inline int64_t simplex_condat_scratch_count(int64_t n) { return 2 * n; }

// Projects y[0..n) onto {p >= 0, sum p = total}, total > 0, writing out
// (out may alias y). Returns the threshold tau: out_i = max(y_i - tau, 0).
double simplex_project_sort(const double* y, int64_t n, double total, double* scratch, double* out);
double simplex_project_condat(const double* y, int64_t n, double total, double* scratch, double* out);
// Michelot (1986), "A finite algorithm for finding the projection of a point
// onto the canonical simplex of R^n": threshold passes from a lower bound,
// each a branch-free (vectorisable) sum, with the survivors compacted. Few
// passes in practice; after 64 it falls back to Condat. Same canonical
// threshold, so it agrees with the other two. Scratch: n doubles (fits in
// the Condat scratch, which the aligner allocates).
double simplex_project_michelot(const double* y, int64_t n, double total, double* scratch, double* out);
// The threshold tau alone (the projections above are these plus
// out_i = max(y_i - tau, 0)), for a caller that fuses that pass with its own.
double simplex_threshold_sort(const double* y, int64_t n, double total, double* scratch);
double simplex_threshold_condat(const double* y, int64_t n, double total, double* scratch);
double simplex_threshold_michelot(const double* y, int64_t n, double total, double* scratch);

// Weighted projection for rows held once with a multiplicity (issue 13,
// D77): the projection of the vector that repeats y_i c_i times onto
// {p >= 0, sum p = total} keeps equal entries equal, so it is
// out_i = max(y_i - tau, 0) with sum_i c_i max(y_i - tau, 0) = total.
// These return that tau (c_i >= 1; all c_i = 1 is the unweighted problem,
// but summed in plain index order, not in the lanes above). The canonical
// threshold is (sum of c_i y_i over {y_i > tau_found} - total) / (sum of
// c_i over that set), summed in index order. Condat's online pass has no
// weighted form here: the aligner refuses it with multiplicities.
struct WeightedValue {
  double value;
  double weight;
};
inline int64_t simplex_weighted_scratch_count(int64_t n) { return n; }
double simplex_threshold_weighted_sort(const double* y, const double* c, int64_t n, double total,
                                       WeightedValue* scratch);
double simplex_threshold_weighted_michelot(const double* y, const double* c, int64_t n, double total,
                                           WeightedValue* scratch);

}  // namespace maorl
