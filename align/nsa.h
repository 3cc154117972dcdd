// Nearest State-Action (NSA) queue alignment (§4.2, Algorithm 3).
//
// find: the dataset rows within a tolerance of a synthetic transition, with
// the dataset bucketed by its (rounded) start state (x, y, dir), so a query
// scans only the buckets whose start states can be within the tolerance
// (§4.2.3). Distance on the 7-vector [s, a, s'] is max-abs (default) or
// Euclidean; a row matches when distance <= tolerance (default 0.5: on the
// integer GridWorld lattice that is an exact match, while a learned model's
// prediction that rounds to the right cell still matches).
//
// The queue: a fixed-capacity FIFO of row indices sampled uniformly. Indices
// < M are dataset rows; OOD synthetic transitions (§4.2.1: penalty reward,
// terminal) are stored in a preallocated region and named M + slot. That
// region is a ring at least as large as the queue, so a queued index always
// names the row that was pushed with it (the queue entry is evicted before
// its synthetic slot is reused).
//
// Duplicates: Algorithm 3 inserts the unique matches of one find; the same
// dataset row found again at a later step is queued again, exactly as an
// online FIFO replay holds a transition visited twice (§4.2.2).
#pragma once

#include <cstdint>

#include "align/kernel.h"
#include "alloc/arena.h"
#include "core/rng.h"
#include "core/state_table.h"
#include "core/status.h"

namespace maorl {

enum class NsaDistance : int32_t { kMaxAbs = 0, kEuclidean = 1 };

struct NsaConfig {
  int64_t dataset_rows = 0;           // M
  int64_t queue_capacity = 10000;
  int64_t synthetic_capacity = 0;     // OOD synthetic rows kept; 0 = queue_capacity (must be >= it)
  double tolerance = 0.5;
  NsaDistance distance = NsaDistance::kMaxAbs;
  int32_t max_matches = 256;          // bound on rows one find returns (the closest are kept)
};

struct NsaSizes {
  int64_t queue_capacity = 0;
  int64_t synthetic_capacity = 0;
};

#define MAORL_NSA_STATE(X)                                                     \
  X(int64_t, queue_rows, cfg.queue_capacity)                                   \
  X(int64_t, queue_head, 1)                                                    \
  X(int64_t, queue_size, 1)                                                    \
  X(float, synthetic_rows, cfg.synthetic_capacity * kTransitionWidth)          \
  X(float, synthetic_rewards, cfg.synthetic_capacity)                          \
  X(int64_t, synthetic_inserted, 1) /* total ever; slot = inserted % capacity */ \
  X(int64_t, finds, 1)                                                         \
  X(int64_t, finds_truncated, 1)                                               \
  X(int64_t, rows_queued, 1)
MAORL_DECLARE_STATE(NsaState, NsaSizes, MAORL_NSA_STATE)

struct NsaPlan {
  NsaSizes sizes;
  int32_t key_lo[3] = {0, 0, 0};   // bucket keys: rounded start state
  int32_t key_extent[3] = {1, 1, 1};
  int64_t bucket_count = 0;
  int64_t state_bytes = 0;
  int64_t constant_bytes = 0;
  int64_t workspace_bytes = 0;
  int64_t total_bytes = 0;
};

struct NsaMatch {
  int64_t row;
  double distance;
};

struct Nsa {
  NsaConfig config;
  NsaPlan plan;
  NsaState state;
  int64_t dataset_count = 0;
  float* dataset_rows = nullptr;     // M x 7 copy
  int32_t* bucket_start = nullptr;   // bucket_count + 1
  int32_t* bucket_rows = nullptr;    // M, ascending within a bucket
  NsaMatch* matches = nullptr;       // workspace of one find (all candidates before the bound)
  int64_t* found = nullptr;          // workspace: rows of one find (max_matches)
};

Status nsa_plan(const NsaConfig& config, const float* dataset_rows, NsaPlan* plan);
Status nsa_init(const NsaConfig& config, const NsaPlan& plan, const float* dataset_rows, Arena& arena, Nsa* nsa);

// Algorithm 3, line 2: dataset rows within the tolerance of the synthetic
// transition, in ascending row order; at most max_matches (the closest, ties
// to the lower row; *truncated says so). Returns the count written to rows_out.
int32_t nsa_find(Nsa& nsa, const float row[kTransitionWidth], int64_t* rows_out, bool* truncated);
// Distance used by find.
double nsa_distance(const NsaConfig& config, const float* u, const float* v);
// Algorithm 3, line 3: find, then push the matches onto the FIFO queue.
// Returns the number of rows queued.
int32_t nsa_update(Nsa& nsa, const float row[kTransitionWidth]);
// §4.2.1: an OOD synthetic transition with the penalty reward (terminal)
// goes into the queue directly; its index is M + slot.
int64_t nsa_push_synthetic(Nsa& nsa, const float row[kTransitionWidth], float penalty_reward);
// Algorithm 3, line 4: count indices uniformly from the queue, without
// replacement when the queue holds at least count rows. Queue must be non-empty.
void nsa_sample(const Nsa& nsa, Rng& rng, int32_t count, int64_t* out);

// Row of an index (dataset row, or synthetic row for index >= M).
const float* nsa_row(const Nsa& nsa, int64_t index);
float nsa_synthetic_reward(const Nsa& nsa, int64_t index);
bool nsa_is_synthetic(const Nsa& nsa, int64_t index);

}  // namespace maorl
