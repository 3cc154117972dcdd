// Gradient-based buffer alignment (§4.3; Algorithms 4 and 5).
//
// The aligner keeps priorities p over the buffer Y (the M dataset rows plus
// up to ood_capacity OOD rows appended by Algorithm 5) and realigns them to
// the last N rollout rows X (a ring) by projected gradient descent with Adam
// on the weighted MMD objective (Eq. 4.1/4.2):
//     L(p) = p^T K_YY p + p_pi^T K_XX p_pi - 2 p_pi^T K_XY p,
//     subject to p >= 0, 1^T p = C,            gradient 2 K_YY p - 2 b,
// with b = K_XY^T p_pi the linear term.
//
// Amortisation (§4.3.6): K_YY is built once (sparse, via a grid over the
// start position (s0, s1)) and extended in place when an OOD row is added;
// b (and p_pi^T K_XX p_pi) are updated from a rollout row's sparse row
// K(x, Y) when the row enters the ring and again when it leaves (see Speed
// for how that row is found again). K_YY p is computed from p's support only.
//
// Speed (docs/alignment.md, "Speed"): the product streams a compact copy of
// the dataset block of K_YY (columns sorted, 16-bit offsets from a per-segment
// base, values as 16-bit codes into a palette of the distinct kernel values,
// lossless), so it reads 4 bytes per entry instead of 8. A ring row's kernel
// row is not stored: it is recomputed over the rows Y held when it was pushed
// (the OOD count is kept per slot), which gives back exactly the entries it
// added. p_pi^T K_XX p_pi is updated through a grid over the ring rows, so a
// push visits only the ring rows in the 3 x 3 cells around it.
//
// Exactness: b and p_pi^T K_XX p_pi are accumulated in fixed point (int64
// units of 2^-40 and 2^-20) so that the incremental value is bit-for-bit the
// from-scratch sum over the current ring whatever the order of pushes and
// evictions. Priorities, Adam moments and the gradient are double.
//
// Every mutable quantity is in AlignState (one state table). Everything else
// in Aligner is either constant after init (the dataset copy, its grid, the
// dataset block of K_YY) or workspace fully rewritten before it is read.
#pragma once

#include <cstdint>

#include "align/kernel.h"
#include "align/simplex.h"
#include "alloc/arena.h"
#include "core/rng.h"
#include "core/state_table.h"
#include "core/status.h"

