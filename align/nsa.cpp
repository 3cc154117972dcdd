#include "align/nsa.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace maorl {
namespace {

int32_t key_of(float value) { return (int32_t)std::lround((double)value); }

int64_t bucket_of(const NsaPlan& plan, const int32_t key[3]) {
  return ((int64_t)(key[2] - plan.key_lo[2]) * plan.key_extent[1] + (key[1] - plan.key_lo[1])) * plan.key_extent[0] +
         (key[0] - plan.key_lo[0]);
}

bool row_is_finite(const float* row) {
  for (int d = 0; d < kTransitionWidth; ++d) {
    if (!std::isfinite(row[d])) return false;
  }
  return true;
}

}  // namespace

double nsa_distance(const NsaConfig& config, const float* u, const float* v) {
  if (config.distance == NsaDistance::kEuclidean) return std::sqrt(RbfKernel::distance_sq(u, v));
  double worst = 0.0;
  for (int d = 0; d < kTransitionWidth; ++d) worst = std::max(worst, std::fabs((double)u[d] - (double)v[d]));
  return worst;
}

Status nsa_plan(const NsaConfig& config, const float* dataset_rows, NsaPlan* plan) {
  *plan = NsaPlan{};
  const int64_t m = config.dataset_rows;
  if (m <= 0 || m > INT32_MAX) return Status::error("nsa: the dataset has %lld rows; need between 1 and 2^31", (long long)m);
  if (config.queue_capacity <= 0) {
    return Status::error("nsa: queue_capacity must be positive, got %lld", (long long)config.queue_capacity);
  }
  const int64_t synthetic = config.synthetic_capacity > 0 ? config.synthetic_capacity : config.queue_capacity;
  if (synthetic < config.queue_capacity) {
    return Status::error(
        "nsa: synthetic_capacity %lld is below queue_capacity %lld; a queued OOD transition could be overwritten",
        (long long)synthetic, (long long)config.queue_capacity);
  }
  if (!(config.tolerance >= 0.0) || !std::isfinite(config.tolerance)) {
    return Status::error("nsa: tolerance must be a finite number >= 0, got %g", config.tolerance);
  }
  if (config.max_matches < 1) return Status::error("nsa: max_matches must be >= 1, got %d", config.max_matches);
  int32_t lo[3] = {INT32_MAX, INT32_MAX, INT32_MAX};
  int32_t hi[3] = {INT32_MIN, INT32_MIN, INT32_MIN};
  for (int64_t i = 0; i < m; ++i) {
    const float* row = dataset_rows + i * kTransitionWidth;
    if (!row_is_finite(row)) return Status::error("nsa: dataset row %lld has a non-finite value", (long long)i);
    for (int a = 0; a < 3; ++a) {
      if (std::fabs(row[a]) > 1e6f) return Status::error("nsa: dataset row %lld has a start state beyond 1e6", (long long)i);
      lo[a] = std::min(lo[a], key_of(row[a]));
      hi[a] = std::max(hi[a], key_of(row[a]));
    }
  }
  int64_t buckets = 1;
  for (int a = 0; a < 3; ++a) {
    plan->key_lo[a] = lo[a];
    plan->key_extent[a] = hi[a] - lo[a] + 1;
    buckets *= plan->key_extent[a];
  }
  if (buckets > (int64_t)1 << 26) {
    return Status::error("nsa: the start states span %lld buckets; NSA buckets by the integer lattice of (x, y, dir)",
                         (long long)buckets);
  }
  plan->bucket_count = buckets;
  plan->sizes.queue_capacity = config.queue_capacity;
  plan->sizes.synthetic_capacity = synthetic;
  plan->state_bytes = NsaState::plan_bytes(plan->sizes);
  plan->constant_bytes = align_up(m * kTransitionWidth * (int64_t)sizeof(float), kArenaAlignment) +
                         align_up((buckets + 1) * (int64_t)sizeof(int32_t), kArenaAlignment) +
                         align_up(m * (int64_t)sizeof(int32_t), kArenaAlignment);
  plan->workspace_bytes = align_up(m * (int64_t)sizeof(NsaMatch), kArenaAlignment) +
                          align_up((int64_t)config.max_matches * (int64_t)sizeof(int64_t), kArenaAlignment);
  plan->total_bytes = plan->state_bytes + plan->constant_bytes + plan->workspace_bytes;
  return Status::ok();
}

