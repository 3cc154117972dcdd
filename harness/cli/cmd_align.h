// maorl align --dataset FILE --rollout FILE [...] --out PRIORITIES.csv
#pragma once

#include <cstdint>

#include "core/status.h"

namespace maorl {

int cmd_align(int argc, char** argv);

// What `maorl align` computes, callable on rows in memory (the CLI and the
// Python module's maorl.align both call it, so the numbers are the same):
// priorities over the dataset rows Y aligned to the rollout rows X by
// `iterations` steps of the chosen optimiser from uniform priorities
// (Eq. 4.2, Algorithm 4).
// Rows are [s0, s1, s2, a, ns0, ns1, ns2]; any finite values (on the
// lattice or off it). rollout_weights (p_pi) may be null: weight 1 each.
struct AlignRowsRequest {
  const float* dataset_rows = nullptr;  // dataset_count x 7
  int64_t dataset_count = 0;
  const float* rollout_rows = nullptr;  // rollout_count x 7
  int64_t rollout_count = 0;
  const double* rollout_weights = nullptr;  // rollout_count, each finite and >= 0, or null
  double lengthscale = 1.0;
  double truncation = 1e-3;
  int32_t iterations = 100;
  double capacity_sum = 0.0;  // C; 0 = the number of dataset rows
  // "adam", "pgd" or "solve" (align.optimizer, docs/alignment.md
  // "Optimisers"); with solve, `iterations` caps the FISTA iterations and
  // `tolerance` stops them (relative change of p).
  const char* optimizer = "pgd";  // the run's default (AlignConfig, D76)
  double tolerance = 0.0;
};
struct AlignRowsResult {
  double mmd_before = 0.0;  // normalised MMD (Eq. 3.7) at uniform priorities
  double mmd_after = 0.0;
  int32_t iterations_run = 0;
  int64_t nonzero_priorities = 0;
  double capacity_sum = 0.0;  // the C used
};
// Validates the request (counts, finite rows and weights, parameter ranges),
// writes dataset_count priorities into `priorities`.
Status align_rows(const AlignRowsRequest& request, double* priorities, AlignRowsResult* result);

}  // namespace maorl