namespace maorl {

// kMichelot is the default: same canonical threshold as kCondat (so the same
// p unless two found thresholds straddle a value within rounding), about 8x
// faster at M = 13k (docs/alignment.md).
enum class SimplexProjection : int32_t { kCondat = 0, kSort = 1, kMichelot = 2 };

// How aligner_step moves p (docs/alignment.md "Optimisers"):
// kAdam   projected Adam with the §4.3.7 learning-rate schedule (the report's
//         implementation), `iterations` steps;
// kPgd    Eq. 4.4 literally: fixed-step projected gradient, step 1 / L with
//         L = 2 G, G the largest absolute row sum of K_YY (Gershgorin, so
//         G >= lambda_max(K_YY) and the step is safe after OOD rows are added);
//         `iterations` steps;
// kSolve  accelerated projected gradient (FISTA, Beck and Teboulle 2009) from
//         the warm start, same step, until the relative change of p is below
//         `tolerance` or `solve_iterations_max` iterations: the exact
//         constrained optimum the report only speculates about (§6.1.3).
enum class AlignOptimizer : int32_t { kAdam = 0, kPgd = 1, kSolve = 2 };

struct AlignConfig {
  int64_t dataset_rows = 0;        // M
  int64_t ood_capacity = 4096;     // most OOD rows Algorithm 5 may append
  int64_t ring_capacity = 10000;   // N, the rollout window X
  double lengthscale = 0.5;        // l of the RBF kernel (the run's default, D72)
  double truncation = 1e-3;        // tau: kernel values below it are zero (0 = dense)
  int32_t iterations = 3;          // PGD iterations per aligner_step
  double tolerance = 0.0;          // stop when |p_new - p_old| / |p_old| < tolerance (0 = run all)
  double reward_boost = 10.0;      // p_pi weight of a rewarding rollout row (§4.3.7; the run's default, D76)
  double gamma_dup = 0.05;         // Algorithm 5: insert only if max k(z, y_ood) < 1 - gamma_dup
  int32_t max_row_nnz = 0;         // entries kept per row K(x, Y); 0 = planned from the data
  double capacity_sum = 0.0;       // C; 0 = the current number of rows in Y (M + OOD rows; with row_counts, their sum + OOD rows)
  double learning_rate_fixed = 0.0;       // > 0 replaces the §4.3.7 schedule
  bool learning_rate_count_saturates = false;  // N in the schedule stops at ring_capacity
  bool track_rollout_self_term = true;    // keep p_pi^T K_XX p_pi incrementally (for the MMD)
  bool compact_product = true;            // K_YY p from the compact copy (false: the float CSR, same values)
  SimplexProjection projection = SimplexProjection::kMichelot;
  AlignOptimizer optimizer = AlignOptimizer::kPgd;  // the run's default (D76)
  int32_t solve_iterations_max = 200;
  // p_pi = 1 per rollout row (false, the report's Eq. 4.1), or scaled by
  // C / sum(p_pi) so both sides of the MMD carry the same mass (true).
  bool rollout_mass_match = false;
  // A lower bound inside the projection (issue 27; docs/decisions.md D89):
  // p is projected onto {p_i >= l, sum c_i p_i = C} with l = priority_floor
  // * C / sum c_i, so at least this share of the sampling mass is uniform
  // over the rows and the MMD is minimised for the distribution actually
  // sampled. 0, the report's Eq. 4.4, keeps every bit.
  double priority_floor = 0.0;
  double adam_beta1 = 0.9;
  double adam_beta2 = 0.999;
  double adam_epsilon = 1e-8;
  // Row multiplicities (issue 13, D77): dataset row i stands for
  // row_counts[i] >= 1 identical copies, each with priority p_i (so its
  // sampling mass is c_i p_i). Null, or all 1, is the plain aligner, bit for
  // bit. Read by aligner_plan and aligner_init only: init copies the counts
  // into its arena and clears this pointer in its own copy of the config.
  const int32_t* row_counts = nullptr;
};

// Array lengths of the state table, resolved by aligner_plan.
struct AlignSizes {
  int64_t y_capacity = 0;          // M + ood_capacity
  int64_t ring_capacity = 0;
  int64_t ood_capacity = 0;
  int64_t extension_capacity = 0;  // K_YY entries an OOD row can add: ood_capacity * (2 * max_row_nnz + 1)
  int64_t grid_cell_count = 0;
};

#define MAORL_ALIGN_STATE(X)                                                          \
  X(double, priorities, cfg.y_capacity)           /* p, §4.3.1 */                    \
  X(double, adam_first_moment, cfg.y_capacity)                                        \
  X(double, adam_second_moment, cfg.y_capacity)                                       \
  X(int64_t, adam_step, 1)                                                            \
  X(double, adam_beta_powers, 2)                  /* beta1^t, beta2^t */              \
  X(int64_t, linear_term_fixed, cfg.y_capacity)   /* b = K_XY^T p_pi, units 2^-40 */  \
  X(double, linear_term, cfg.y_capacity)          /* b as double, same values */      \
  X(int64_t, rollout_self_term_fixed, 1)          /* p_pi^T K_XX p_pi, units 2^-20 */ \
  X(float, ring_rows, cfg.ring_capacity * kTransitionWidth)                           \
  X(double, ring_weights, cfg.ring_capacity)                                          \
  X(int32_t, ring_row_nnz, cfg.ring_capacity)                                         \
  X(int32_t, ring_ood_count, cfg.ring_capacity)   /* OOD rows in Y when the slot was pushed */ \
  X(int32_t, ring_cell_head, cfg.grid_cell_count) /* oldest ring slot per grid cell, -1 none */ \
  X(int32_t, ring_cell_tail, cfg.grid_cell_count) /* newest ring slot per grid cell */ \
  X(int32_t, ring_cell_next, cfg.ring_capacity)   /* next newer slot in the same cell */ \
  X(int64_t, ring_head, 1)                                                            \
  X(int64_t, ring_size, 1)                                                            \
  X(int64_t, rollout_rows_seen, 1)                                                    \
  X(int64_t, rows_truncated, 1)                                                       \
  X(float, ood_rows, cfg.ood_capacity * kTransitionWidth)                             \
  X(int64_t, ood_count, 1)                                                            \
  X(int64_t, ood_rejected, 1)                                                         \
  X(int32_t, ood_cell_head, cfg.grid_cell_count)                                      \
  X(int32_t, ood_cell_next, cfg.ood_capacity)                                         \
  X(int32_t, extension_head, cfg.y_capacity)                                          \
  X(int32_t, extension_next, cfg.extension_capacity)                                  \
  X(int32_t, extension_columns, cfg.extension_capacity)                               \
  X(float, extension_values, cfg.extension_capacity)                                  \
  X(int64_t, extension_count, 1)                                                      \
  X(int32_t, support_rows, cfg.y_capacity)             /* indices with p > 0, ascending */ \
  X(int64_t, support_size, 1)                                                        \
  X(double, sampling_cumulative, cfg.y_capacity)  /* prefix sums of p (c p with counts) over support */ \
  X(int64_t, align_steps, 1)                                                          \
  X(int64_t, iterations_total, 1)                                                     \
  X(double, kyy_row_abs_sum, cfg.y_capacity)      /* sum_j |K_ij|, for the pgd/solve step */ \
  X(double, kyy_row_abs_sum_max, 1)               /* G, Gershgorin bound on lambda_max */
MAORL_DECLARE_STATE(AlignState, AlignSizes, MAORL_ALIGN_STATE)

// The grid over the start position (s0, s1): cells at least as wide as the
// cutoff radius, so every row within the radius of x lies in the 3 x 3 cells
// around x's cell. Coordinates outside the grid are clamped to its border
// cells, which keeps that property (clamping never increases a cell distance).
// Rows per chunk of the sliced K_YY (one 512-bit vector of doubles).
constexpr int64_t kAlignSliceLanes = 8;
// Largest palette the grouped product uses (issue 15, D75): it pays when a
// row holds few distinct kernel values (v0 at l = 0.5: 4), not with more
// and shorter groups (the profile's 2M case, the rows plus copies shifted
// by 0.5, has about 8 values and was 2-3x slower grouped than sliced).
constexpr int64_t kAlignGroupCodesMax = 4;
// ... and when its groups are long: at least this many steps of 8 entries
// per group on average (v0: 6.3), else the sliced copy is kept.
constexpr int64_t kAlignGroupStepsMin = 4;
// A grouped entry with this bit set is padding; the low 15 bits are a column
// offset from the chunk's base, so a grouped chunk spans less than 2^15
// columns (wider chunks read their rows from the segments).
constexpr uint16_t kAlignGroupPad = 0x8000;

struct AlignGrid {
  double origin[2] = {0.0, 0.0};
  double cell_size = 1.0;
  int32_t width = 1;
  int32_t height = 1;
  int64_t cell_count() const { return (int64_t)width * height; }
  int32_t cell_x(float value) const;
  int32_t cell_y(float value) const;
};

struct AlignPlan {
  AlignSizes sizes;
  AlignGrid grid;
  int32_t max_row_nnz = 0;           // resolved bound on entries per kernel row
  int32_t max_dataset_row_nnz = 0;   // largest row of the dataset block of K_YY
  int64_t dataset_nnz = 0;           // entries of the dataset block of K_YY
  int64_t kyy_segment_count = 0;     // compact K_YY: runs of one row whose columns span < 2^16
  int64_t kyy_palette_size = 0;      // distinct float values of the dataset block (0: too many, floats kept)
  int64_t kyy_chunk_entries = 0;     // sliced K_YY: entries of the chunks that fit 16-bit offsets, padding included
                                     // (0 when the grouped copy replaces it)
  bool kyy_grouped = false;          // the product reads the grouped copy (a palette of at most kAlignGroupCodesMax values)
  int64_t kyy_group_count = 0;       // grouped K_YY: (chunk, palette value) runs
  int64_t kyy_group_entries = 0;     // grouped K_YY: 16-bit entries, padding included
  bool weighted = false;             // some row count is above 1 (D77); false: the counts are ignored
  int64_t copies = 0;                // sum of the row counts: the M of the uncollapsed dataset
  int64_t state_bytes = 0;
  int64_t constant_bytes = 0;        // dataset copy, grid, K_YY dataset block
  int64_t workspace_bytes = 0;
  int64_t total_bytes = 0;           // what aligner_init carves from its arena
};

// Counters a profiler may read; the engine itself never reads a clock.
struct AlignStepStats {
  int32_t iterations_run = 0;
  double relative_change = 0.0;  // |p_new - p_old| / |p_old| of the last iteration
  double learning_rate = 0.0;
  int64_t support_size = 0;
};

struct KernelEntry {
  int32_t column;
  float value;
};

// Profiling hook (maorl profile): called at the start and end of each phase
// when set. It is not state and never reads into it; the engine runs
// identically with or without it.
enum class AlignPhase : int32_t {
  kEvictRow = 0,      // kernel row of the row leaving X, subtracted from b
  kNewKernelRow = 1,  // K(x, Y) of the arriving row, computed once
  kLinearTerm = 2,    // b += w K(x, Y)^T (incremental linear term, §4.3.6)
  kSelfTerm = 3,      // p_pi^T K_XX p_pi bookkeeping (for the MMD)
  kGradientAdam = 4,  // Eq. 4.3 gradient over p's support and the Adam update (one fused pass)
  kProjection = 5,    // Eq. 4.4 projection onto the simplex
  kSamplingTable = 6, // prefix sums over the support for Categorical(p)
  kSampling = 7,      // the minibatch draws (called by the agent)
  kCount = 8,
};
struct AlignPhaseHook {
  void (*mark)(void* context, AlignPhase phase, bool begin) = nullptr;
  void* context = nullptr;
};

struct Aligner {
  AlignPhaseHook* phase_hook = nullptr;  // profiling only
  AlignConfig config;
  AlignPlan plan;
  RbfKernel kernel;
  AlignState state;
  // Constant after init.
  int64_t dataset_count = 0;
  float* dataset_rows = nullptr;      // M x 7 copy
  int32_t* cell_start = nullptr;      // grid cells + 1: dataset rows of cell c are cell_rows[cell_start[c] .. cell_start[c+1])
  int32_t* cell_rows = nullptr;
  int64_t* kyy_row_start = nullptr;   // dataset block of K_YY, CSR (symmetric, so rows are columns)
  int32_t* kyy_columns = nullptr;
  float* kyy_values = nullptr;
  // Compact copy of the same block, same entry order (ascending column within
  // a row): row j is segments kyy_row_segment[j] .. kyy_row_segment[j+1]; a
  // segment holds entries kyy_segment_start[s] .. kyy_segment_start[s+1] with
  // column = kyy_segment_base[s] + (entry & 0xffff) and value
  // kyy_palette[entry >> 16] when the palette is in use, else kyy_values[e].
  int32_t* kyy_row_segment = nullptr;
  int64_t* kyy_segment_start = nullptr;
  int32_t* kyy_segment_base = nullptr;
  uint32_t* kyy_packed = nullptr;     // offset | code << 16
  double* kyy_palette = nullptr;      // (double) of each distinct float value, then 0.0 (the sliced copy's padding)
  // Sliced copy of the same block for the gather-form product (issue 15,
  // D74): rows in chunks of kAlignSliceLanes rows (kyy_chunk_rows: within
  // each window of 256 rows, longest first); chunk c holds
  // kAlignSliceLanes-wide steps kyy_chunk_start[c] .. kyy_chunk_start[c+1]
  // (in entries), entry kyy_chunk_start[c] + k * lanes + lane being the k-th
  // entry of row kyy_chunk_rows[c * lanes + lane] (ascending column order), padded with zero
  // values to the chunk's longest row. Column = kyy_chunk_base[c] + (entry &
  // 0xffff); value kyy_palette[entry >> 16] with the palette, else
  // kyy_chunk_values. kyy_chunk_base[c] < 0: the chunk's columns span 2^16
  // or more, and its rows are read from the segments above instead.
  int64_t* kyy_chunk_start = nullptr;
  int32_t* kyy_chunk_base = nullptr;
  int32_t* kyy_chunk_rows = nullptr;  // the row of each lane (-1: padding), rows longest first per window