Status nsa_init(const NsaConfig& config, const NsaPlan& plan, const float* dataset_rows, Arena& arena, Nsa* nsa) {
  Nsa& n = *nsa;
  n = Nsa{};
  n.config = config;
  n.plan = plan;
  n.dataset_count = config.dataset_rows;
  const int64_t m = n.dataset_count;
  MAORL_TRY(n.state.allocate(arena, plan.sizes));
  MAORL_TRY(arena.allocate(m * kTransitionWidth, &n.dataset_rows));
  std::memcpy(n.dataset_rows, dataset_rows, (size_t)(m * kTransitionWidth) * sizeof(float));
  MAORL_TRY(arena.allocate(plan.bucket_count + 1, &n.bucket_start));
  MAORL_TRY(arena.allocate(m, &n.bucket_rows));
  MAORL_TRY(arena.allocate(m, &n.matches));
  MAORL_TRY(arena.allocate(config.max_matches, &n.found));
  // Counting sort by bucket (stable: ascending rows within a bucket).
  for (int64_t i = 0; i < m; ++i) {
    const float* row = n.dataset_rows + i * kTransitionWidth;
    const int32_t key[3] = {key_of(row[0]), key_of(row[1]), key_of(row[2])};
    ++n.bucket_start[bucket_of(plan, key) + 1];
  }
  for (int64_t b = 0; b < plan.bucket_count; ++b) n.bucket_start[b + 1] += n.bucket_start[b];
  for (int64_t i = 0; i < m; ++i) {
    const float* row = n.dataset_rows + i * kTransitionWidth;
    const int32_t key[3] = {key_of(row[0]), key_of(row[1]), key_of(row[2])};
    n.bucket_rows[n.bucket_start[bucket_of(plan, key)]++] = (int32_t)i;
  }
  for (int64_t b = plan.bucket_count; b > 0; --b) n.bucket_start[b] = n.bucket_start[b - 1];
  n.bucket_start[0] = 0;
  return Status::ok();
}

int32_t nsa_find(Nsa& n, const float row[kTransitionWidth], int64_t* rows_out, bool* truncated) {
  MAORL_ASSERT(row_is_finite(row));
  ++n.state.finds[0];
  // A dataset row with start s_y sits in bucket round(s_y), |s_y - round(s_y)| <= 0.5,
  // and a match needs |s_x - s_y| <= tolerance per coordinate (both distances).
  const double reach = n.config.tolerance + 0.5;
  int32_t lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    const double start = std::ceil((double)row[a] - reach);
    const double end = std::floor((double)row[a] + reach);
    lo[a] = (int32_t)std::max(start, (double)n.plan.key_lo[a]);
    hi[a] = (int32_t)std::min(end, (double)(n.plan.key_lo[a] + n.plan.key_extent[a] - 1));
  }
  int64_t count = 0;
  int32_t key[3];
  for (key[2] = lo[2]; key[2] <= hi[2]; ++key[2]) {
    for (key[1] = lo[1]; key[1] <= hi[1]; ++key[1]) {
      for (key[0] = lo[0]; key[0] <= hi[0]; ++key[0]) {
        const int64_t bucket = bucket_of(n.plan, key);
        for (int32_t r = n.bucket_start[bucket]; r < n.bucket_start[bucket + 1]; ++r) {
          const int32_t index = n.bucket_rows[r];
          const double distance = nsa_distance(n.config, row, n.dataset_rows + (int64_t)index * kTransitionWidth);
          if (distance <= n.config.tolerance) n.matches[count++] = NsaMatch{index, distance};
        }
      }
    }
  }
  *truncated = count > n.config.max_matches;
  if (*truncated) {
    ++n.state.finds_truncated[0];
    std::nth_element(n.matches, n.matches + n.config.max_matches, n.matches + count,
                     [](const NsaMatch& l, const NsaMatch& r) {
                       return l.distance != r.distance ? l.distance < r.distance : l.row < r.row;
                     });
    count = n.config.max_matches;
  }
  std::sort(n.matches, n.matches + count, [](const NsaMatch& l, const NsaMatch& r) { return l.row < r.row; });
  for (int64_t i = 0; i < count; ++i) rows_out[i] = n.matches[i].row;
  return (int32_t)count;
}

