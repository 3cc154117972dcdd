// The per-episode misalignment diagnostic of §3.5.2 / Figure 3.11: the
// weighted MMD^2 (Eq. 3.7, both weight vectors normalised to sum 1) between
// the n-step transitions of the greedy evaluation rollout and the agent's
// sampling distribution over its buffer (the FIFO replay, the dataset, the
// NSA queue). Rows are [s, a, s'] (Eq. 3.5); the kernel is the aligner's RBF
// with its lengthscale and truncation. Exact for the truncated kernel: rows
// are merged when identical and paired only within the cutoff radius, found
// through a grid over (s0, s1). All memory is planned and carved from an
// arena at init; evaluation allocates nothing.
#pragma once

#include <cstdint>

#include "align/kernel.h"
#include "alloc/arena.h"
#include "core/status.h"

namespace maorl {

struct MmdProbe {
  RbfKernel kernel;
  int64_t capacity = 0;      // rows per side
  int32_t cell_radius = 1;   // neighbouring grid cells to visit (cells are 1 x 1)
  // One side's rows after merging: rows (capacity x 7), weights, and a
  // counting-sorted grid over the first two coordinates.
  struct Side {
    float* rows = nullptr;
    double* weights = nullptr;
    int64_t count = 0;
    int32_t* order = nullptr;       // row indices sorted for merging (scratch)
    int32_t* cell_start = nullptr;  // kCells + 1
    int32_t* cell_rows = nullptr;   // capacity
    int32_t* cell_cursor = nullptr; // kCells (scratch)
  };
  Side a, b;
  float* raw = nullptr;       // capacity x 7 staging rows before merging
  double* raw_weight = nullptr;
  int64_t raw_count = 0;
  double cached_bb = -1.0;  // the B-B term when B is constant (the offline dataset)
};

int64_t mmd_probe_plan_bytes(int64_t capacity);
Status mmd_probe_init(MmdProbe* probe, int64_t capacity, double lengthscale, double truncation, Arena& arena);

// Fill one side: begin, add rows with weights, end (merges identical rows
// and builds the grid). side 0 = A (rollout), 1 = B (buffer).
void mmd_probe_begin(MmdProbe& probe);
void mmd_probe_add(MmdProbe& probe, const float row[7], double weight);
void mmd_probe_end(MmdProbe& probe, int side);

// MMD^2 = sum_aa + sum_bb - 2 sum_ab over normalised weights. When
// `b_is_constant`, the B-B term is computed once and reused.
double mmd_probe_value(MmdProbe& probe, bool b_is_constant);

}  // namespace maorl
