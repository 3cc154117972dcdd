#include "align/aligner.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <set>
#include <vector>

#include <Eigen/Core>

#include "align/simplex.h"

namespace maorl {

#define MAORL_ALIGN_PHASE(aligner, phase, begin) \
  if ((aligner).phase_hook != nullptr) (aligner).phase_hook->mark((aligner).phase_hook->context, AlignPhase::phase, begin)
namespace {

// Fixed-point scales of the exact accumulators (see aligner.h).
constexpr double kLinearTermScale = 0x1.0p40;
constexpr double kLinearTermUnit = 0x1.0p-40;
constexpr double kSelfTermScale = 0x1.0p20;
constexpr double kSelfTermUnit = 0x1.0p-20;
// N * w_max must stay below this so neither accumulator can overflow int64:
// b_i <= N w_max 2^40 and p_pi^T K_XX p_pi <= (N w_max)^2 2^20 stay below 2^62.
constexpr double kWeightBudget = 0x1.0p21;
constexpr int32_t kGridCellsPerAxisMax = 64;
// Compact K_YY: a segment's columns lie within base + [0, 2^16); the palette
// holds at most this many distinct values (32 KB of doubles, L1-resident).
constexpr int64_t kSegmentSpan = 1 << 16;
constexpr int64_t kPaletteCapacity = 4096;

int64_t quantise(double value, double scale) { return std::llround(value * scale); }

bool row_is_finite(const float* row) {
  for (int d = 0; d < kTransitionWidth; ++d) {
    if (!std::isfinite(row[d])) return false;
  }
  return true;
}

// Cells [lo, hi] around a row, in one axis.
struct CellRange {
  int32_t x_lo, x_hi, y_lo, y_hi;
};

CellRange neighbour_cells(const AlignGrid& grid, const float* row) {
  const int32_t cx = grid.cell_x(row[0]);
  const int32_t cy = grid.cell_y(row[1]);
  return CellRange{std::max(cx - 1, 0), std::min(cx + 1, grid.width - 1), std::max(cy - 1, 0),
                   std::min(cy + 1, grid.height - 1)};
}

// Calls visit(index, k) for every dataset row with k(x, y) > 0 (truncated kernel),
// cell by cell in row-major cell order and ascending row order within a cell.
template <typename Visit>
void for_each_dataset_neighbour(const AlignGrid& grid, const RbfKernel& kernel, const int32_t* cell_start,
                                const int32_t* cell_rows, const float* dataset_rows, const float* row,
                                Visit&& visit) {
  const CellRange range = neighbour_cells(grid, row);
  for (int32_t cy = range.y_lo; cy <= range.y_hi; ++cy) {
    for (int32_t cx = range.x_lo; cx <= range.x_hi; ++cx) {
      const int64_t cell = (int64_t)cy * grid.width + cx;
      for (int32_t r = cell_start[cell]; r < cell_start[cell + 1]; ++r) {
        const int32_t index = cell_rows[r];
        const double k = kernel.value(row, dataset_rows + (int64_t)index * kTransitionWidth);
        if (k > 0.0) visit(index, k);
      }
    }
  }
}

AlignGrid make_grid(const float* dataset_rows, int64_t count, double cutoff_radius) {
  AlignGrid grid;
  constexpr double kInf = std::numeric_limits<double>::infinity();
  double lo[2] = {kInf, kInf};
  double hi[2] = {-kInf, -kInf};
  for (int64_t i = 0; i < count; ++i) {
    for (int a = 0; a < 2; ++a) {
      lo[a] = std::min(lo[a], (double)dataset_rows[i * kTransitionWidth + a]);
      hi[a] = std::max(hi[a], (double)dataset_rows[i * kTransitionWidth + a]);
    }
  }
  grid.origin[0] = lo[0];
  grid.origin[1] = lo[1];
  const double extent = std::max(hi[0] - lo[0], hi[1] - lo[1]);
  if (!std::isfinite(cutoff_radius)) {
    // No truncation: every row is a neighbour of every row, one cell.
    grid.cell_size = std::max(extent, 1.0) + 1.0;
    grid.width = 1;
    grid.height = 1;
    return grid;
  }
  // Cells no narrower than the cutoff radius (correctness) and no more than
  // 64 per axis (a tiny lengthscale must not explode the cell count).
  grid.cell_size = std::max({cutoff_radius, extent / kGridCellsPerAxisMax, 1e-6});
  grid.width = (int32_t)std::floor((hi[0] - lo[0]) / grid.cell_size) + 1;
  grid.height = (int32_t)std::floor((hi[1] - lo[1]) / grid.cell_size) + 1;
  return grid;
}

// Counting sort of dataset rows into cells (stable: ascending row order in a cell).
void fill_cells(const AlignGrid& grid, const float* dataset_rows, int64_t count, int32_t* cell_start,
                int32_t* cell_rows) {
  const int64_t cells = grid.cell_count();
  for (int64_t c = 0; c <= cells; ++c) cell_start[c] = 0;
  for (int64_t i = 0; i < count; ++i) {
    const float* row = dataset_rows + i * kTransitionWidth;
    ++cell_start[(int64_t)grid.cell_y(row[1]) * grid.width + grid.cell_x(row[0]) + 1];
  }
  for (int64_t c = 0; c < cells; ++c) cell_start[c + 1] += cell_start[c];
  // cell_start[c] is used as a cursor and restored afterwards.
  for (int64_t i = 0; i < count; ++i) {
    const float* row = dataset_rows + i * kTransitionWidth;
    const int64_t cell = (int64_t)grid.cell_y(row[1]) * grid.width + grid.cell_x(row[0]);
    cell_rows[cell_start[cell]++] = (int32_t)i;
  }
  for (int64_t c = cells; c > 0; --c) cell_start[c] = cell_start[c - 1];
  cell_start[0] = 0;
}

// Hash buckets of the ring's groups (D83): a power of two, at least twice
// the most groups there can be (one per ring slot).
int64_t ring_group_buckets(int64_t ring_capacity) {
  int64_t buckets = 1;
  while (buckets < 2 * ring_capacity) buckets *= 2;
  return buckets;
}

int64_t workspace_bytes(const AlignSizes& sizes, int64_t max_row_nnz, bool weighted) {
  const int64_t y = sizes.y_capacity;
  int64_t bytes = 0;
  if (weighted) {  // D77: c * v and the weighted projection's scratch
    bytes += align_up(y * (int64_t)sizeof(double), kArenaAlignment);
    bytes += align_up(simplex_weighted_scratch_count(y) * (int64_t)sizeof(WeightedValue), kArenaAlignment);
  }
  bytes += 4 * align_up(y * (int64_t)sizeof(double), kArenaAlignment);  // product, gradient, previous, extrapolated
  bytes += align_up(y * (int64_t)sizeof(int32_t), kArenaAlignment);       // extrapolated_rows
  bytes += align_up(simplex_condat_scratch_count(y) * (int64_t)sizeof(double), kArenaAlignment);
  bytes += align_up(y * (int64_t)sizeof(KernelEntry), kArenaAlignment);
  bytes += align_up(max_row_nnz * (int64_t)sizeof(int32_t), kArenaAlignment);
  bytes += align_up(max_row_nnz * (int64_t)sizeof(float), kArenaAlignment);
  // The ring's groups (D83).
  const int64_t ring = sizes.ring_capacity;
  bytes += 5 * align_up(ring * (int64_t)sizeof(int32_t), kArenaAlignment);  // of_slot, count, cell_next/prev, hash_next
  bytes += align_up(ring * kTransitionWidth * (int64_t)sizeof(float), kArenaAlignment);
  bytes += align_up(ring * (int64_t)sizeof(double), kArenaAlignment);
  bytes += align_up(sizes.grid_cell_count * (int64_t)sizeof(int32_t), kArenaAlignment);
  bytes += align_up(ring_group_buckets(ring) * (int64_t)sizeof(int32_t), kArenaAlignment);
  return bytes;
}

// Float values the sliced copy keeps: none with a palette (codes instead).
int64_t sliced_value_count(const AlignPlan& plan) {
  return plan.kyy_palette_size > 0 ? 1 : std::max<int64_t>(plan.kyy_chunk_entries, 1);
}

// A chunk of the sliced copy reads 16-bit offsets from its smallest column.
bool chunk_fits(int32_t column_lo, int32_t column_hi) { return (int64_t)column_hi - column_lo < kSegmentSpan; }

// Rows per window of the sliced copy's row order (a few hundred: the rows of
// a window are near each other in the data, so a chunk's columns stay close).
constexpr int64_t kSliceWindow = 256;

int64_t slice_chunk_count(int64_t m) { return (m + kAlignSliceLanes - 1) / kAlignSliceLanes; }

// The sliced copy's layout, computed the same way by the plan and by init:
// within each window of kSliceWindow consecutive rows, rows longest first
// (ties: the lower row first, a total order, so the layout is the same on
// every machine), cut into chunks of kAlignSliceLanes rows, so the rows of a
// chunk have nearly the same length and the padding is small (consecutive
// rows padded to their chunk's longest row nearly doubled the entries on
// v0). order gets slice_chunk_count(m) * kAlignSliceLanes rows, -1 for the
// missing lanes of the last chunk; visit(chunk, longest row, fits) per chunk.
// The order of the rows does not change any output: each is its own row's
// sum.
template <typename Nnz, typename Lo, typename Hi, typename Visit>
void slice_layout(int64_t m, Nnz&& nnz, Lo&& lo, Hi&& hi, int32_t* order, Visit&& visit) {
  for (int64_t i = 0; i < m; ++i) order[i] = (int32_t)i;
  const int64_t padded = slice_chunk_count(m) * kAlignSliceLanes;
  for (int64_t i = m; i < padded; ++i) order[i] = -1;
  for (int64_t w = 0; w < m; w += kSliceWindow) {
    std::sort(order + w, order + std::min(m, w + kSliceWindow), [&](int32_t l, int32_t r) {
      return nnz(l) != nnz(r) ? nnz(l) > nnz(r) : l < r;
    });
  }
  for (int64_t c = 0; c < padded / kAlignSliceLanes; ++c) {
    int64_t len = 0;
    int32_t column_lo = INT32_MAX;
    int32_t column_hi = 0;
    for (int64_t lane = 0; lane < kAlignSliceLanes; ++lane) {
      const int32_t row = order[c * kAlignSliceLanes + lane];
      if (row < 0 || nnz(row) == 0) continue;
      len = std::max<int64_t>(len, nnz(row));
      column_lo = std::min(column_lo, lo(row));
      column_hi = std::max(column_hi, hi(row));
    }
    visit(c, len, chunk_fits(column_lo, column_hi), column_lo == INT32_MAX ? 0 : column_lo);
  }
}

// The grouped copy's layout of one chunk (issue 15, D75), the same for the
// plan and for init: the chunk's rows (order[c * lanes ..], -1 for a missing
// lane) have nnz(row) entries whose k-th column is column(row, k) (ascending)
// and palette code code(row, k). Returns false when the columns span 2^15 or
// more (the chunk's rows are then read from the segments); else calls
// group(code, len) for each code present, ascending, len being the most
// entries any lane has with that code, and sets *base to the smallest column.
template <typename Nnz, typename Column, typename Code, typename Group>
bool grouped_chunk(const int32_t* rows, Nnz&& nnz, Column&& column, Code&& code, int32_t* base, Group&& group) {
  int32_t column_lo = INT32_MAX;
  int32_t column_hi = 0;
  int32_t counts[kAlignSliceLanes][kAlignGroupCodesMax] = {};
  for (int64_t lane = 0; lane < kAlignSliceLanes; ++lane) {
    const int32_t row = rows[lane];
    if (row < 0) continue;
    const int32_t count = nnz(row);
    for (int32_t k = 0; k < count; ++k) {
      column_lo = std::min(column_lo, column(row, k));
      column_hi = std::max(column_hi, column(row, k));
      ++counts[lane][code(row, k)];
    }
  }
  *base = column_lo == INT32_MAX ? 0 : column_lo;
  if (column_lo != INT32_MAX && (int64_t)column_hi - column_lo >= (int64_t)kAlignGroupPad) return false;
  for (int32_t value = 0; value < (int32_t)kAlignGroupCodesMax; ++value) {
    int32_t len = 0;
    int32_t full = INT32_MAX;  // steps where every lane has an entry (no padding)
    for (int64_t lane = 0; lane < kAlignSliceLanes; ++lane) {
      len = std::max(len, counts[lane][value]);
      full = std::min(full, counts[lane][value]);
    }
    if (len > 0) group(value, len, full);
  }
  return true;
}

// Rows per window of the grouped copy's row order.
constexpr int64_t kGroupWindow = 1024;

// The grouped copy's row order (issue 15), the same for the plan and for
// init: within each window of kGroupWindow consecutive rows, rows by their
// entries per palette code, compared as (count of code 0, of code 1, ...)
// largest first (ties: the lower row first, a total order). A group is
// padded to the most entries any of its chunk's lanes has with its code, so
// rows whose counts agree code by code share chunks: on v0 at l = 0.5 this
// pads 232,954 entries to 244,888 where the sliced copy's order (by total
// length, windows of 256) padded them to 281,152. As in slice_layout, the
// order changes no output: each row is its own row's sum.
template <typename Nnz, typename Code>
void grouped_layout(int64_t m, Nnz&& nnz, Code&& code, int32_t* order) {
  for (int64_t i = 0; i < m; ++i) order[i] = (int32_t)i;
  const int64_t padded = slice_chunk_count(m) * kAlignSliceLanes;
  for (int64_t i = m; i < padded; ++i) order[i] = -1;
  // Counted again per comparison (about 20 entries a row): init runs once and
  // allocates nothing outside its arena.
  auto counts = [&](int32_t row, int32_t* out) {
    for (int64_t v = 0; v < kAlignGroupCodesMax; ++v) out[v] = 0;
    for (int32_t k = 0; k < nnz(row); ++k) ++out[code(row, k)];
  };
  for (int64_t w = 0; w < m; w += kGroupWindow) {
    std::sort(order + w, order + std::min(m, w + kGroupWindow), [&](int32_t l, int32_t r) {
      int32_t cl[kAlignGroupCodesMax];
      int32_t cr[kAlignGroupCodesMax];
      counts(l, cl);
      counts(r, cr);
      for (int64_t v = 0; v < kAlignGroupCodesMax; ++v) {
        if (cl[v] != cr[v]) return cl[v] > cr[v];
      }
      return l < r;
    });
  }
}

int64_t constant_bytes(const AlignPlan& plan, int64_t dataset_count) {
  int64_t bytes = 0;
  bytes += align_up(dataset_count * kTransitionWidth * (int64_t)sizeof(float), kArenaAlignment);
  bytes += align_up((plan.grid.cell_count() + 1) * (int64_t)sizeof(int32_t), kArenaAlignment);
  bytes += align_up(dataset_count * (int64_t)sizeof(int32_t), kArenaAlignment);
  bytes += align_up((dataset_count + 1) * (int64_t)sizeof(int64_t), kArenaAlignment);
  bytes += align_up(plan.dataset_nnz * (int64_t)sizeof(int32_t), kArenaAlignment);
  bytes += align_up(plan.dataset_nnz * (int64_t)sizeof(float), kArenaAlignment);
  // The compact copy.
  bytes += align_up((dataset_count + 1) * (int64_t)sizeof(int32_t), kArenaAlignment);
  bytes += align_up((plan.kyy_segment_count + 1) * (int64_t)sizeof(int64_t), kArenaAlignment);
  bytes += align_up(plan.kyy_segment_count * (int64_t)sizeof(int32_t), kArenaAlignment);
  bytes += align_up(plan.dataset_nnz * (int64_t)sizeof(uint32_t), kArenaAlignment);
  bytes += align_up((plan.kyy_palette_size + 1) * (int64_t)sizeof(double), kArenaAlignment);
  // The sliced copy.
  const int64_t chunks = (dataset_count + kAlignSliceLanes - 1) / kAlignSliceLanes;
  bytes += align_up((chunks + 1) * (int64_t)sizeof(int64_t), kArenaAlignment);
  bytes += align_up(chunks * (int64_t)sizeof(int32_t), kArenaAlignment);
  bytes += align_up(chunks * kAlignSliceLanes * (int64_t)sizeof(int32_t), kArenaAlignment);
  bytes += align_up(std::max<int64_t>(plan.kyy_chunk_entries, 1) * (int64_t)sizeof(uint32_t), kArenaAlignment);
  bytes += align_up(sliced_value_count(plan) * (int64_t)sizeof(float), kArenaAlignment);
  // The grouped copy.
  bytes += align_up((chunks + 1) * (int64_t)sizeof(int32_t), kArenaAlignment);
  bytes += align_up((plan.kyy_group_count + 1) * (int64_t)sizeof(int64_t), kArenaAlignment);
  bytes += align_up(std::max<int64_t>(plan.kyy_group_count, 1) * (int64_t)sizeof(int64_t), kArenaAlignment);
  bytes += align_up(std::max<int64_t>(plan.kyy_group_count, 1) * (int64_t)sizeof(double), kArenaAlignment);
  bytes += align_up(std::max<int64_t>(plan.kyy_group_entries, 1) * (int64_t)sizeof(uint16_t), kArenaAlignment);
  // The row multiplicities as doubles over all of Y (D77).
  if (plan.weighted) bytes += align_up(plan.sizes.y_capacity * (int64_t)sizeof(double), kArenaAlignment);
  return bytes;
}

// Segments of one row whose columns are sorted ascending: a new segment starts
// when a column is 2^16 or more past the current segment's base.
template <typename Visit>
int64_t for_each_segment(const int32_t* columns, int64_t count, Visit&& visit) {
  int64_t segments = 0;
  int64_t begin = 0;
  for (int64_t e = 0; e <= count; ++e) {
    if (e == count || (int64_t)columns[e] - columns[begin] >= kSegmentSpan) {
      if (e > begin) {
        visit(begin, e, columns[begin]);
        ++segments;
      }
      begin = e;
    }
  }
  return segments;
}

// Ring grid cell of a row (the Y grid: the 3 x 3 property holds for it too).
int64_t grid_cell(const AlignGrid& grid, const float* row) {
  return (int64_t)grid.cell_y(row[1]) * grid.width + grid.cell_x(row[0]);
}

const float* y_row(const Aligner& a, int64_t index) {
  return index < a.dataset_count ? a.dataset_rows + index * kTransitionWidth
                                 : a.state.ood_rows + (index - a.dataset_count) * kTransitionWidth;
}

// Ring slot of the i-th oldest row.
int64_t ring_slot(const Aligner& a, int64_t i) { return (a.state.ring_head[0] + i) % a.plan.sizes.ring_capacity; }

// ---- the ring's groups (D83) ---------------------------------------------------
// Ring rows with the same bits of (row, weight) make the same term
// 2 quantise(w_x w_j k(x, x_j)) in p_pi^T K_XX p_pi's update, so the update
// visits each group once and adds count x term: the same int64 sum as one
// term per ring row. A group is found by a hash of those bits (computed
// from the values, never from addresses) and lives in its row's grid cell.

uint64_t ring_group_hash(const float* row, double weight) {
  uint64_t h = 0x9e3779b97f4a7c15ull;
  auto mix = [&](uint64_t word) {
    h = (h ^ word) * 0xbf58476d1ce4e5b9ull;
    h ^= h >> 31;
  };
  for (int d = 0; d < kTransitionWidth; ++d) {
    uint32_t bits;
    std::memcpy(&bits, row + d, sizeof(bits));
    mix(bits);
  }
  uint64_t weight_bits;
  std::memcpy(&weight_bits, &weight, sizeof(weight_bits));
  mix(weight_bits);
  return h;
}

bool ring_group_matches(const Aligner& a, int32_t g, const float* row, double weight) {
  return std::memcmp(a.ring_group_rows + (int64_t)g * kTransitionWidth, row, sizeof(float) * kTransitionWidth) == 0 &&
         std::memcmp(a.ring_group_weight + g, &weight, sizeof(double)) == 0;
}

int64_t ring_group_bucket_of(const Aligner& a, const float* row, double weight) {
  return (int64_t)(ring_group_hash(row, weight) & (uint64_t)(a.ring_group_bucket_count - 1));
}

// Adds the row in `slot` (already written to the ring) to its group.
void ring_group_add(Aligner& a, int64_t slot) {
  const float* row = a.state.ring_rows + slot * kTransitionWidth;
  const double weight = a.state.ring_weights[slot];
  const int64_t bucket = ring_group_bucket_of(a, row, weight);
  int32_t g = a.ring_group_bucket[bucket];
  while (g >= 0 && !ring_group_matches(a, g, row, weight)) g = a.ring_group_hash_next[g];
  if (g < 0) {
    g = a.ring_group_free;
    MAORL_ASSERT(g >= 0);  // at most one group per occupied slot
    a.ring_group_free = a.ring_group_hash_next[g];
    std::memcpy(a.ring_group_rows + (int64_t)g * kTransitionWidth, row, sizeof(float) * kTransitionWidth);
    a.ring_group_weight[g] = weight;
    a.ring_group_count[g] = 0;
    a.ring_group_hash_next[g] = a.ring_group_bucket[bucket];
    a.ring_group_bucket[bucket] = g;
    const int64_t cell = grid_cell(a.plan.grid, row);
    a.ring_group_cell_prev[g] = -1;
    a.ring_group_cell_next[g] = a.ring_group_cell_head[cell];
    if (a.ring_group_cell_head[cell] >= 0) a.ring_group_cell_prev[a.ring_group_cell_head[cell]] = g;
    a.ring_group_cell_head[cell] = g;
  }
  ++a.ring_group_count[g];
  a.ring_group_of_slot[slot] = g;
}

// Takes the row in `slot` (still in the ring) out of its group.
void ring_group_remove(Aligner& a, int64_t slot) {
  const int32_t g = a.ring_group_of_slot[slot];
  MAORL_ASSERT(g >= 0 && a.ring_group_count[g] > 0);
  if (--a.ring_group_count[g] > 0) return;
  const float* row = a.ring_group_rows + (int64_t)g * kTransitionWidth;
  const int64_t cell = grid_cell(a.plan.grid, row);
  const int32_t prev = a.ring_group_cell_prev[g], next = a.ring_group_cell_next[g];
  if (prev >= 0) {
    a.ring_group_cell_next[prev] = next;
  } else {
    a.ring_group_cell_head[cell] = next;
  }
  if (next >= 0) a.ring_group_cell_prev[next] = prev;
  int32_t* link = &a.ring_group_bucket[ring_group_bucket_of(a, row, a.ring_group_weight[g])];
  while (*link != g) link = &a.ring_group_hash_next[*link];
  *link = a.ring_group_hash_next[g];
  a.ring_group_hash_next[g] = a.ring_group_free;
  a.ring_group_free = g;
}

// The groups of the current ring, from nothing (init and restore).
void ring_groups_rebuild(Aligner& a) {
  const AlignSizes& sizes = a.plan.sizes;
  for (int64_t c = 0; c < sizes.grid_cell_count; ++c) a.ring_group_cell_head[c] = -1;
  for (int64_t b = 0; b < a.ring_group_bucket_count; ++b) a.ring_group_bucket[b] = -1;
  for (int64_t g = 0; g < sizes.ring_capacity; ++g) {
    a.ring_group_hash_next[g] = g + 1 < sizes.ring_capacity ? (int32_t)(g + 1) : -1;
    a.ring_group_of_slot[g] = -1;
  }
  a.ring_group_free = sizes.ring_capacity > 0 ? 0 : -1;
  if (!a.config.track_rollout_self_term) return;
  for (int64_t i = 0; i < a.state.ring_size[0]; ++i) ring_group_add(a, ring_slot(a, i));
}

void push_extension(Aligner& a, int32_t row, int32_t column, float value) {
  AlignState& s = a.state;
  const int64_t entry = s.extension_count[0]++;
  MAORL_ASSERT(entry < a.plan.sizes.extension_capacity);
  s.extension_columns[entry] = column;
  s.extension_values[entry] = value;
  s.extension_next[entry] = s.extension_head[row];
  s.extension_head[row] = (int32_t)entry;
  // The Gershgorin bound of the pgd / solve step grows with the new entry.
  // With counts (D77) an entry stands for c_column copies of the column.
  const double copies = a.row_weight != nullptr ? a.row_weight[column] : 1.0;  // x * 1.0 == x
  s.kyy_row_abs_sum[row] += std::fabs((double)value) * copies;
  s.kyy_row_abs_sum_max[0] = std::max(s.kyy_row_abs_sum_max[0], s.kyy_row_abs_sum[row]);
}

}  // namespace

int32_t AlignGrid::cell_x(float value) const {
  const double c = std::floor(((double)value - origin[0]) / cell_size);
  return (int32_t)std::clamp(c, 0.0, (double)(width - 1));
}

int32_t AlignGrid::cell_y(float value) const {
  const double c = std::floor(((double)value - origin[1]) / cell_size);
  return (int32_t)std::clamp(c, 0.0, (double)(height - 1));
}

// ---- planning and init -------------------------------------------------------

double aligner_rollout_weight_max(const AlignConfig& config) { return std::max(1.0, config.reward_boost); }

double aligner_rollout_weight(const AlignConfig& config, double reward) {
  return reward > 0.0 ? config.reward_boost : 1.0;  // §4.3.7
}

// Row multiplicities (D77): each at least 1; the Condat projection has no
// weighted form, so it is refused when some count is above 1.
static Status check_row_counts(const AlignConfig& config) {
  if (config.row_counts == nullptr) return Status::ok();
  bool weighted = false;
  for (int64_t i = 0; i < config.dataset_rows; ++i) {
    if (config.row_counts[i] < 1) {
      return Status::error("align: row count %lld is %d; every dataset row stands for at least one copy", (long long)i,
                           config.row_counts[i]);
    }
    weighted = weighted || config.row_counts[i] > 1;
  }
  if (weighted && config.projection == SimplexProjection::kCondat) {
    return Status::error(
        "align: the condat projection has no weighted form for a dataset with repeated rows; use michelot (the "
        "default) or sort");
  }
  return Status::ok();
}

// The configuration and the dataset rows, checked before anything is sized.
static Status check_align_config(const AlignConfig& config, const float* dataset_rows) {
  const int64_t m = config.dataset_rows;
  if (m <= 0) return Status::error("align: the dataset has %lld rows; the aligner needs at least one", (long long)m);
  if (m + config.ood_capacity > INT32_MAX / 2) {
    return Status::error("align: %lld dataset rows plus ood_capacity %lld exceed the 32-bit column index range",
                         (long long)m, (long long)config.ood_capacity);
  }
  if (config.ood_capacity < 0) return Status::error("align: ood_capacity must be >= 0, got %lld", (long long)config.ood_capacity);
  if (config.ring_capacity <= 0) {
    return Status::error("align: ring_capacity (N) must be positive, got %lld", (long long)config.ring_capacity);
  }
  if (!(config.lengthscale > 0.0) || !std::isfinite(config.lengthscale)) {
    return Status::error("align: lengthscale must be a positive number, got %g", config.lengthscale);
  }
  if (!(config.truncation >= 0.0 && config.truncation < 1.0)) {
    return Status::error("align: truncation must be in [0, 1), got %g", config.truncation);
  }
  if (config.iterations < 1) return Status::error("align: iterations must be >= 1, got %d", config.iterations);
  if (!(config.priority_floor >= 0.0 && config.priority_floor < 1.0)) {
    return Status::error("align: priority_floor must be in [0, 1), got %g", config.priority_floor);
  }
  if (config.solve_iterations_max < 1) {
    return Status::error("align: solve_iterations_max must be >= 1, got %d", config.solve_iterations_max);
  }
  if (!(config.gamma_dup > 0.0 && config.gamma_dup < 1.0)) {
    return Status::error("align: gamma_dup must be in (0, 1), got %g", config.gamma_dup);
  }
  if (!(config.reward_boost > 0.0)) return Status::error("align: reward_boost must be positive, got %g", config.reward_boost);
  if (config.capacity_sum < 0.0) return Status::error("align: capacity_sum must be >= 0, got %g", config.capacity_sum);
  if ((double)config.ring_capacity * aligner_rollout_weight_max(config) > kWeightBudget) {
    return Status::error(
        "align: ring_capacity %lld times the largest rollout weight %g exceeds %g, the range of the exact "
        "accumulators of b and p_pi^T K_XX p_pi; lower reward_boost or ring_capacity",
        (long long)config.ring_capacity, aligner_rollout_weight_max(config), kWeightBudget);
  }
  for (int64_t i = 0; i < m; ++i) {
    if (!row_is_finite(dataset_rows + i * kTransitionWidth)) {
      return Status::error("align: dataset row %lld has a non-finite value", (long long)i);
    }
  }
  return check_row_counts(config);
}

// The grouped copy's groups and entries (D75), from the rows' entries and
// the sliced layout's row order; false (and nothing counted) when its
// groups are too short to pay.
static bool count_grouped_layout(int64_t m, const std::set<float>& palette, const std::vector<KernelEntry>& entries,
                                 const std::vector<int64_t>& entry_start, const std::vector<int32_t>& row_nnz,
                                 AlignPlan* plan) {
  const std::vector<float> values(palette.begin(), palette.end());  // ascending: codes are ranks
  std::vector<uint8_t> codes(entries.size());
  for (size_t e = 0; e < entries.size(); ++e) {
    codes[e] = (uint8_t)(std::lower_bound(values.begin(), values.end(), entries[e].value) - values.begin());
  }
  std::vector<int32_t> order((size_t)(slice_chunk_count(m) * kAlignSliceLanes));
  grouped_layout(
      m, [&](int32_t i) { return row_nnz[(size_t)i]; },
      [&](int32_t i, int32_t k) { return (int32_t)codes[(size_t)(entry_start[(size_t)i] + k)]; }, order.data());
  for (int64_t c = 0; c < slice_chunk_count(m); ++c) {
    int32_t base = 0;
    grouped_chunk(
        order.data() + c * kAlignSliceLanes, [&](int32_t i) { return row_nnz[(size_t)i]; },
        [&](int32_t i, int32_t k) { return entries[(size_t)(entry_start[(size_t)i] + k)].column; },
        [&](int32_t i, int32_t k) { return (int32_t)codes[(size_t)(entry_start[(size_t)i] + k)]; }, &base,
        [&](int32_t, int32_t len, int32_t) {
          ++plan->kyy_group_count;
          plan->kyy_group_entries += kAlignSliceLanes * len;
        });
  }
  // Short groups cost more per entry than they save (D75): grouped only
  // with at least kAlignGroupStepsMin steps per group on average.
  if (plan->kyy_group_entries < kAlignGroupStepsMin * kAlignSliceLanes * plan->kyy_group_count) {
    plan->kyy_group_count = 0;
    plan->kyy_group_entries = 0;
    return false;
  }
  return true;
}

// Counts the dataset block of K_YY through the grid: its entries, its
// longest row, its column segments and its distinct values (the palette,
// while it fits). Heap temporaries: plan runs once, before the arena exists.
static void count_dataset_kernel(const AlignConfig& config, const float* dataset_rows, AlignPlan* plan) {
  const int64_t m = config.dataset_rows;
  const RbfKernel kernel = RbfKernel::make(config.lengthscale, config.truncation);
  plan->grid = make_grid(dataset_rows, m, kernel.cutoff_radius());
  std::vector<int32_t> cell_start((size_t)plan->grid.cell_count() + 1);
  std::vector<int32_t> cell_rows((size_t)m);
  fill_cells(plan->grid, dataset_rows, m, cell_start.data(), cell_rows.data());
  int64_t nnz_total = 0;
  int32_t nnz_max = 0;
  int64_t segments = 0;
  std::set<float> palette;  // distinct values, until there are too many
  bool palette_fits = true;
  std::vector<int32_t> row_columns;
  // Per row for the sliced copy's layout: entries, smallest and largest column.
  std::vector<int32_t> row_nnz((size_t)m), row_lo((size_t)m), row_hi((size_t)m);
  // Every entry (row order, ascending column within a row), for the grouped
  // layout once the palette is known.
  std::vector<int64_t> entry_start((size_t)m + 1, 0);
  std::vector<KernelEntry> entries;
  std::vector<KernelEntry> row_entries;
  for (int64_t i = 0; i < m; ++i) {
    row_columns.clear();
    row_entries.clear();
    for_each_dataset_neighbour(plan->grid, kernel, cell_start.data(), cell_rows.data(), dataset_rows,
                               dataset_rows + i * kTransitionWidth, [&](int32_t column, double k) {
                                 row_columns.push_back(column);
                                 row_entries.push_back(KernelEntry{column, (float)k});
                                 if (palette_fits) {
                                   palette.insert((float)k);
                                   palette_fits = (int64_t)palette.size() <= kPaletteCapacity;
                                 }
                               });
    const int32_t nnz = (int32_t)row_columns.size();
    std::sort(row_columns.begin(), row_columns.end());
    std::sort(row_entries.begin(), row_entries.end(),
              [](const KernelEntry& l, const KernelEntry& r) { return l.column < r.column; });
    entries.insert(entries.end(), row_entries.begin(), row_entries.end());
    entry_start[(size_t)i + 1] = (int64_t)entries.size();
    segments += for_each_segment(row_columns.data(), nnz, [](int64_t, int64_t, int32_t) {});
    nnz_total += nnz;
    nnz_max = std::max(nnz_max, nnz);
    row_nnz[(size_t)i] = nnz;
    row_lo[(size_t)i] = nnz > 0 ? row_columns.front() : 0;
    row_hi[(size_t)i] = nnz > 0 ? row_columns.back() : 0;
  }
  std::vector<int32_t> order((size_t)(slice_chunk_count(m) * kAlignSliceLanes));
  int64_t chunk_entries = 0;
  bool grouped = palette_fits && (int64_t)palette.size() <= kAlignGroupCodesMax;
  slice_layout(
      m, [&](int32_t i) { return row_nnz[(size_t)i]; }, [&](int32_t i) { return row_lo[(size_t)i]; },
      [&](int32_t i) { return row_hi[(size_t)i]; }, order.data(), [&](int64_t, int64_t len, bool fits, int32_t) {
        if (fits) chunk_entries += kAlignSliceLanes * len;
      });
  if (grouped) grouped = count_grouped_layout(m, palette, entries, entry_start, row_nnz, plan);
  plan->kyy_grouped = grouped;
  plan->kyy_chunk_entries = grouped ? 0 : chunk_entries;
  plan->dataset_nnz = nnz_total;
  plan->kyy_segment_count = segments;
  plan->kyy_palette_size = palette_fits ? (int64_t)palette.size() : 0;
  plan->max_dataset_row_nnz = nnz_max;
}

// The array lengths and byte counts that follow from the counts.
static void size_align_arrays(const AlignConfig& config, AlignPlan* plan) {
  const int64_t m = config.dataset_rows;
  const int32_t nnz_max = plan->max_dataset_row_nnz;
  const int64_t y_capacity = m + config.ood_capacity;
  if (config.max_row_nnz > 0) {
    plan->max_row_nnz = (int32_t)std::min<int64_t>(config.max_row_nnz, y_capacity);
  } else {
    // Rollout rows of the true MDP are dataset rows, whose rows hold at most
    // nnz_max entries; a quarter more leaves room for off-lattice rows of a
    // learned model and for OOD neighbours. Beyond it the largest are kept.
    plan->max_row_nnz = (int32_t)std::min<int64_t>(y_capacity, (int64_t)nnz_max + nnz_max / 4 + 8);
  }
  AlignSizes& sizes = plan->sizes;
  sizes.y_capacity = y_capacity;
  sizes.ring_capacity = config.ring_capacity;
  sizes.ood_capacity = config.ood_capacity;
  sizes.extension_capacity = config.ood_capacity * (2 * (int64_t)plan->max_row_nnz + 1);
  sizes.grid_cell_count = plan->grid.cell_count();
  plan->state_bytes = AlignState::plan_bytes(sizes);
  plan->constant_bytes = constant_bytes(*plan, m);
  plan->workspace_bytes = workspace_bytes(sizes, plan->max_row_nnz, plan->weighted);
  plan->total_bytes = plan->state_bytes + plan->constant_bytes + plan->workspace_bytes;
}

Status aligner_plan(const AlignConfig& config, const float* dataset_rows, AlignPlan* plan) {
  *plan = AlignPlan{};
  MAORL_TRY(check_align_config(config, dataset_rows));
  plan->copies = config.dataset_rows;
  if (config.row_counts != nullptr) {
    plan->copies = 0;
    for (int64_t i = 0; i < config.dataset_rows; ++i) plan->copies += config.row_counts[i];
    plan->weighted = plan->copies > config.dataset_rows;  // all 1: the plain aligner, bit for bit
  }
  count_dataset_kernel(config, dataset_rows, plan);
  size_align_arrays(config, plan);
  return Status::ok();
}

// The dataset block of K_YY as CSR rows, from the grid (init, after the
// constants are carved).
static Status build_dataset_kernel(Aligner& a, const AlignPlan& plan) {
  const int64_t m = a.dataset_count;
  // The dataset block of K_YY, one CSR row per dataset row (§4.3.6: cached).
  // Columns ascending within a row; the order does not change any sum (each
  // product entry gets at most one term per row j, in support order).
  int64_t entry = 0;
  for (int64_t i = 0; i < m; ++i) {
    a.kyy_row_start[i] = entry;
    int64_t count = 0;
    KernelEntry* row_entries = a.candidates;
    for_each_dataset_neighbour(plan.grid, a.kernel, a.cell_start, a.cell_rows, a.dataset_rows,
                               a.dataset_rows + i * kTransitionWidth, [&](int32_t column, double k) {
                                 row_entries[count++] = KernelEntry{column, (float)k};
                               });
    if (entry + count > plan.dataset_nnz) break;
    std::sort(row_entries, row_entries + count,
              [](const KernelEntry& l, const KernelEntry& r) { return l.column < r.column; });
    for (int64_t e = 0; e < count; ++e) {
      a.kyy_columns[entry + e] = row_entries[e].column;
      a.kyy_values[entry + e] = row_entries[e].value;
    }
    entry += count;
  }
  a.kyy_row_start[m] = entry;
  if (entry != plan.dataset_nnz) {
    return Status::error("align: the dataset passed to init differs from the planned one (%lld vs %lld K_YY entries)",
                         (long long)entry, (long long)plan.dataset_nnz);
  }
  return Status::ok();
}

// The compact copy of the CSR rows that the product streams (docs/alignment.md, "Speed").
static Status build_compact_kernel(Aligner& a, const AlignPlan& plan) {
  const int64_t m = a.dataset_count;
  const int64_t entry = a.kyy_row_start[m];
  // The compact copy: the palette (sorted distinct values), then per row its
  // segments and packed entries.
  int64_t palette_size = 0;
  if (plan.kyy_palette_size > 0) {
    for (int64_t e = 0; e < entry; ++e) {
      const double value = (double)a.kyy_values[e];
      const int64_t at = std::lower_bound(a.kyy_palette, a.kyy_palette + palette_size, value) - a.kyy_palette;
      if (at < palette_size && a.kyy_palette[at] == value) continue;
      if (palette_size == plan.kyy_palette_size) {
        return Status::error("align: the dataset passed to init has more distinct kernel values than planned (%lld)",
                             (long long)plan.kyy_palette_size);
      }
      std::memmove(a.kyy_palette + at + 1, a.kyy_palette + at, sizeof(double) * (size_t)(palette_size - at));
      a.kyy_palette[at] = value;
      ++palette_size;
    }
  }
  int64_t segment = 0;
  for (int64_t i = 0; i < m; ++i) {
    a.kyy_row_segment[i] = (int32_t)segment;
    const int64_t row_begin = a.kyy_row_start[i];
    const int64_t row_count = a.kyy_row_start[i + 1] - row_begin;
    const int64_t found = for_each_segment(a.kyy_columns + row_begin, row_count, [&](int64_t begin, int64_t end, int32_t base) {
      if (segment >= plan.kyy_segment_count) return;
      a.kyy_segment_start[segment] = row_begin + begin;
      a.kyy_segment_base[segment] = base;
      ++segment;
      for (int64_t e = row_begin + begin; e < row_begin + end; ++e) {
        uint32_t code = 0;
        if (palette_size > 0) {
          code = (uint32_t)(std::lower_bound(a.kyy_palette, a.kyy_palette + palette_size, (double)a.kyy_values[e]) -
                            a.kyy_palette);
        }
        a.kyy_packed[e] = (uint32_t)(a.kyy_columns[e] - base) | code << 16;
      }
    });
    (void)found;
  }
  if (segment != plan.kyy_segment_count) {
    return Status::error("align: the dataset passed to init differs from the planned one (%lld vs %lld K_YY segments)",
                         (long long)segment, (long long)plan.kyy_segment_count);
  }
  a.kyy_row_segment[m] = (int32_t)segment;
  a.kyy_segment_start[segment] = entry;

  return Status::ok();
}

// The sliced copy of the CSR rows (after the compact copy: it reuses its
// palette codes), for the gather-form product. The padding's code names the
// 0.0 after the palette.
static Status build_grouped_kernel(Aligner& a, const AlignPlan& plan) {
  const int64_t m = a.dataset_count;
  const int64_t* row_start = a.kyy_row_start;
  const int32_t* columns = a.kyy_columns;
  auto nnz = [&](int32_t i) { return (int32_t)(row_start[i + 1] - row_start[i]); };
  auto column = [&](int32_t i, int32_t k) { return columns[row_start[i] + k]; };
  auto code = [&](int32_t i, int32_t k) { return (int32_t)(a.kyy_packed[row_start[i] + k] >> 16); };
  // The chunks' rows: the grouped order (the plan counted with the same).
  grouped_layout(m, nnz, code, a.kyy_chunk_rows);
  const int64_t chunks = slice_chunk_count(m);
  for (int64_t c = 0; c <= chunks; ++c) a.kyy_chunk_start[c] = 0;
  int64_t group = 0;
  int64_t entry = 0;
  bool overflow = false;
  for (int64_t c = 0; c < chunks; ++c) {
    a.kyy_chunk_group[c] = (int32_t)group;
    const int32_t* rows = a.kyy_chunk_rows + c * kAlignSliceLanes;
    int32_t base = 0;
    const bool fits = grouped_chunk(rows, nnz, column, code, &base, [&](int32_t value, int32_t len, int32_t full) {
      if (group >= plan.kyy_group_count || entry + kAlignSliceLanes * len > plan.kyy_group_entries) {
        overflow = true;
        return;
      }
      a.kyy_group_start[group] = entry;
      a.kyy_group_full[group] = entry + kAlignSliceLanes * full;
      a.kyy_group_value[group] = a.kyy_palette[value];
      for (int64_t lane = 0; lane < kAlignSliceLanes; ++lane) {
        const int32_t i = rows[lane];
        int64_t k = 0;
        for (int32_t e = 0; i >= 0 && e < nnz(i); ++e) {
          if (code(i, e) != value) continue;
          a.kyy_group_index[entry + k * kAlignSliceLanes + lane] = (uint16_t)(column(i, e) - base);
          ++k;
        }
        for (; k < len; ++k) a.kyy_group_index[entry + k * kAlignSliceLanes + lane] = kAlignGroupPad;
      }
      entry += kAlignSliceLanes * len;
      ++group;
    });
    a.kyy_chunk_base[c] = fits ? base : -1;
  }
  if (overflow || group != plan.kyy_group_count || entry != plan.kyy_group_entries) {
    return Status::error("align: the dataset passed to init differs from the planned one (grouped K_YY)");
  }
  a.kyy_chunk_group[chunks] = (int32_t)group;
  a.kyy_group_start[group] = entry;
  return Status::ok();
}

static Status build_sliced_kernel(Aligner& a, const AlignPlan& plan) {
  const int64_t m = a.dataset_count;
  const int64_t palette_size = plan.kyy_palette_size;
  a.kyy_palette[palette_size] = 0.0;
  if (plan.kyy_grouped) return build_grouped_kernel(a, plan);
  const uint32_t zero_code = (uint32_t)palette_size << 16;
  const int64_t chunks = slice_chunk_count(m);
  int64_t entry = 0;
  bool overflow = false;
  const int64_t* row_start = a.kyy_row_start;
  const int32_t* columns = a.kyy_columns;
  slice_layout(
      m, [&](int32_t i) { return (int32_t)(row_start[i + 1] - row_start[i]); },
      [&](int32_t i) { return columns[row_start[i]]; }, [&](int32_t i) { return columns[row_start[i + 1] - 1]; },
      a.kyy_chunk_rows, [&](int64_t c, int64_t len, bool fits, int32_t base) {
        a.kyy_chunk_start[c] = entry;
        a.kyy_chunk_base[c] = fits ? base : -1;
        if (!fits) return;
        if (entry + kAlignSliceLanes * len > plan.kyy_chunk_entries) {
          overflow = true;
          return;
        }
        for (int64_t lane = 0; lane < kAlignSliceLanes; ++lane) {
          const int32_t i = a.kyy_chunk_rows[c * kAlignSliceLanes + lane];
          const int64_t begin = i >= 0 ? row_start[i] : 0;
          const int64_t count = i >= 0 ? row_start[i + 1] - begin : 0;
          for (int64_t k = 0; k < len; ++k) {
            const int64_t at = entry + k * kAlignSliceLanes + lane;
            if (k < count) {
              const int64_t e = begin + k;
              const uint32_t offset = (uint32_t)(columns[e] - base);
              if (palette_size > 0) {
                a.kyy_chunk_packed[at] = offset | (a.kyy_packed[e] & 0xffff0000u);
              } else {
                a.kyy_chunk_packed[at] = offset;
                a.kyy_chunk_values[at] = a.kyy_values[e];
              }
            } else if (palette_size > 0) {
              a.kyy_chunk_packed[at] = zero_code;  // column base, value 0.0
            } else {
              a.kyy_chunk_packed[at] = 0;
              a.kyy_chunk_values[at] = 0.0f;
            }
          }
        }
        entry += kAlignSliceLanes * len;
      });
  if (overflow) return Status::error("align: the dataset passed to init differs from the planned one (sliced K_YY)");
  a.kyy_chunk_start[chunks] = entry;
  if (entry != plan.kyy_chunk_entries) {
    return Status::error("align: the dataset passed to init differs from the planned one (%lld vs %lld sliced K_YY entries)",
                         (long long)entry, (long long)plan.kyy_chunk_entries);
  }
  return Status::ok();
}

// The three copies of the dataset block of K_YY (CSR, compact, sliced), in
// the order constant_bytes counts them.
static Status allocate_kernel_copies(Aligner& a, const AlignPlan& plan, Arena& arena) {
  const int64_t m = a.dataset_count;
  MAORL_TRY(arena.allocate(m + 1, &a.kyy_row_start));
  MAORL_TRY(arena.allocate(plan.dataset_nnz, &a.kyy_columns));
  MAORL_TRY(arena.allocate(plan.dataset_nnz, &a.kyy_values));
  MAORL_TRY(arena.allocate(m + 1, &a.kyy_row_segment));
  MAORL_TRY(arena.allocate(plan.kyy_segment_count + 1, &a.kyy_segment_start));
  MAORL_TRY(arena.allocate(plan.kyy_segment_count, &a.kyy_segment_base));
  MAORL_TRY(arena.allocate(plan.dataset_nnz, &a.kyy_packed));
  MAORL_TRY(arena.allocate(plan.kyy_palette_size + 1, &a.kyy_palette));
  const int64_t chunks = (m + kAlignSliceLanes - 1) / kAlignSliceLanes;
  MAORL_TRY(arena.allocate(chunks + 1, &a.kyy_chunk_start));
  MAORL_TRY(arena.allocate(chunks, &a.kyy_chunk_base));
  MAORL_TRY(arena.allocate(chunks * kAlignSliceLanes, &a.kyy_chunk_rows));
  MAORL_TRY(arena.allocate(std::max<int64_t>(plan.kyy_chunk_entries, 1), &a.kyy_chunk_packed));
  MAORL_TRY(arena.allocate(sliced_value_count(plan), &a.kyy_chunk_values));
  MAORL_TRY(arena.allocate(chunks + 1, &a.kyy_chunk_group));
  MAORL_TRY(arena.allocate(plan.kyy_group_count + 1, &a.kyy_group_start));
  MAORL_TRY(arena.allocate(std::max<int64_t>(plan.kyy_group_count, 1), &a.kyy_group_full));
  MAORL_TRY(arena.allocate(std::max<int64_t>(plan.kyy_group_count, 1), &a.kyy_group_value));
  MAORL_TRY(arena.allocate(std::max<int64_t>(plan.kyy_group_entries, 1), &a.kyy_group_index));
  return Status::ok();
}

// The multiplicities (D77) as doubles (exact for any int32 count) and the
// weighted workspace, only when some count is above 1.
static Status allocate_row_weights(Aligner& a, const AlignConfig& config, const AlignPlan& plan, Arena& arena) {
  a.config.row_counts = nullptr;  // not kept: the caller's array need not outlive init
  if (!plan.weighted) return Status::ok();
  if (config.row_counts == nullptr) return Status::error("align: the plan has row counts but init was given none");
  const int64_t y = plan.sizes.y_capacity;
  MAORL_TRY(arena.allocate(y, &a.row_weight));
  MAORL_TRY(arena.allocate(y, &a.weighted_vector));
  MAORL_TRY(arena.allocate(simplex_weighted_scratch_count(y), &a.weighted_scratch));
  int64_t copies = 0;
  for (int64_t i = 0; i < a.dataset_count; ++i) {
    a.row_weight[i] = (double)config.row_counts[i];
    copies += config.row_counts[i];
  }
  for (int64_t i = a.dataset_count; i < y; ++i) a.row_weight[i] = 1.0;  // OOD rows are single
  if (copies != plan.copies) return Status::error("align: the row counts passed to init differ from the planned ones");
  return Status::ok();
}

// The ring's groups (D83), sized as workspace_bytes counts them.
static Status allocate_ring_groups(Aligner& a, const AlignSizes& sizes, Arena& arena) {
  MAORL_TRY(arena.allocate(sizes.ring_capacity, &a.ring_group_of_slot));
  MAORL_TRY(arena.allocate(sizes.ring_capacity, &a.ring_group_count));
  MAORL_TRY(arena.allocate(sizes.ring_capacity, &a.ring_group_cell_next));
  MAORL_TRY(arena.allocate(sizes.ring_capacity, &a.ring_group_cell_prev));
  MAORL_TRY(arena.allocate(sizes.ring_capacity, &a.ring_group_hash_next));
  MAORL_TRY(arena.allocate(sizes.ring_capacity * kTransitionWidth, &a.ring_group_rows));
  MAORL_TRY(arena.allocate(sizes.ring_capacity, &a.ring_group_weight));
  MAORL_TRY(arena.allocate(sizes.grid_cell_count, &a.ring_group_cell_head));
  a.ring_group_bucket_count = ring_group_buckets(sizes.ring_capacity);
  MAORL_TRY(arena.allocate(a.ring_group_bucket_count, &a.ring_group_bucket));
  return Status::ok();
}

Status aligner_init(const AlignConfig& config, const AlignPlan& plan, const float* dataset_rows, Arena& arena,
                    Aligner* aligner) {
  Aligner& a = *aligner;
  a = Aligner{};
  a.config = config;
  a.plan = plan;
  a.kernel = RbfKernel::make(config.lengthscale, config.truncation);
  a.dataset_count = config.dataset_rows;
  const int64_t m = a.dataset_count;
  const AlignSizes& sizes = plan.sizes;
  if (arena.budget_bytes() - arena.used_bytes() < plan.total_bytes) {
    return Status::error("align: arena '%s' has %lld bytes free but the aligner plan needs %lld", arena.name(),
                         (long long)(arena.budget_bytes() - arena.used_bytes()), (long long)plan.total_bytes);
  }
  MAORL_TRY(a.state.allocate(arena, sizes));
  // Constants.
  MAORL_TRY(arena.allocate(m * kTransitionWidth, &a.dataset_rows));
  std::memcpy(a.dataset_rows, dataset_rows, (size_t)(m * kTransitionWidth) * sizeof(float));
  MAORL_TRY(arena.allocate(plan.grid.cell_count() + 1, &a.cell_start));
  MAORL_TRY(arena.allocate(m, &a.cell_rows));
  fill_cells(plan.grid, a.dataset_rows, m, a.cell_start, a.cell_rows);
  MAORL_TRY(allocate_kernel_copies(a, plan, arena));
  // Workspace.
  MAORL_TRY(arena.allocate(sizes.y_capacity, &a.product));
  MAORL_TRY(arena.allocate(sizes.y_capacity, &a.gradient));
  MAORL_TRY(arena.allocate(sizes.y_capacity, &a.previous));
  MAORL_TRY(arena.allocate(sizes.y_capacity, &a.extrapolated));
  MAORL_TRY(arena.allocate(sizes.y_capacity, &a.extrapolated_rows));
  MAORL_TRY(arena.allocate(simplex_condat_scratch_count(sizes.y_capacity), &a.projection_scratch));
  MAORL_TRY(arena.allocate(sizes.y_capacity, &a.candidates));
  MAORL_TRY(arena.allocate(plan.max_row_nnz, &a.row_columns));
  MAORL_TRY(arena.allocate(plan.max_row_nnz, &a.row_values));
  MAORL_TRY(allocate_ring_groups(a, sizes, arena));
  MAORL_TRY(allocate_row_weights(a, config, plan, arena));

  MAORL_TRY(build_dataset_kernel(a, plan));
  MAORL_TRY(build_compact_kernel(a, plan));
  MAORL_TRY(build_sliced_kernel(a, plan));

  AlignState& s = a.state;
  for (int64_t c = 0; c < sizes.grid_cell_count; ++c) {
    s.ood_cell_head[c] = -1;
    s.ring_cell_head[c] = -1;
    s.ring_cell_tail[c] = -1;
  }
  for (int64_t i = 0; i < sizes.y_capacity; ++i) s.extension_head[i] = -1;
  s.adam_beta_powers[0] = 1.0;
  s.adam_beta_powers[1] = 1.0;
  for (int64_t i = 0; i < m; ++i) {
    double sum = 0.0;
    // Gershgorin over the uncollapsed K_YY (D77): column j stands for c_j copies.
    for (int64_t e = a.kyy_row_start[i]; e < a.kyy_row_start[i + 1]; ++e) {
      sum += std::fabs((double)a.kyy_values[e]) * aligner_row_weight(a, a.kyy_columns[e]);  // x * 1.0 == x
    }
    s.kyy_row_abs_sum[i] = sum;
    s.kyy_row_abs_sum_max[0] = std::max(s.kyy_row_abs_sum_max[0], sum);
  }
  // Uniform start: C / M each (the fixed p_0 of Figure 6.8), M counting copies (D77).
  const double uniform = aligner_capacity_sum(a) / (double)plan.copies;
  for (int64_t i = 0; i < m; ++i) {
    s.priorities[i] = uniform;
    s.support_rows[i] = (int32_t)i;
  }
  s.support_size[0] = m;
  aligner_build_sampling_table(a);
  ring_groups_rebuild(a);
  return Status::ok();
}

Status aligner_after_restore(Aligner& a) {
  const AlignState& s = a.state;
  const AlignSizes& sizes = a.plan.sizes;
  if (s.ring_size[0] < 0 || s.ring_size[0] > sizes.ring_capacity || s.ring_head[0] < 0 ||
      s.ring_head[0] >= sizes.ring_capacity) {
    return Status::error("align: restored ring head %lld / size %lld do not fit capacity %lld",
                         (long long)s.ring_head[0], (long long)s.ring_size[0], (long long)sizes.ring_capacity);
  }
  if (s.ood_count[0] < 0 || s.ood_count[0] > sizes.ood_capacity || s.extension_count[0] < 0 ||
      s.extension_count[0] > sizes.extension_capacity) {
    return Status::error("align: restored OOD count %lld or K_YY extension count %lld exceed their capacity",
                         (long long)s.ood_count[0], (long long)s.extension_count[0]);
  }
  const int64_t active = aligner_active_rows(a);
  if (s.support_size[0] < 1 || s.support_size[0] > active) {
    return Status::error("align: restored support size %lld is outside [1, %lld]", (long long)s.support_size[0],
                         (long long)active);
  }
  for (int64_t i = 0; i < s.support_size[0]; ++i) {
    if (s.support_rows[i] < 0 || s.support_rows[i] >= active) {
      return Status::error("align: restored support entry %lld names row %d outside Y", (long long)i, s.support_rows[i]);
    }
  }
  // Eviction recomputes a ring row's kernel row over the Y it saw.
  for (int64_t i = 0; i < s.ring_size[0]; ++i) {
    const int64_t slot = ring_slot(a, i);
    if (s.ring_ood_count[slot] < 0 || s.ring_ood_count[slot] > s.ood_count[0]) {
      return Status::error("align: restored ring slot %lld saw %d OOD rows but only %lld are stored", (long long)slot,
                           s.ring_ood_count[slot], (long long)s.ood_count[0]);
    }
    // A ring row picks its grid cell (and its group's) from its values.
    if (!row_is_finite(s.ring_rows + slot * kTransitionWidth)) {
      return Status::error("align: restored ring slot %lld holds a non-finite transition", (long long)slot);
    }
  }
  ring_groups_rebuild(a);
  return Status::ok();
}

// ---- rollout ring ---------------------------------------------------------------

namespace {

// K(x, Y') with Y' the dataset rows and the first ood_limit OOD rows: the Y a
// ring row saw when it was pushed (OOD rows are only ever appended), so the
// same call at eviction returns exactly the entries the push added.
int32_t kernel_row_over(Aligner& a, const float* row, int64_t ood_limit, int32_t* columns, float* values,
                        bool* truncated) {
  KernelEntry* candidates = a.candidates;
  int64_t count = 0;
  for_each_dataset_neighbour(a.plan.grid, a.kernel, a.cell_start, a.cell_rows, a.dataset_rows, row,
                             [&](int32_t column, double k) { candidates[count++] = KernelEntry{column, (float)k}; });
  // OOD rows appended by Algorithm 5, through the per-cell lists.
  const AlignState& s = a.state;
  const AlignGrid& grid = a.plan.grid;
  const CellRange range = neighbour_cells(grid, row);
  for (int32_t cy = range.y_lo; cy <= range.y_hi; ++cy) {
    for (int32_t cx = range.x_lo; cx <= range.x_hi; ++cx) {
      for (int32_t o = s.ood_cell_head[(int64_t)cy * grid.width + cx]; o >= 0; o = s.ood_cell_next[o]) {
        if (o >= ood_limit) continue;
        const double k = a.kernel.value(row, s.ood_rows + (int64_t)o * kTransitionWidth);
        if (k > 0.0) candidates[count++] = KernelEntry{(int32_t)(a.dataset_count + o), (float)k};
      }
    }
  }
  const int64_t bound = a.plan.max_row_nnz;
  *truncated = count > bound;
  if (count > bound) {
    // Keep the largest entries; the order is total (value, then column), so
    // the kept set does not depend on the selection algorithm.
    std::nth_element(candidates, candidates + bound, candidates + count, [](const KernelEntry& l, const KernelEntry& r) {
      return l.value != r.value ? l.value > r.value : l.column < r.column;
    });
    count = bound;
  }
  for (int64_t e = 0; e < count; ++e) {
    columns[e] = candidates[e].column;
    values[e] = candidates[e].value;
  }
  return (int32_t)count;
}

// Appends / removes a ring slot in its grid cell's FIFO list. The ring is
// FIFO, so the oldest slot of the ring is also the oldest of its cell.
void ring_cell_append(Aligner& a, int64_t slot) {
  AlignState& s = a.state;
  const int64_t cell = grid_cell(a.plan.grid, s.ring_rows + slot * kTransitionWidth);
  s.ring_cell_next[slot] = -1;
  if (s.ring_cell_tail[cell] >= 0) {
    s.ring_cell_next[s.ring_cell_tail[cell]] = (int32_t)slot;
  } else {
    s.ring_cell_head[cell] = (int32_t)slot;
  }
  s.ring_cell_tail[cell] = (int32_t)slot;
}

void ring_cell_remove_oldest(Aligner& a, int64_t slot) {
  AlignState& s = a.state;
  const int64_t cell = grid_cell(a.plan.grid, s.ring_rows + slot * kTransitionWidth);
  MAORL_ASSERT(s.ring_cell_head[cell] == slot);
  s.ring_cell_head[cell] = s.ring_cell_next[slot];
  if (s.ring_cell_head[cell] < 0) s.ring_cell_tail[cell] = -1;
}

}  // namespace

int32_t aligner_kernel_row(Aligner& a, const float row[kTransitionWidth], int32_t* columns, float* values,
                           bool* truncated) {
  return kernel_row_over(a, row, a.state.ood_count[0], columns, values, truncated);
}

void aligner_linear_term_update(Aligner& a, const int32_t* columns, const float* values, int32_t nnz, double weight,
                                int32_t sign) {
  int64_t* fixed = a.state.linear_term_fixed;
  double* term = a.state.linear_term;
  for (int32_t e = 0; e < nnz; ++e) {
    const int32_t column = columns[e];
    fixed[column] += sign * quantise(weight * (double)values[e], kLinearTermScale);
    term[column] = (double)fixed[column] * kLinearTermUnit;
  }
}

namespace {

// The term 2 quantise(w_x w_j k(x, x_j)) of one ring row, remembered for the
// last few (squared distance, weight) pairs seen: a policy that loops fills
// the ring with copies of a few rows, and then almost every pair repeats one
// of them. The term is a function of (d2, w_j) alone (k(x, x_j) is
// RbfKernel::value_from_distance_sq(d2)), so the memo changes no value, and
// it lives on the stack of one call, never in the state (issue 15).
struct SelfTermMemo {
  static constexpr int kEntries = 4;
  double distance_sq[kEntries];
  double ring_weight[kEntries];
  int64_t term[kEntries];
  int used = 0;
  int next = 0;