namespace {
void queue_push(Nsa& n, int64_t index) {
  NsaState& s = n.state;
  const int64_t capacity = n.plan.sizes.queue_capacity;
  if (s.queue_size[0] < capacity) {
    s.queue_rows[(s.queue_head[0] + s.queue_size[0]) % capacity] = index;
    ++s.queue_size[0];
  } else {
    s.queue_rows[s.queue_head[0]] = index;  // the oldest leaves (FIFO)
    s.queue_head[0] = (s.queue_head[0] + 1) % capacity;
  }
  ++s.rows_queued[0];
}
}  // namespace

int32_t nsa_update(Nsa& n, const float row[kTransitionWidth]) {
  bool truncated = false;
  const int32_t count = nsa_find(n, row, n.found, &truncated);
  for (int32_t i = 0; i < count; ++i) queue_push(n, n.found[i]);  // ascending row order
  return count;
}

int64_t nsa_push_synthetic(Nsa& n, const float row[kTransitionWidth], float penalty_reward) {
  NsaState& s = n.state;
  const int64_t slot = s.synthetic_inserted[0] % n.plan.sizes.synthetic_capacity;
  std::memcpy(s.synthetic_rows + slot * kTransitionWidth, row, sizeof(float) * kTransitionWidth);
  s.synthetic_rewards[slot] = penalty_reward;
  ++s.synthetic_inserted[0];
  const int64_t index = n.dataset_count + slot;
  queue_push(n, index);
  return index;
}

void nsa_sample(const Nsa& n, Rng& rng, int32_t count, int64_t* out) {
  const NsaState& s = n.state;
  const int64_t size = s.queue_size[0];
  MAORL_ASSERT(size > 0);
  const int64_t capacity = n.plan.sizes.queue_capacity;
  if (size < count) {
    for (int32_t k = 0; k < count; ++k) out[k] = s.queue_rows[(s.queue_head[0] + (int64_t)rng.uniform_u64((uint64_t)size)) % capacity];
    return;
  }
  // Without replacement: Floyd's algorithm over queue positions; out holds
  // positions until the last loop turns them into row indices.
  for (int64_t j = size - count, k = 0; j < size; ++j, ++k) {
    const int64_t t = (int64_t)rng.uniform_u64((uint64_t)(j + 1));
    bool taken = false;
    for (int64_t i = 0; i < k; ++i) taken = taken || out[i] == t;
    out[k] = taken ? j : t;
  }
  for (int32_t k = 0; k < count; ++k) out[k] = s.queue_rows[(s.queue_head[0] + out[k]) % capacity];
}

const float* nsa_row(const Nsa& n, int64_t index) {
  if (index < n.dataset_count) return n.dataset_rows + index * kTransitionWidth;
  return n.state.synthetic_rows + (index - n.dataset_count) * kTransitionWidth;
}

bool nsa_is_synthetic(const Nsa& n, int64_t index) { return index >= n.dataset_count; }

float nsa_synthetic_reward(const Nsa& n, int64_t index) {
  MAORL_ASSERT(nsa_is_synthetic(n, index));
  return n.state.synthetic_rewards[index - n.dataset_count];
}

}  // namespace maorl
