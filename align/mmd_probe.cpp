#include "align/mmd_probe.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace maorl {
namespace {

constexpr int kGrid = 21;  // cells over (s0, s1) = (x - 10, y - 10)
constexpr int kCells = kGrid * kGrid;

int32_t cell_of(const float* row) {
  int32_t x = (int32_t)std::lround((double)row[0]) + 10;
  int32_t y = (int32_t)std::lround((double)row[1]) + 10;
  x = std::clamp(x, 0, kGrid - 1);
  y = std::clamp(y, 0, kGrid - 1);
  return y * kGrid + x;
}

bool row_less(const float* u, const float* v) {
  for (int d = 0; d < 7; ++d) {
    if (u[d] != v[d]) return u[d] < v[d];
  }
  return false;
}

// Sum over pairs (i in P, j in Q) of w_i w_j k(p_i, q_j), visiting only the
// grid cells within the cutoff radius.
double cross_sum(const MmdProbe& probe, const MmdProbe::Side& p, const MmdProbe::Side& q) {
  double total = 0.0;
  const int r = probe.cell_radius;
  for (int64_t i = 0; i < p.count; ++i) {
    const float* u = p.rows + 7 * i;
    const int32_t c = cell_of(u);
    const int32_t cx = c % kGrid, cy = c / kGrid;
    for (int32_t y = std::max(0, cy - r); y <= std::min(kGrid - 1, cy + r); ++y) {
      for (int32_t x = std::max(0, cx - r); x <= std::min(kGrid - 1, cx + r); ++x) {
        const int32_t cell = y * kGrid + x;
        for (int32_t k = q.cell_start[cell]; k < q.cell_start[cell + 1]; ++k) {
          const int32_t j = q.cell_rows[k];
          total += p.weights[i] * q.weights[j] * probe.kernel.value(u, q.rows + 7 * j);
        }
      }
    }
  }
  return total;
}

}  // namespace

// Every buffer of the probe once: the plan calls it with a null arena.
static Status carve_probe(MmdProbe* probe, int64_t capacity, Arena* arena, int64_t* bytes) {
  for (MmdProbe::Side* side : {&probe->a, &probe->b}) {
    MAORL_TRY(carve(arena, capacity * 7, &side->rows, bytes));
    MAORL_TRY(carve(arena, capacity, &side->weights, bytes));
    MAORL_TRY(carve(arena, capacity, &side->order, bytes));
    MAORL_TRY(carve(arena, kCells + 1, &side->cell_start, bytes));
    MAORL_TRY(carve(arena, kCells, &side->cell_cursor, bytes));
    MAORL_TRY(carve(arena, capacity, &side->cell_rows, bytes));
  }
  MAORL_TRY(carve(arena, capacity * 7, &probe->raw, bytes));
  MAORL_TRY(carve(arena, capacity, &probe->raw_weight, bytes));
  return Status::ok();
}

int64_t mmd_probe_plan_bytes(int64_t capacity) {
  MmdProbe probe;
  int64_t bytes = 0;
  (void)carve_probe(&probe, capacity, nullptr, &bytes);
  return bytes;
}

Status mmd_probe_init(MmdProbe* probe, int64_t capacity, double lengthscale, double truncation, Arena& arena) {
  probe->kernel = RbfKernel::make(lengthscale, truncation > 0.0 ? truncation : 1e-12);
  probe->capacity = capacity;
  // Rows within the cutoff differ by at most the radius in s0 and s1, so
  // with unit cells the neighbours are within ceil(radius) cells.
  probe->cell_radius = (int32_t)std::ceil(probe->kernel.cutoff_radius());
  if (probe->cell_radius > kGrid) probe->cell_radius = kGrid;
  int64_t bytes = 0;
  return carve_probe(probe, capacity, &arena, &bytes);
}

void mmd_probe_begin(MmdProbe& probe) { probe.raw_count = 0; }

void mmd_probe_add(MmdProbe& probe, const float row[7], double weight) {
  MAORL_ASSERT(probe.raw_count < probe.capacity);
  std::memcpy(probe.raw + 7 * probe.raw_count, row, 7 * sizeof(float));
  probe.raw_weight[probe.raw_count] = weight;
  ++probe.raw_count;
}

void mmd_probe_end(MmdProbe& probe, int side_index) {
  MmdProbe::Side& side = side_index == 0 ? probe.a : probe.b;
  const int64_t n = probe.raw_count;
  double total = 0.0;
  for (int64_t i = 0; i < n; ++i) total += probe.raw_weight[i];
  // Merge identical rows (sorted, so the merged order is deterministic).
  for (int64_t i = 0; i < n; ++i) side.order[i] = (int32_t)i;
  const float* raw = probe.raw;
  std::sort(side.order, side.order + n, [raw](int32_t u, int32_t v) {
    if (row_less(raw + 7 * u, raw + 7 * v)) return true;
    if (row_less(raw + 7 * v, raw + 7 * u)) return false;
    return u < v;
  });
  side.count = 0;
  for (int64_t k = 0; k < n; ++k) {
    const int32_t i = side.order[k];
    const bool same = side.count > 0 && std::memcmp(side.rows + 7 * (side.count - 1), raw + 7 * i, 7 * sizeof(float)) == 0;
    if (same) {
      side.weights[side.count - 1] += probe.raw_weight[i] / total;
    } else {
      std::memcpy(side.rows + 7 * side.count, raw + 7 * i, 7 * sizeof(float));
      side.weights[side.count] = probe.raw_weight[i] / total;
      ++side.count;
    }
  }
  // Counting sort of the merged rows into grid cells.
  std::memset(side.cell_start, 0, sizeof(int32_t) * (kCells + 1));
  for (int64_t i = 0; i < side.count; ++i) side.cell_start[cell_of(side.rows + 7 * i) + 1] += 1;
  for (int c = 0; c < kCells; ++c) side.cell_start[c + 1] += side.cell_start[c];
  std::memcpy(side.cell_cursor, side.cell_start, sizeof(int32_t) * kCells);
  for (int64_t i = 0; i < side.count; ++i) side.cell_rows[side.cell_cursor[cell_of(side.rows + 7 * i)]++] = (int32_t)i;
}

double mmd_probe_value(MmdProbe& probe, bool b_is_constant) {
  if (probe.a.count == 0 || probe.b.count == 0) return 0.0;
  const double aa = cross_sum(probe, probe.a, probe.a);
  const double ab = cross_sum(probe, probe.a, probe.b);
  double bb = probe.cached_bb;
  if (!b_is_constant || bb < 0.0) {
    bb = cross_sum(probe, probe.b, probe.b);
    if (b_is_constant) probe.cached_bb = bb;
  }
  return aa + bb - 2.0 * ab;
}

}  // namespace maorl