  int64_t lookup_or_compute(const RbfKernel& kernel, double weight, double d2, double ring_weight_j) {
    for (int e = 0; e < used; ++e) {
      if (distance_sq[e] == d2 && ring_weight[e] == ring_weight_j) return term[e];
    }
    const double k = kernel.value_from_distance_sq(d2);
    const int64_t value = k > 0.0 ? 2 * quantise(weight * ring_weight_j * k, kSelfTermScale) : 0;
    distance_sq[next] = d2;
    ring_weight[next] = ring_weight_j;
    term[next] = value;
    next = (next + 1) % kEntries;
    used = used < kEntries ? used + 1 : used;
    return value;
  }
};

}  // namespace

int64_t aligner_self_term_delta(const Aligner& a, const float row[kTransitionWidth], double weight, int64_t skip_slot) {
  const AlignState& s = a.state;
  int64_t delta = quantise(weight * weight, kSelfTermScale);  // k(x, x) = 1
  // Only ring rows in the 3 x 3 cells around x can have k > 0; the int64 sum
  // does not depend on the order, so this equals the scan of the whole ring.
  const AlignGrid& grid = a.plan.grid;
  const CellRange range = neighbour_cells(grid, row);
  SelfTermMemo memo;
  if (a.config.track_rollout_self_term) {
    // Per group of equal ring rows (D83): count x the term every member
    // adds, less the skipped slot's own copy.
    const int32_t skip_group = skip_slot >= 0 ? a.ring_group_of_slot[skip_slot] : -1;
    for (int32_t cy = range.y_lo; cy <= range.y_hi; ++cy) {
      for (int32_t cx = range.x_lo; cx <= range.x_hi; ++cx) {
        for (int32_t g = a.ring_group_cell_head[(int64_t)cy * grid.width + cx]; g >= 0; g = a.ring_group_cell_next[g]) {
          const int64_t count = a.ring_group_count[g] - (g == skip_group ? 1 : 0);
          if (count == 0) continue;
          const double d2 = RbfKernel::distance_sq(row, a.ring_group_rows + (int64_t)g * kTransitionWidth);
          if (d2 > a.kernel.cutoff_distance_sq) continue;
          delta += count * memo.lookup_or_compute(a.kernel, weight, d2, a.ring_group_weight[g]);
        }
      }
    }
    return delta;
  }
  // Without tracking the groups are not kept: one term per ring row.
  for (int32_t cy = range.y_lo; cy <= range.y_hi; ++cy) {
    for (int32_t cx = range.x_lo; cx <= range.x_hi; ++cx) {
      for (int32_t slot = s.ring_cell_head[(int64_t)cy * grid.width + cx]; slot >= 0; slot = s.ring_cell_next[slot]) {
        if (slot == skip_slot) continue;
        const double d2 = RbfKernel::distance_sq(row, s.ring_rows + (int64_t)slot * kTransitionWidth);
        if (d2 > a.kernel.cutoff_distance_sq) continue;  // k = 0: not worth a memo entry
        delta += memo.lookup_or_compute(a.kernel, weight, d2, s.ring_weights[slot]);
      }
    }
  }
  return delta;
}

void aligner_push_rollout(Aligner& a, const float row[kTransitionWidth], double weight) {
  MAORL_ASSERT(row_is_finite(row));
  MAORL_ASSERT(weight > 0.0 && weight <= aligner_rollout_weight_max(a.config));
  AlignState& s = a.state;
  const int64_t capacity = a.plan.sizes.ring_capacity;
  int32_t* columns = a.row_columns;
  float* values = a.row_values;
  bool truncated = false;
  if (s.ring_size[0] == capacity) {
    // The oldest row leaves X: subtract exactly what it added, its kernel row
    // recomputed over the Y it saw.
    const int64_t old = s.ring_head[0];
    const float* old_row = s.ring_rows + old * kTransitionWidth;
    MAORL_ALIGN_PHASE(a, kEvictRow, true);
    const int32_t old_nnz = kernel_row_over(a, old_row, s.ring_ood_count[old], columns, values, &truncated);
    MAORL_ASSERT(old_nnz == s.ring_row_nnz[old]);
    aligner_linear_term_update(a, columns, values, old_nnz, s.ring_weights[old], -1);
    MAORL_ALIGN_PHASE(a, kEvictRow, false);
    if (a.config.track_rollout_self_term) {
      MAORL_ALIGN_PHASE(a, kSelfTerm, true);
      s.rollout_self_term_fixed[0] -= aligner_self_term_delta(a, old_row, s.ring_weights[old], old);
      MAORL_ALIGN_PHASE(a, kSelfTerm, false);
    }
    ring_cell_remove_oldest(a, old);
    if (a.config.track_rollout_self_term) ring_group_remove(a, old);
    s.ring_head[0] = (old + 1) % capacity;
    --s.ring_size[0];
  }
  if (a.config.track_rollout_self_term) {
    MAORL_ALIGN_PHASE(a, kSelfTerm, true);
    s.rollout_self_term_fixed[0] += aligner_self_term_delta(a, row, weight, -1);
    MAORL_ALIGN_PHASE(a, kSelfTerm, false);
  }
  const int64_t slot = ring_slot(a, s.ring_size[0]);
  std::memcpy(s.ring_rows + slot * kTransitionWidth, row, sizeof(float) * kTransitionWidth);
  s.ring_weights[slot] = weight;
  s.ring_ood_count[slot] = (int32_t)s.ood_count[0];
  ring_cell_append(a, slot);
  if (a.config.track_rollout_self_term) ring_group_add(a, slot);
  MAORL_ALIGN_PHASE(a, kNewKernelRow, true);
  const int32_t nnz = kernel_row_over(a, row, s.ood_count[0], columns, values, &truncated);
  MAORL_ALIGN_PHASE(a, kNewKernelRow, false);
  s.ring_row_nnz[slot] = nnz;
  if (truncated) ++s.rows_truncated[0];
  MAORL_ALIGN_PHASE(a, kLinearTerm, true);
  aligner_linear_term_update(a, columns, values, nnz, weight, +1);
  MAORL_ALIGN_PHASE(a, kLinearTerm, false);
  ++s.ring_size[0];
  ++s.rollout_rows_seen[0];
}

// ---- Algorithm 5 -------------------------------------------------------------

Status aligner_add_ood(Aligner& a, const float row[kTransitionWidth], bool* inserted) {
  *inserted = false;
  if (!row_is_finite(row)) return Status::error("align: an OOD transition has a non-finite value");
  AlignState& s = a.state;
  // Algorithm 5, line 2: the largest similarity to an OOD row already stored
  // (the untruncated kernel: 1 - gamma_dup is far above any truncation).
  double similarity_max = 0.0;
  for (int64_t o = 0; o < s.ood_count[0]; ++o) {
    const double d2 = RbfKernel::distance_sq(row, s.ood_rows + o * kTransitionWidth);
    similarity_max = std::max(similarity_max, std::exp(-d2 * a.kernel.inverse_two_lengthscale_sq));
  }
  if (similarity_max >= 1.0 - a.config.gamma_dup) {
    ++s.ood_rejected[0];
    return Status::ok();
  }
  if (s.ood_count[0] == a.plan.sizes.ood_capacity) {
    return Status::error(
        "align: Algorithm 5 needs to store OOD transition %lld but ood_capacity is %lld; raise align.ood_capacity "
        "(or gamma_dup, to merge more near-duplicates)",
        (long long)(s.ood_count[0] + 1), (long long)a.plan.sizes.ood_capacity);
  }
  // Algorithm 5, lines 3-4: append z to Y with priority 0. Its K_YY row and
  // column go into the extension lists of z and of each neighbour.
  const int64_t o = s.ood_count[0];
  const int32_t z = (int32_t)(a.dataset_count + o);
  int32_t* columns = a.row_columns;
  float* values = a.row_values;
  bool truncated = false;
  const int32_t nnz = aligner_kernel_row(a, row, columns, values, &truncated);
  for (int32_t e = 0; e < nnz; ++e) {
    push_extension(a, z, columns[e], values[e]);
    push_extension(a, columns[e], z, values[e]);
  }
  push_extension(a, z, z, 1.0f);
  std::memcpy(s.ood_rows + o * kTransitionWidth, row, sizeof(float) * kTransitionWidth);
  const int64_t cell = (int64_t)a.plan.grid.cell_y(row[1]) * a.plan.grid.width + a.plan.grid.cell_x(row[0]);
  s.ood_cell_next[o] = s.ood_cell_head[cell];
  s.ood_cell_head[cell] = (int32_t)o;
  s.priorities[z] = 0.0;
  s.adam_first_moment[z] = 0.0;
  s.adam_second_moment[z] = 0.0;
  ++s.ood_count[0];
  *inserted = true;
  return Status::ok();
}

// ---- the alignment step ----------------------------------------------------------

double aligner_learning_rate(const Aligner& a) {
  if (a.config.learning_rate_fixed > 0.0) return a.config.learning_rate_fixed;
  // §4.3.7: max(0.001, 0.1 (1 - N / C)), N the rollout transitions seen.
  double seen = (double)a.state.rollout_rows_seen[0];
  if (a.config.learning_rate_count_saturates) seen = std::min(seen, (double)a.plan.sizes.ring_capacity);
  return std::max(0.001, 0.1 * (1.0 - seen / aligner_capacity_sum(a)));
}

namespace {

// (K_YY v)_i for the dataset rows i over the dataset block, in gather form:
// row i of the symmetric block is also its column i, so each output is one
// dot product over row i's entries in ascending column order, with no
// stores into other rows' outputs. The scatter form (below, and the float
// CSR path) adds to out_i the terms v_j K_ji for the support rows j in
// ascending order; this adds v_j K_ij for every j of row i in ascending
// order. The two differ only by the terms with v_j = 0 (j not in the
// support), each of which adds a zero (+0 or -0) to a sum that started at
// +0, and such an addition never changes a sum; -ffp-contract=off keeps
// every product and sum a separate rounding in both forms, and v_j K_ij ==
// K_ji v_j. So the result is the scatter form's bit for bit (for finite v;
// AlignerSpeed.CompactProductEqualsFloatCsr checks it against the CSR
// scatter), and the golden state hashes do not move (issue 15, D74).
// One dataset row from its segments (a chunk whose columns span 2^16 or more).
double gather_row_segments(const Aligner& a, const double* __restrict v, int64_t i) {
  const bool use_palette = a.plan.kyy_palette_size > 0;
  double sum = 0.0;
  for (int32_t segment = a.kyy_row_segment[i]; segment < a.kyy_row_segment[i + 1]; ++segment) {
    const double* __restrict vb = v + a.kyy_segment_base[segment];
    const int64_t end = a.kyy_segment_start[segment + 1];
    for (int64_t e = a.kyy_segment_start[segment]; e < end; ++e) {
      const uint32_t word = a.kyy_packed[e];
      const double value = use_palette ? a.kyy_palette[word >> 16] : (double)a.kyy_values[e];
      sum += vb[word & 0xffffu] * value;
    }
  }
  return sum;
}

// A chunk whose columns are too wide for its copy's offsets (base < 0: 2^16 columns in the
// sliced copy, 2^15 in the grouped one) has no compact entries: its rows are summed from the
// segments, one row at a time (D74).
inline void gather_wide_chunk(const Aligner& a, const double* __restrict v, const int32_t* __restrict rows,
                              double* __restrict out) {
  for (int64_t lane = 0; lane < kAlignSliceLanes; ++lane) {
    if (rows[lane] >= 0) out[rows[lane]] = gather_row_segments(a, v, rows[lane]);
  }
}

// The sliced copy: the kAlignSliceLanes rows of a chunk are summed side by
// side, one lane each, so the adds of a row form one chain while the lanes
// and the chunks overlap (a row-at-a-time loop waits on each add and
// mispredicts each row's end); the padding adds v_base * 0.0, a zero.
// The grouped copy (issue 15, D75): per chunk, per palette value, the lanes
// sum v over their row's columns with that value, side by side, and each
// lane then adds value * that sum to its row's output, values ascending. So
// an entry costs one load of v and one add (the palette load and the
// multiply are paid once per group), and a row's sum is split into one
// chain per value. A padding entry adds +0.0 (offset 0 is read). AVX-512
// masked gathers of v instead of the scalar loads were not faster on this
// machine (D75), so this is plain C++, the same on both ISA levels.
void gather_grouped(const Aligner& a, const double* __restrict v, double* __restrict out) {
  const int64_t chunks = slice_chunk_count(a.dataset_count);
  const uint16_t* __restrict index = a.kyy_group_index;
  for (int64_t c = 0; c < chunks; ++c) {
    const int32_t* __restrict rows = a.kyy_chunk_rows + c * kAlignSliceLanes;
    const int32_t base = a.kyy_chunk_base[c];
    if (base < 0) {
      gather_wide_chunk(a, v, rows, out);
      continue;
    }
    const double* __restrict vb = v + base;
    double acc[kAlignSliceLanes] = {};
    for (int32_t g = a.kyy_chunk_group[c]; g < a.kyy_chunk_group[c + 1]; ++g) {
      double sum[kAlignSliceLanes] = {};
      const int64_t full = a.kyy_group_full[g];
      const int64_t end = a.kyy_group_start[g + 1];
      int64_t e = a.kyy_group_start[g];
      // No padding here: the offsets are read four at a time from one 64-bit
      // word (one load instead of four).
      static_assert(kAlignSliceLanes == 8, "two 64-bit words of offsets per step");
      for (; e < full; e += kAlignSliceLanes) {
        uint64_t word[2];
        std::memcpy(word, index + e, sizeof(word));
        for (int64_t half = 0; half < 2; ++half) {
          for (int64_t k = 0; k < 4; ++k) sum[4 * half + k] += vb[(word[half] >> (16 * k)) & 0xffffu];
        }
      }
      for (; e < end; e += kAlignSliceLanes) {
        for (int64_t lane = 0; lane < kAlignSliceLanes; ++lane) {
          const uint16_t word = index[e + lane];
          const double x = vb[word & (kAlignGroupPad - 1)];
          sum[lane] += (word & kAlignGroupPad) != 0 ? 0.0 : x;
        }
      }
      const double value = a.kyy_group_value[g];
      for (int64_t lane = 0; lane < kAlignSliceLanes; ++lane) acc[lane] += value * sum[lane];
    }
    for (int64_t lane = 0; lane < kAlignSliceLanes; ++lane) {
      if (rows[lane] >= 0) out[rows[lane]] = acc[lane];
    }
  }
}

void gather_dataset_block(const Aligner& a, const double* __restrict v, double* __restrict out) {
  if (a.plan.kyy_grouped) {
    gather_grouped(a, v, out);
    return;
  }
  const int64_t m = a.dataset_count;
  const int64_t chunks = slice_chunk_count(m);
  const uint32_t* __restrict packed = a.kyy_chunk_packed;
  const float* __restrict values = a.kyy_chunk_values;
  const double* __restrict palette = a.kyy_palette;
  const bool use_palette = a.plan.kyy_palette_size > 0;
  for (int64_t c = 0; c < chunks; ++c) {
    const int32_t* __restrict rows = a.kyy_chunk_rows + c * kAlignSliceLanes;
    const int32_t base = a.kyy_chunk_base[c];
    if (base < 0) {
      gather_wide_chunk(a, v, rows, out);
      continue;
    }
    const double* __restrict vb = v + base;
    double sum[kAlignSliceLanes] = {};
    const int64_t end = a.kyy_chunk_start[c + 1];
    if (use_palette) {
      for (int64_t e = a.kyy_chunk_start[c]; e < end; e += kAlignSliceLanes) {
        for (int64_t lane = 0; lane < kAlignSliceLanes; ++lane) {
          const uint32_t word = packed[e + lane];
          sum[lane] += vb[word & 0xffffu] * palette[word >> 16];
        }
      }
    } else {
      for (int64_t e = a.kyy_chunk_start[c]; e < end; e += kAlignSliceLanes) {
        for (int64_t lane = 0; lane < kAlignSliceLanes; ++lane) {
          sum[lane] += vb[packed[e + lane] & 0xffffu] * (double)values[e + lane];
        }
      }
    }
    for (int64_t lane = 0; lane < kAlignSliceLanes; ++lane) {
      if (rows[lane] >= 0) out[rows[lane]] = sum[lane];
    }
  }
}

}  // namespace

void aligner_compute_product_of(Aligner& a, const double* v, const int32_t* rows, int64_t count) {
  const AlignState& s = a.state;
  const int64_t active = aligner_active_rows(a);
  double* product = a.product;
  if (a.config.compact_product) {
    // Terms of out_i in the scatter form's order: first those of the dataset
    // rows j (ascending; the gather), then those of the OOD rows j
    // (ascending, scattered from their extension lists). A dataset row's
    // extension list holds only OOD columns, so scattering it in support
    // order after the gather keeps the order of every OOD output too.
    gather_dataset_block(a, v, product);
    for (int64_t i = a.dataset_count; i < active; ++i) product[i] = 0.0;
    if (s.extension_count[0] == 0) return;
    for (int64_t si = 0; si < count; ++si) {
      const int32_t j = rows[si];
      const double pj = v[j];
      for (int32_t e = s.extension_head[j]; e >= 0; e = s.extension_next[e]) {
        product[s.extension_columns[e]] += pj * (double)s.extension_values[e];
      }
    }
    return;
  }
  for (int64_t i = 0; i < active; ++i) product[i] = 0.0;
  // The float CSR in scatter form (the reference of the gather above):
  // K_YY v = sum over v's nonzero entries of v_j K_YY[:, j]; K_YY is
  // symmetric, so column j is the stored row j.
  for (int64_t si = 0; si < count; ++si) {
    const int32_t j = rows[si];
    const double pj = v[j];
    if (j < a.dataset_count) {
      for (int64_t e = a.kyy_row_start[j]; e < a.kyy_row_start[j + 1]; ++e) {
        product[a.kyy_columns[e]] += pj * (double)a.kyy_values[e];
      }
    }
    for (int32_t e = s.extension_head[j]; e >= 0; e = s.extension_next[e]) {
      product[s.extension_columns[e]] += pj * (double)s.extension_values[e];
    }
  }
}

namespace {

// The per-copy product of the uncollapsed problem (D77): copies of row j
// hold equal priorities v_j, so (K_YY v)_i over the copies is sum_j K_ij c_j
// v_j, K_YY of the distinct rows applied to c * v (zero where v is zero, as
// the gather form needs). Without counts, K_YY v itself (no arithmetic
// added: the default path's bits do not move).
void product_per_copy(Aligner& a, const double* v, const int32_t* rows, int64_t count) {
  if (a.row_weight == nullptr) {
    aligner_compute_product_of(a, v, rows, count);
    return;
  }
  const int64_t active = aligner_active_rows(a);
  double* __restrict w = a.weighted_vector;
  const double* __restrict c = a.row_weight;
  for (int64_t i = 0; i < active; ++i) w[i] = c[i] * v[i];
  aligner_compute_product_of(a, w, rows, count);
}

}  // namespace

void aligner_compute_product(Aligner& a) {
  product_per_copy(a, a.state.priorities, a.state.support_rows, a.state.support_size[0]);
}

double aligner_rollout_mass_scale(const Aligner& a) {
  if (!a.config.rollout_mass_match) return 1.0;
  const double weight_sum = aligner_rollout_weight_sum(a);
  return weight_sum > 0.0 ? aligner_capacity_sum(a) / weight_sum : 1.0;
}

double aligner_fixed_step(const Aligner& a) {
  // The gradient 2 (K p - s b) is 2 lambda_max(K)-Lipschitz and lambda_max
  // <= G; at least the diagonal 1 is always in G.
  return 1.0 / (2.0 * std::max(1.0, a.state.kyy_row_abs_sum_max[0]));
}

void aligner_compute_gradient(Aligner& a) {
  aligner_compute_product(a);
  const int64_t active = aligner_active_rows(a);
  const double* __restrict b = a.state.linear_term;
  const double* __restrict product = a.product;
  double* __restrict gradient = a.gradient;
  const double scale = aligner_rollout_mass_scale(a);
  for (int64_t i = 0; i < active; ++i) gradient[i] = 2.0 * (product[i] - scale * b[i]);  // Eq. 4.3
}

namespace {

// Adam (Eq. 4.4 with Adam's moments), element-wise, the same operations in
// the same order as the scalar formula, so bit for bit the same result. A
// plain loop rather than Eigen arrays: Eigen's packet square root is an
// approximation (rsqrt14 and Newton steps) when AVX-512 is enabled, while
// GCC vectorises std::sqrt to the IEEE square root (the build passes
// -fno-math-errno, which changes no result, only errno).
void adam_arrays(Aligner& a, double learning_rate) {
  AlignState& s = a.state;
  const AlignConfig& c = a.config;
  ++s.adam_step[0];
  s.adam_beta_powers[0] *= c.adam_beta1;
  s.adam_beta_powers[1] *= c.adam_beta2;
  const double correction1 = 1.0 / (1.0 - s.adam_beta_powers[0]);
  const double correction2 = 1.0 / (1.0 - s.adam_beta_powers[1]);
  const int64_t active = aligner_active_rows(a);
  double* __restrict p = s.priorities;
  double* __restrict m = s.adam_first_moment;
  double* __restrict v = s.adam_second_moment;
  const double* __restrict g = a.gradient;
  const double beta1 = c.adam_beta1, beta2 = c.adam_beta2, epsilon = c.adam_epsilon;
  for (int64_t i = 0; i < active; ++i) {
    const double mi = beta1 * m[i] + (1.0 - beta1) * g[i];
    const double vi = beta2 * v[i] + ((1.0 - beta2) * g[i]) * g[i];
    m[i] = mi;
    v[i] = vi;
    p[i] -= learning_rate * (mi * correction1) / (std::sqrt(vi * correction2) + epsilon);
  }
}

// aligner_compute_gradient then aligner_adam_update (the same operations on
// the same values, so the same p, moments and gradient).
void gradient_and_adam_update(Aligner& a, double learning_rate, double scale) {
  aligner_compute_product(a);
  const Eigen::Index active = (Eigen::Index)aligner_active_rows(a);
  // scale is exactly 1 unless rollout_mass_match, and x * 1.0 == x.
  Eigen::Map<Eigen::ArrayXd>(a.gradient, active) =
      2.0 * (Eigen::Map<const Eigen::ArrayXd>(a.product, active) -
             scale * Eigen::Map<const Eigen::ArrayXd>(a.state.linear_term, active));  // Eq. 4.3
  adam_arrays(a, learning_rate);
}

// Eq. 4.4 with the fixed step: p <- P(p - eta * 2 (K p - s b)).
void fixed_step_update(Aligner& a, double step, double scale) {
  aligner_compute_product(a);
  const int64_t active = aligner_active_rows(a);
  double* __restrict p = a.state.priorities;
  const double* __restrict product = a.product;
  const double* __restrict b = a.state.linear_term;
  for (int64_t i = 0; i < active; ++i) p[i] -= step * (2.0 * (product[i] - scale * b[i]));
}

// Eq. 4.4's projection: the threshold, then p_i = max(in_i - tau, 0) and
// the ascending support list in one pass (the same values as the
// projection's own apply pass followed by a scan for p_i > 0).
void project_priorities(Aligner& a, const double* in) {
  AlignState& s = a.state;
  const int64_t active = aligner_active_rows(a);
  double total = aligner_capacity_sum(a);
  // With a floor l (D89) the projection onto {p >= l, sum c_i p_i = C} is
  // l plus the projection of in - l onto the simplex of total C - l W,
  // W = sum c_i; its threshold is that of `in` itself at that total, so only
  // the total changes and l is added back below.
  double floor = 0.0;
  if (a.config.priority_floor > 0.0) {
    double weight = 0.0;
    for (int64_t i = 0; i < active; ++i) weight += aligner_row_weight(a, i);
    floor = a.config.priority_floor * total / weight;
    total -= floor * weight;
  }
  double tau = 0.0;
  if (a.row_weight != nullptr) {
    // Onto {p >= 0, sum c_i p_i = C}, the uncollapsed simplex (D77); the
    // plan refused Condat.
    tau = a.config.projection == SimplexProjection::kSort
              ? simplex_threshold_weighted_sort(in, a.row_weight, active, total, a.weighted_scratch)
              : simplex_threshold_weighted_michelot(in, a.row_weight, active, total, a.weighted_scratch);
  } else if (a.config.projection == SimplexProjection::kSort) {
    tau = simplex_threshold_sort(in, active, total, a.projection_scratch);
  } else if (a.config.projection == SimplexProjection::kCondat) {
    tau = simplex_threshold_condat(in, active, total, a.projection_scratch);
  } else {
    tau = simplex_threshold_michelot(in, active, total, a.projection_scratch);
  }
  int64_t count = 0;
  int32_t* __restrict support = s.support_rows;
  double* p = s.priorities;  // may be in itself (aligner_project)
  // The values and their count first (a loop the compiler vectorises), the
  // list after: when every row is in the support, the usual case of a step
  // (issue 15), it is 0..active-1 and needs no compare per row.
  for (int64_t i = 0; i < active; ++i) {
    const double value = std::max(in[i] - tau, 0.0);
    p[i] = value;
    count += value > 0.0 ? 1 : 0;
  }
  if (count == active) {
    for (int64_t i = 0; i < active; ++i) support[i] = (int32_t)i;
  } else {
    int64_t kept = 0;
    for (int64_t i = 0; i < active; ++i) {
      support[kept] = (int32_t)i;  // branch-free: kept when p_i > 0
      kept += p[i] > 0.0 ? 1 : 0;
    }
  }
  s.support_size[0] = count;
  if (floor > 0.0) {
    // Every row now has mass: the support is all of them.
    for (int64_t i = 0; i < active; ++i) {
      p[i] += floor;
      support[i] = (int32_t)i;
    }
    s.support_size[0] = active;
  }
}

// Over the uncollapsed vector (D77): row i counts c_i times in both norms.
// Without counts every weight is 1.0 and 1.0 * x == x, so the plain norms.
double relative_change(const Aligner& a, const double* now, const double* before, int64_t count) {
  double change_sq = 0.0;
  double norm_sq = 0.0;
  for (int64_t i = 0; i < count; ++i) {
    const double d = now[i] - before[i];
    const double c = aligner_row_weight(a, i);
    change_sq += c * (d * d);
    norm_sq += c * (before[i] * before[i]);
  }
  return std::sqrt(change_sq / norm_sq);
}

// FISTA from the warm start (the momentum restarts at every aligner_step,
// so it is workspace, not state): y_0 = p_0, t_0 = 1, and per iteration
//   p_k = P(y_{k-1} - eta grad(y_{k-1})),  t_k = (1 + sqrt(1 + 4 t_{k-1}^2)) / 2,
//   y_k = p_k + ((t_{k-1} - 1) / t_k) (p_k - p_{k-1}).
int32_t solve_to_tolerance(Aligner& a, double scale, AlignStepStats* stats) {
  AlignState& s = a.state;
  const int64_t active = aligner_active_rows(a);
  const double step = aligner_fixed_step(a);
  double* __restrict y = a.extrapolated;
  double* __restrict before = a.previous;
  const double* __restrict b = s.linear_term;
  std::memcpy(y, s.priorities, sizeof(double) * (size_t)active);
  int64_t y_count = 0;
  for (int64_t i = 0; i < active; ++i) {
    a.extrapolated_rows[y_count] = (int32_t)i;
    y_count += y[i] != 0.0 ? 1 : 0;
  }
  double t = 1.0;
  int32_t iterations = 0;
  while (iterations < a.config.solve_iterations_max) {
    MAORL_ALIGN_PHASE(a, kGradientAdam, true);
    product_per_copy(a, y, a.extrapolated_rows, y_count);
    std::memcpy(before, s.priorities, sizeof(double) * (size_t)active);
    double* __restrict z = a.gradient;  // the gradient step, projected next
    for (int64_t i = 0; i < active; ++i) z[i] = y[i] - step * (2.0 * (a.product[i] - scale * b[i]));
    MAORL_ALIGN_PHASE(a, kGradientAdam, false);
    MAORL_ALIGN_PHASE(a, kProjection, true);
    project_priorities(a, z);
    MAORL_ALIGN_PHASE(a, kProjection, false);
    ++iterations;
    const double t_next = 0.5 * (1.0 + std::sqrt(1.0 + 4.0 * t * t));
    const double momentum = (t - 1.0) / t_next;
    t = t_next;
    y_count = 0;
    for (int64_t i = 0; i < active; ++i) {
      y[i] = s.priorities[i] + momentum * (s.priorities[i] - before[i]);
      a.extrapolated_rows[y_count] = (int32_t)i;
      y_count += y[i] != 0.0 ? 1 : 0;
    }
    stats->relative_change = relative_change(a, s.priorities, before, active);
    if (stats->relative_change < a.config.tolerance) break;
  }
  return iterations;
}

}  // namespace

void aligner_adam_update(Aligner& a, double learning_rate) { adam_arrays(a, learning_rate); }

void aligner_project(Aligner& a) { project_priorities(a, a.state.priorities); }

void aligner_build_sampling_table(Aligner& a) {
  AlignState& s = a.state;
  double sum = 0.0;
  if (a.row_weight != nullptr) {
    // Row j's mass is that of its c_j copies (D77).
    for (int64_t si = 0; si < s.support_size[0]; ++si) {
      const int32_t j = s.support_rows[si];
      sum += a.row_weight[j] * s.priorities[j];
      s.sampling_cumulative[si] = sum;
    }
    return;
  }
  for (int64_t si = 0; si < s.support_size[0]; ++si) {
    sum += s.priorities[s.support_rows[si]];
    s.sampling_cumulative[si] = sum;
  }
}

namespace {

// Adam or the fixed step (Eq. 4.3, then Eq. 4.4), `iterations` times or
// until the relative change of p is below the tolerance.
void iterate_fixed_count(Aligner& a, double learning_rate, double scale, AlignStepStats* stats) {
  AlignState& s = a.state;
  const int64_t active = aligner_active_rows(a);
  for (int32_t it = 0; it < a.config.iterations; ++it) {
    if (a.config.tolerance > 0.0) std::memcpy(a.previous, s.priorities, sizeof(double) * (size_t)active);
    MAORL_ALIGN_PHASE(a, kGradientAdam, true);
    if (a.config.optimizer == AlignOptimizer::kAdam) {
      gradient_and_adam_update(a, learning_rate, scale);
    } else {
      fixed_step_update(a, learning_rate, scale);
    }
    MAORL_ALIGN_PHASE(a, kGradientAdam, false);
    MAORL_ALIGN_PHASE(a, kProjection, true);
    aligner_project(a);  // Eq. 4.4, second line
    MAORL_ALIGN_PHASE(a, kProjection, false);
    ++stats->iterations_run;
    if (a.config.tolerance > 0.0) {
      stats->relative_change = relative_change(a, s.priorities, a.previous, active);
      if (stats->relative_change < a.config.tolerance) break;
    }
  }
}

}  // namespace

AlignStepStats aligner_step(Aligner& a) {
  AlignStepStats stats;
  AlignState& s = a.state;
  const double scale = aligner_rollout_mass_scale(a);
  if (a.config.optimizer == AlignOptimizer::kSolve) {
    stats.learning_rate = aligner_fixed_step(a);
    stats.iterations_run = solve_to_tolerance(a, scale, &stats);
  } else {
    stats.learning_rate = a.config.optimizer == AlignOptimizer::kAdam ? aligner_learning_rate(a) : aligner_fixed_step(a);
    iterate_fixed_count(a, stats.learning_rate, scale, &stats);
  }
  MAORL_ALIGN_PHASE(a, kSamplingTable, true);
  aligner_build_sampling_table(a);
  MAORL_ALIGN_PHASE(a, kSamplingTable, false);
  ++s.align_steps[0];
  s.iterations_total[0] += stats.iterations_run;
  stats.support_size = s.support_size[0];
  return stats;
}

// ---- sampling ----------------------------------------------------------------

void aligner_sample(const Aligner& a, Rng& rng, int32_t count, int64_t* out) {
  const AlignState& s = a.state;
  const int64_t n = s.support_size[0];
  MAORL_ASSERT(n > 0);
  const double* cumulative = s.sampling_cumulative;
  const double total = cumulative[n - 1];
  for (int32_t k = 0; k < count; ++k) {
    // The first support entry whose prefix sum exceeds u.
    const double u = rng.uniform_double() * total;
    const int64_t at = std::upper_bound(cumulative, cumulative + n, u) - cumulative;
    out[k] = s.support_rows[std::min(at, n - 1)];
  }
}

// ---- diagnostics ---------------------------------------------------------------

int64_t aligner_active_rows(const Aligner& a) { return a.dataset_count + a.state.ood_count[0]; }

double aligner_row_weight(const Aligner& a, int64_t index) {
  return a.row_weight != nullptr ? a.row_weight[index] : 1.0;
}

int64_t aligner_active_copies(const Aligner& a) { return a.plan.copies + a.state.ood_count[0]; }

double aligner_capacity_sum(const Aligner& a) {
  return a.config.capacity_sum > 0.0 ? a.config.capacity_sum : (double)aligner_active_copies(a);
}

const float* aligner_y_row(const Aligner& a, int64_t index) { return y_row(a, index); }

int64_t aligner_recompute_self_term(const Aligner& a) {
  const AlignState& s = a.state;
  int64_t total = 0;
  for (int64_t i = 0; i < s.ring_size[0]; ++i) {
    const int64_t si = ring_slot(a, i);
    total += quantise(s.ring_weights[si] * s.ring_weights[si], kSelfTermScale);
    for (int64_t j = i + 1; j < s.ring_size[0]; ++j) {
      const int64_t sj = ring_slot(a, j);
      const double k = a.kernel.value(s.ring_rows + si * kTransitionWidth, s.ring_rows + sj * kTransitionWidth);
      if (k > 0.0) total += 2 * quantise(s.ring_weights[si] * s.ring_weights[sj] * k, kSelfTermScale);
    }
  }
  return total;
}

double aligner_rollout_self_term(const Aligner& a) {
  const int64_t fixed = a.config.track_rollout_self_term ? a.state.rollout_self_term_fixed[0] : aligner_recompute_self_term(a);
  return (double)fixed * kSelfTermUnit;
}

double aligner_rollout_weight_sum(const Aligner& a) {
  double sum = 0.0;
  for (int64_t i = 0; i < a.state.ring_size[0]; ++i) sum += a.state.ring_weights[ring_slot(a, i)];
  return sum;
}

double aligner_objective(Aligner& a, const double* p) {
  // Eq. 4.1 for an arbitrary p: the product over all active rows (p may be dense).
  const AlignState& s = a.state;
  const int64_t active = aligner_active_rows(a);
  double quadratic = 0.0;
  double linear = 0.0;
  // With counts (D77) p is per copy: column k weighs c_k p_k, and row j's
  // terms count c_j times.
  auto c = [&](int64_t k) { return aligner_row_weight(a, k); };
  for (int64_t j = 0; j < active; ++j) {
    if (p[j] == 0.0) continue;
    double column = 0.0;  // (K_YY p)_j, by symmetry
    if (j < a.dataset_count) {
      for (int64_t e = a.kyy_row_start[j]; e < a.kyy_row_start[j + 1]; ++e) {
        column += (double)a.kyy_values[e] * (c(a.kyy_columns[e]) * p[a.kyy_columns[e]]);
      }
    }
    for (int32_t e = s.extension_head[j]; e >= 0; e = s.extension_next[e]) {
      column += (double)s.extension_values[e] * (c(s.extension_columns[e]) * p[s.extension_columns[e]]);
    }
    quadratic += (c(j) * p[j]) * column;
    linear += s.linear_term[j] * (c(j) * p[j]);
  }
  const double scale = aligner_rollout_mass_scale(a);  // p_pi -> scale p_pi
  return quadratic + scale * scale * aligner_rollout_self_term(a) - 2.0 * scale * linear;
}

double aligner_mmd(Aligner& a, bool normalised) {
  const AlignState& s = a.state;
  aligner_compute_product(a);
  double quadratic = 0.0;
  double linear = 0.0;
  double priority_sum = 0.0;
  for (int64_t si = 0; si < s.support_size[0]; ++si) {
    const int32_t j = s.support_rows[si];
    // Row j's mass is its c_j copies' (D77); c_j * p_j == p_j without counts.
    const double mass = aligner_row_weight(a, j) * s.priorities[j];
    quadratic += mass * a.product[j];
    linear += s.linear_term[j] * mass;
    priority_sum += mass;
  }
  const double self_term = aligner_rollout_self_term(a);
  if (!normalised) {
    const double scale = aligner_rollout_mass_scale(a);  // p_pi -> scale p_pi
    return quadratic + scale * scale * self_term - 2.0 * scale * linear;  // Eq. 4.1
  }
  // Eq. 3.7 with both weight vectors normalised to sum 1.
  const double weight_sum = aligner_rollout_weight_sum(a);
  if (weight_sum == 0.0) return quadratic / (priority_sum * priority_sum);
  return quadratic / (priority_sum * priority_sum) + self_term / (weight_sum * weight_sum) -
         2.0 * linear / (priority_sum * weight_sum);
}

void aligner_recompute_linear_term(Aligner& a, int64_t* out) {
  const AlignState& s = a.state;
  const int64_t active = aligner_active_rows(a);
  for (int64_t i = 0; i < active; ++i) out[i] = 0;
  int32_t* columns = a.row_columns;
  float* values = a.row_values;
  for (int64_t i = 0; i < s.ring_size[0]; ++i) {
    const int64_t slot = ring_slot(a, i);
    bool truncated = false;
    const int32_t nnz =
        kernel_row_over(a, s.ring_rows + slot * kTransitionWidth, s.ring_ood_count[slot], columns, values, &truncated);
    for (int32_t e = 0; e < nnz; ++e) out[columns[e]] += quantise(s.ring_weights[slot] * (double)values[e], kLinearTermScale);
  }
}

int64_t aligner_kyy_nnz(const Aligner& a) { return a.plan.dataset_nnz + a.state.extension_count[0]; }

}  // namespace maorl