  uint32_t* kyy_chunk_packed = nullptr;
  float* kyy_chunk_values = nullptr;  // only without a palette
  // Grouped copy (issue 15, D75), used instead of the sliced one when the
  // palette has at most kAlignGroupCodesMax values: the same chunks, rows
  // and bases, but each chunk's entries are split by palette value. Chunk c
  // holds groups kyy_chunk_group[c] .. kyy_chunk_group[c+1]; group g holds
  // kAlignSliceLanes-wide steps kyy_group_start[g] .. kyy_group_start[g+1]
  // (in entries) of 16-bit column offsets from the chunk's base, entry
  // kyy_group_start[g] + k * lanes + lane being the k-th column of lane's
  // row with value kyy_group_value[g] (ascending column order); a lane with
  // fewer such columns is padded with kAlignGroupPad (adds nothing). Row i's
  // output is the sum over its groups (values ascending) of value * (sum of
  // v over the group's columns). kyy_chunk_base[c] < 0: the chunk's columns
  // span 2^15 or more, its rows are read from the segments.
  int32_t* kyy_chunk_group = nullptr;
  int64_t* kyy_group_start = nullptr;
  int64_t* kyy_group_full = nullptr;  // entries of group g before kyy_group_full[g] have no padding
  double* kyy_group_value = nullptr;
  uint16_t* kyy_group_index = nullptr;
  // Row multiplicities (D77), only when plan.weighted: c_i for the dataset
  // rows, 1 for the OOD slots (Algorithm 5's rows are single). Null otherwise.
  double* row_weight = nullptr;
  // Workspace, rewritten before every read.
  double* weighted_vector = nullptr;  // c * v, the vector K_YY is applied to (weighted only)
  WeightedValue* weighted_scratch = nullptr;  // the weighted projection's scratch (weighted only)
  double* product = nullptr;          // K_YY p (weighted: K_YY (c * p), the per-copy product)
  double* gradient = nullptr;
  double* previous = nullptr;         // p before the iteration (tolerance test; FISTA's p_{k-1})
  double* extrapolated = nullptr;     // FISTA's y_k
  int32_t* extrapolated_rows = nullptr;  // nonzero entries of y_k, ascending
  double* projection_scratch = nullptr;
  KernelEntry* candidates = nullptr;  // a kernel row before the nnz bound is applied
  int32_t* row_columns = nullptr;     // one kernel row (max_row_nnz), for OOD inserts and recomputation
  float* row_values = nullptr;
  // Derived from the ring, not state (issue 15, D83): its rows grouped by
  // exact bits of (row, weight), so that p_pi^T K_XX p_pi's update visits
  // each distinct pair once and adds count x term. Kept in step with the
  // ring by aligner_push_rollout and rebuilt from the restored ring by
  // aligner_after_restore; unused without track_rollout_self_term.
  // Group g: row ring_group_rows[7 g ..], weight, count of ring slots; the
  // groups of a grid cell are a doubly linked list, those of a hash bucket
  // a singly linked one (which also links the free groups).
  int32_t* ring_group_of_slot = nullptr;   // ring_capacity: the group of each occupied slot
  float* ring_group_rows = nullptr;        // ring_capacity x 7
  double* ring_group_weight = nullptr;
  int32_t* ring_group_count = nullptr;
  int32_t* ring_group_cell_next = nullptr;
  int32_t* ring_group_cell_prev = nullptr;
  int32_t* ring_group_hash_next = nullptr;
  int32_t* ring_group_cell_head = nullptr;  // grid_cell_count
  int32_t* ring_group_bucket = nullptr;     // ring_group_bucket_count heads, a power of two
  int64_t ring_group_bucket_count = 0;
  int32_t ring_group_free = -1;             // first free group
};

// ---- planning and init -------------------------------------------------------
// Validates the configuration and the dataset (finite rows), lays out the grid,
// counts the entries of the dataset block of K_YY and sizes every array.
// Uses heap temporaries (it runs once, before any arena exists).
Status aligner_plan(const AlignConfig& config, const float* dataset_rows, AlignPlan* plan);
// Builds the grid and K_YY, sets uniform priorities C / M, empty ring.
Status aligner_init(const AlignConfig& config, const AlignPlan& plan, const float* dataset_rows, Arena& arena,
                    Aligner* aligner);
// Checks a restored state's counters against the plan (snapshots are written
// and read by core/ through state.visit()), then rebuilds the one derived
// structure, the ring's groups (D83), from the restored ring; every other
// cache is in the state.
Status aligner_after_restore(Aligner& aligner);

// ---- rollout ring (X, p_pi) ----------------------------------------------------
// p_pi weight of a rollout row with reward r: reward_boost if r > 0, else 1 (§4.3.7).
double aligner_rollout_weight(const AlignConfig& config, double reward);
// Largest weight the fixed-point accumulators accept for this configuration.
double aligner_rollout_weight_max(const AlignConfig& config);
// Appends x to the ring (evicting the oldest row when full).
void aligner_push_rollout(Aligner& aligner, const float row[kTransitionWidth], double weight);

// Phases of a push, callable alone so a profiler can time them.
// The sparse row K(x, Y) over the current Y, at most max_row_nnz entries (the
// largest are kept, ties to the lower column; *truncated says it happened).
int32_t aligner_kernel_row(Aligner& aligner, const float row[kTransitionWidth], int32_t* columns, float* values,
                           bool* truncated);
// b += sign * weight * row (fixed point).
void aligner_linear_term_update(Aligner& aligner, const int32_t* columns, const float* values, int32_t nnz,
                                double weight, int32_t sign);
// Fixed-point change of p_pi^T K_XX p_pi when x (not in the ring, or in slot
// skip_slot which is excluded) enters with weight w: 2 sum_j w w_j k(x, x_j) + w^2.
int64_t aligner_self_term_delta(const Aligner& aligner, const float row[kTransitionWidth], double weight,
                                int64_t skip_slot);

// ---- Algorithm 5 -------------------------------------------------------------
// Inserts the OOD row z into Y with priority 0 unless an OOD row already stored
// has k(z, y) >= 1 - gamma_dup. Its K_YY row and column are added in place;
// rows already in the ring keep their stored K(x, Y) (the new column enters b
// through rollout rows that arrive later). Error when ood_capacity is full.
Status aligner_add_ood(Aligner& aligner, const float row[kTransitionWidth], bool* inserted);

// ---- the alignment step (Algorithm 4 with Eq. 4.4) -----------------------------
AlignStepStats aligner_step(Aligner& aligner);
// Phases of one step.
double aligner_learning_rate(const Aligner& aligner);  // §4.3.7
// product = K_YY p over p's support; with row counts (D77) K_YY (c * p), the
// per-copy product of the uncollapsed problem.
void aligner_compute_product(Aligner& aligner);
// product = K_YY v for any finite v whose nonzero entries are rows[0 .. count),
// ascending (the order of the terms of each output; the gather form reads
// every v_j of the dataset block, so the other entries must be zero).
void aligner_compute_product_of(Aligner& aligner, const double* v, const int32_t* rows, int64_t count);
// gradient = 2 (K_YY p - s b), Eq. 4.3. No step calls it: aligner_step fuses
// it with the Adam update; the tests hold the fused step to this reference.
void aligner_compute_gradient(Aligner& aligner);
// s of the gradient: 1, or C / sum(p_pi) with rollout_mass_match.
double aligner_rollout_mass_scale(const Aligner& aligner);
// The pgd / solve step 1 / (2 G) (see AlignOptimizer).
double aligner_fixed_step(const Aligner& aligner);
void aligner_adam_update(Aligner& aligner, double learning_rate);
void aligner_project(Aligner& aligner);                // onto {p >= 0, sum p = C}, rebuilds the support
void aligner_build_sampling_table(Aligner& aligner);

// ---- sampling ----------------------------------------------------------------
// count row indices from Categorical(p) (index >= M names OOD row index - M);
// with row counts (D77), from Categorical(c * p): row j stands for its c_j copies.
void aligner_sample(const Aligner& aligner, Rng& rng, int32_t count, int64_t* out);

// ---- diagnostics ---------------------------------------------------------------
int64_t aligner_active_rows(const Aligner& aligner);   // M + OOD rows stored
// Copies row index stands for: its count (D77), 1 for OOD rows and without counts.
double aligner_row_weight(const Aligner& aligner, int64_t index);
// Rows of the uncollapsed Y: the sum of the counts plus the OOD rows (the
// default C; equal to aligner_active_rows without counts).
int64_t aligner_active_copies(const Aligner& aligner);
double aligner_capacity_sum(const Aligner& aligner);   // C
const float* aligner_y_row(const Aligner& aligner, int64_t index);
double aligner_rollout_self_term(const Aligner& aligner);  // p_pi^T K_XX p_pi
double aligner_rollout_weight_sum(const Aligner& aligner);
// L(p) of Eq. 4.1 (normalised = false), or Eq. 3.7 with p and p_pi each
// normalised to sum 1 (what the CLI prints). Uses the product workspace.
double aligner_mmd(Aligner& aligner, bool normalised);
double aligner_objective(Aligner& aligner, const double* p);  // L(p) for any p (tests)
// From-scratch recomputations over the current ring (tests, restore checks).
void aligner_recompute_linear_term(Aligner& aligner, int64_t* linear_term_fixed_out);
int64_t aligner_recompute_self_term(const Aligner& aligner);
// Per-entry nnz sum of the stored K_YY (dataset block plus OOD extension).
int64_t aligner_kyy_nnz(const Aligner& aligner);

}  // namespace maorl
