#include "env/dataset.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <unistd.h>

namespace maorl {
namespace {

constexpr const char kCsvHeader[] = "s0,s1,s2,a,r,ns0,ns1,ns2,done";
constexpr int kCsvColumns = 9;
// A row is nine short numbers; anything longer than this is not a row.
constexpr int kCsvLineBytesMax = 512;

int64_t power_of_three(int32_t exponent) {
  int64_t value = 1;
  for (int32_t i = 0; i < exponent; ++i) value *= 3;
  return value;
}

// Slots of the per-pose de-duplication table: a power of two at least twice
// the rows one pose can produce, so linear probing stays short.
int64_t dedupe_slot_count(int32_t n_step) {
  int64_t slots = 1;
  while (slots < 2 * power_of_three(n_step)) slots *= 2;
  return slots;
}

bool next_to_lava(const Layout& layout, int32_t x, int32_t y) {
  return layout.at(x + 1, y) == Cell::Lava || layout.at(x - 1, y) == Cell::Lava ||
         layout.at(x, y + 1) == Cell::Lava || layout.at(x, y - 1) == Cell::Lava;
}

uint32_t float_bits(float value) {
  uint32_t bits;
  std::memcpy(&bits, &value, sizeof(bits));
  return bits;
}

// Rows are "identical" when (s, a, r, s', done) agree bit for bit. Within
// one pose s is shared, so only the rest is compared.
bool same_outcome(const Dataset& d, int64_t i, int64_t j) {
  return d.action[i] == d.action[j] && d.done[i] == d.done[j] && float_bits(d.reward[i]) == float_bits(d.reward[j]) &&
         float_bits(d.next_state[3 * i]) == float_bits(d.next_state[3 * j]) &&
         float_bits(d.next_state[3 * i + 1]) == float_bits(d.next_state[3 * j + 1]) &&
         float_bits(d.next_state[3 * i + 2]) == float_bits(d.next_state[3 * j + 2]);
}

uint64_t outcome_hash(const Dataset& d, int64_t i) {
  uint64_t h = (uint64_t)d.action[i] | ((uint64_t)d.done[i] << 8) | ((uint64_t)float_bits(d.reward[i]) << 32);
  h ^= ((uint64_t)float_bits(d.next_state[3 * i]) << 32 | float_bits(d.next_state[3 * i + 1])) * 0x9e3779b97f4a7c15ULL;
  h ^= (uint64_t)float_bits(d.next_state[3 * i + 2]) * 0xbf58476d1ce4e5b9ULL;
  // SplitMix64 finaliser: spreads the bits over the whole word.
  h = (h ^ (h >> 30)) * 0xbf58476d1ce4e5b9ULL;
  h = (h ^ (h >> 27)) * 0x94d049bb133111ebULL;
  return h ^ (h >> 31);
}

// The dataset's columns once: the plan calls it with a null arena.
static Status carve_rows(Arena* arena, int64_t rows, Dataset* d, int64_t* bytes) {
  d->capacity = rows;
  MAORL_TRY(carve(arena, rows * kStateDim, &d->state, bytes));
  MAORL_TRY(carve(arena, rows, &d->action, bytes));
  MAORL_TRY(carve(arena, rows, &d->reward, bytes));
  MAORL_TRY(carve(arena, rows * kStateDim, &d->next_state, bytes));
  MAORL_TRY(carve(arena, rows, &d->done, bytes));
  MAORL_TRY(carve(arena, rows, &d->steps, bytes));
  MAORL_TRY(carve(arena, rows, &d->end_reason, bytes));
  return Status::ok();
}

Status allocate_rows(Arena& arena, int64_t rows, Dataset* out) {
  Dataset d;
  int64_t bytes = 0;
  MAORL_TRY(carve_rows(&arena, rows, &d, &bytes));
  *out = d;
  return Status::ok();
}

Status check_config(const DatasetConfig& cfg) {
  if (cfg.n_step < 1 || cfg.n_step > kDatasetStepsMax) {
    return Status::error("dataset n_step is %d, but it must be between 1 and %d", cfg.n_step, kDatasetStepsMax);
  }
  if (!(cfg.gamma > 0.0 && cfg.gamma <= 1.0)) {
    return Status::error("dataset gamma is %g, but it must be in (0, 1]", cfg.gamma);
  }
  return Status::ok();
}

// ---- CSV import helpers -----------------------------------------------------

// Fewest actions that turn pose (0, 0, d0) into (dx, dy, d1) on an open
// floor without walls, for |dx|, |dy| <= kDatasetStepsMax. A row's real
// action count is at least this (walls only add actions), which is how the
// importer recovers `steps` (docs/dataset_format.md).
constexpr int kReach = kDatasetStepsMax;
constexpr int kSpan = 2 * kReach + 1;
constexpr uint8_t kUnreached = 255;

struct MinimumActions {
  uint8_t count[kNumDirections][kSpan][kSpan][kNumDirections];
};

void compute_minimum_actions(MinimumActions* table) {
  std::memset(table, kUnreached, sizeof(*table));
  constexpr int32_t move_x[kNumDirections] = {1, 0, -1, 0};
  constexpr int32_t move_y[kNumDirections] = {0, 1, 0, -1};
  struct Pose {
    int8_t x, y, dir;
  };
  Pose queue[kSpan * kSpan * kNumDirections];
  for (int d0 = 0; d0 < kNumDirections; ++d0) {
    auto& count = table->count[d0];
    int head = 0, tail = 0;
    count[kReach][kReach][d0] = 0;
    queue[tail++] = Pose{0, 0, (int8_t)d0};
    while (head < tail) {
      const Pose p = queue[head++];
      const uint8_t here = count[p.y + kReach][p.x + kReach][p.dir];
      if (here == kReach) continue;
      const Pose successors[3] = {Pose{p.x, p.y, (int8_t)((p.dir + 3) & 3)}, Pose{p.x, p.y, (int8_t)((p.dir + 1) & 3)},
                                  Pose{(int8_t)(p.x + move_x[p.dir]), (int8_t)(p.y + move_y[p.dir]), p.dir}};
      for (const Pose& s : successors) {
        if (s.x < -kReach || s.x > kReach || s.y < -kReach || s.y > kReach) continue;
        uint8_t& slot = count[s.y + kReach][s.x + kReach][s.dir];
        if (slot != kUnreached) continue;
        slot = (uint8_t)(here + 1);
        queue[tail++] = s;
      }
    }
  }
}

// Parses one number filling the whole field [begin, end).
bool parse_float_field(const char* begin, const char* end, float* out) {
  if (begin == end) return false;
  char buffer[64];
  const size_t length = (size_t)(end - begin);
  if (length >= sizeof(buffer)) return false;
  std::memcpy(buffer, begin, length);
  buffer[length] = '\0';
  char* parsed_end = nullptr;
  errno = 0;
  const float value = std::strtof(buffer, &parsed_end);
  if (parsed_end != buffer + length || errno == ERANGE || !std::isfinite(value)) return false;
  *out = value;
  return true;
}

// The field starting at `begin` (up to ',' or the end) reads as a number that
// is not finite ("nan", "inf", "1e999"), for a message that says so.
bool field_is_non_finite_number(const char* begin) {
  const char* end = std::strchr(begin, ',');
  if (!end) end = begin + std::strlen(begin);
  char buffer[64];
  const size_t length = (size_t)(end - begin);
  if (length == 0 || length >= sizeof(buffer)) return false;
  std::memcpy(buffer, begin, length);
  buffer[length] = '\0';
  char* parsed_end = nullptr;
  const double value = std::strtod(buffer, &parsed_end);
  return parsed_end == buffer + length && (!std::isfinite(value) || !std::isfinite((float)value));
}

bool is_integer_in(float value, int lowest, int highest) {
  return value == std::floor(value) && value >= (float)lowest && value <= (float)highest;
}

}  // namespace

int64_t dataset_capacity_bound(const Layout& layout, const DatasetConfig& cfg) {
  MAORL_ASSERT(cfg.n_step >= 1 && cfg.n_step <= kDatasetStepsMax);
  const int64_t start_cells = (int64_t)floor_cell_count(layout) + (cfg.goal_start_rows ? 1 : 0);
  return start_cells * kNumDirections * power_of_three(cfg.n_step);
}

int64_t dataset_plan_bytes_for_rows(int64_t rows) {
  Dataset d;
  int64_t bytes = 0;
  (void)carve_rows(nullptr, rows, &d, &bytes);
  return bytes;
}

int64_t dataset_scratch_plan_bytes(const DatasetConfig& cfg) {
  return cfg.deduplicate ? align_up(dedupe_slot_count(cfg.n_step) * (int64_t)sizeof(int64_t), kArenaAlignment) : 0;
}

int64_t dataset_plan_bytes(const Layout& layout, const DatasetConfig& cfg) {
  return dataset_plan_bytes_for_rows(dataset_capacity_bound(layout, cfg)) + dataset_scratch_plan_bytes(cfg);
}

// Listing D.1, with two departures (docs/decisions.md D5, D6): a sequence whose end
// is lava is dropped unless include_lava_actions (the fork skipped the lava
// step and went on), and `done` is set exactly when the sequence terminated
// (the fork cleared it on the last step of multi-step sequences, kept as
// bootstrap_last_step; its start cells include the goal, goal_start_rows).
namespace {

// One action sequence from a start pose rolled through the true GridWorld.
struct SequenceOutcome {
  int32_t first_action = -1;
  int32_t x, y, dir;  // where it ended
  double reward_sum = 0.0;
  int32_t steps = 0;
  TerminalReason reason = TerminalReason::None;
};

// Action i of the sequence is digit i of `sequence` in base 3, most
// significant first, so rows follow lexicographic order.
SequenceOutcome roll_sequence(const GridWorldConfig& env, const DatasetConfig& cfg, int32_t x, int32_t y, int32_t dir,
                              int64_t sequence, int64_t sequence_count) {
  SequenceOutcome o;
  int64_t place = sequence_count / 3;
  o.x = x;
  o.y = y;
  o.dir = dir;
  double discount = 1.0;
  for (int32_t i = 0; i < cfg.n_step; ++i) {
    const int32_t action = (int32_t)((sequence / place) % 3);
    place /= 3;
    if (i == 0) o.first_action = action;
    const CellTransition t = gridworld_transition(env, o.x, o.y, o.dir, action);
    o.reward_sum += discount * t.reward;  // Appendix D: sum of gamma^i r_i
    discount *= cfg.gamma;
    ++o.steps;
    o.x = t.x;
    o.y = t.y;
    o.dir = t.dir;
    if (t.terminal) {
      o.reason = t.reason;
      break;
    }
  }
  return o;
}

// Writes the outcome as row d.count (not yet counted).
void write_sequence_row(const DatasetConfig& cfg, int32_t x, int32_t y, int32_t dir, const SequenceOutcome& o,
                        Dataset& d) {
  const int64_t row = d.count;
  MAORL_ASSERT(row < d.capacity);
  state_vector(x, y, dir, d.state + kStateDim * row);
  d.action[row] = o.first_action;
  d.reward[row] = (float)o.reward_sum;
  state_vector(o.x, o.y, o.dir, d.next_state + kStateDim * row);
  const bool bootstraps = cfg.bootstrap_last_step && cfg.n_step > 1 && o.steps == cfg.n_step;
  d.done[row] = o.reason != TerminalReason::None && !bootstraps;
  d.steps[row] = o.steps;
  d.end_reason[row] = (uint8_t)o.reason;
}

// The first row of an outcome claims a slot; a later identical row is not
// counted, so the next row overwrites its storage. True if row is new.
bool claim_outcome_slot(const Dataset& d, int64_t row, int64_t* slots, int64_t slot_count) {
  int64_t slot = (int64_t)(outcome_hash(d, row) & (uint64_t)(slot_count - 1));
  while (slots[slot] >= 0) {
    if (same_outcome(d, slots[slot], row)) return false;
    slot = (slot + 1) & (slot_count - 1);
  }
  slots[slot] = row;
  return true;
}

}  // namespace

Status generate_dataset(const GridWorldConfig& env, const DatasetConfig& cfg, Arena& arena, Dataset* out) {
  MAORL_TRY(check_config(cfg));
  Dataset d;
  MAORL_TRY(allocate_rows(arena, dataset_capacity_bound(env.layout, cfg), &d).with_context("offline dataset"));

  ScratchFrame frame(arena);
  const int64_t slot_count = dedupe_slot_count(cfg.n_step);
  int64_t* slots = nullptr;  // row index, or -1 for an empty slot
  if (cfg.deduplicate) MAORL_TRY(arena.allocate(slot_count, &slots).with_context("offline dataset de-duplication"));

  const int64_t sequence_count = power_of_three(cfg.n_step);
  const Layout& layout = env.layout;
  for (int32_t y = 0; y < kGridSize; ++y) {
    for (int32_t x = 0; x < kGridSize; ++x) {
      const bool goal_start = cfg.goal_start_rows && layout.at(x, y) == Cell::Goal;
      if (layout.at(x, y) != Cell::Floor && !goal_start) continue;
      if (cfg.exclude_lava_neighbours && next_to_lava(layout, x, y)) continue;
      for (int32_t dir = 0; dir < kNumDirections; ++dir) {
        if (cfg.deduplicate) {
          for (int64_t i = 0; i < slot_count; ++i) slots[i] = -1;
        }
        for (int64_t sequence = 0; sequence < sequence_count; ++sequence) {
          const SequenceOutcome o = roll_sequence(env, cfg, x, y, dir, sequence, sequence_count);
          if (o.reason == TerminalReason::Lava && !cfg.include_lava_actions) continue;
          write_sequence_row(cfg, x, y, dir, o, d);
          if (cfg.deduplicate && !claim_outcome_slot(d, d.count, slots, slot_count)) continue;
          d.count += 1;
        }
      }
    }
  }
  *out = d;
  return Status::ok();
}

Status dataset_allocate(Arena& arena, int64_t rows, Dataset* out) { return allocate_rows(arena, rows, out); }

// The inference of read_dataset_csv, row by row (the CSV reader keeps its
// own copy inline so that its refusals name the line; tests compare both).
Status dataset_infer_steps_and_reasons(Dataset* dataset, const char* source) {
  Dataset& d = *dataset;
  MinimumActions minimum;
  compute_minimum_actions(&minimum);
  int32_t n_step_inferred = 1;
  for (int64_t row = 0; row < d.count; ++row) {
    const float* s = d.state + kStateDim * row;
    const float* ns = d.next_state + kStateDim * row;
    const bool poses = is_integer_in(s[0], -10, 10) && is_integer_in(s[1], -10, 10) && is_integer_in(s[2], -1, 2) &&
                       is_integer_in(ns[0], -10, 10) && is_integer_in(ns[1], -10, 10) && is_integer_in(ns[2], -1, 2);
    if (!poses) return Status::error("%s, row %lld: a state is not a grid pose", source, (long long)row + 1);
    const bool done = d.done[row] != 0;
    d.end_reason[row] = (uint8_t)(!done ? TerminalReason::None
                                        : d.reward[row] > 0.0f ? TerminalReason::Goal : TerminalReason::Lava);
    const int dx = (int)(ns[0] - s[0]);
    const int dy = (int)(ns[1] - s[1]);
    int32_t least = kDatasetStepsMax + 1;
    if (dx >= -kReach && dx <= kReach && dy >= -kReach && dy <= kReach) {
      const uint8_t value = minimum.count[(int)s[2] + 1][dy + kReach][dx + kReach][(int)ns[2] + 1];
      if (value != kUnreached) least = value;
    }
    if (least > kDatasetStepsMax) {
      return Status::error("%s, row %lld: the pose change needs more than %d actions", source, (long long)row + 1,
                           kDatasetStepsMax);
    }
    d.steps[row] = least < 1 ? 1 : least;
    if (!done && least > n_step_inferred) n_step_inferred = least;
  }
  for (int64_t row = 0; row < d.count; ++row) {
    if (!d.done[row]) d.steps[row] = n_step_inferred;
  }
  return Status::ok();
}

// ---- a learned model's one-step data from a file ---------------------------

namespace {

// Keys of the de-duplication chains: one per (lattice pose, action).
constexpr int64_t kPoseActionKeys = (int64_t)kGridSize * kGridSize * kNumDirections * kNumActions;

void copy_row(Dataset& d, int64_t from, int64_t to) {
  std::memcpy(d.state + kStateDim * to, d.state + kStateDim * from, sizeof(float) * kStateDim);
  std::memcpy(d.next_state + kStateDim * to, d.next_state + kStateDim * from, sizeof(float) * kStateDim);
  d.action[to] = d.action[from];
  d.reward[to] = d.reward[from];
  d.done[to] = d.done[from];
  d.steps[to] = d.steps[from];
  d.end_reason[to] = d.end_reason[from];
}

bool same_row(const Dataset& d, int64_t i, int64_t j) {
  return float_bits(d.state[3 * i]) == float_bits(d.state[3 * j]) &&
         float_bits(d.state[3 * i + 1]) == float_bits(d.state[3 * j + 1]) &&
         float_bits(d.state[3 * i + 2]) == float_bits(d.state[3 * j + 2]) && same_outcome(d, i, j);
}

// The chain heads (one per key) and the links (one per row), planned and
// carved by one list (docs/decisions.md D48).
Status carve_dedupe_scratch(Arena* arena, int64_t rows, int64_t** head, int64_t** next, int64_t* bytes) {
  MAORL_TRY(carve(arena, kPoseActionKeys, head, bytes));
  return carve(arena, rows, next, bytes);
}

}  // namespace

void dataset_drop_lava_rows(Dataset* dataset) {
  Dataset& d = *dataset;
  int64_t kept = 0;
  for (int64_t i = 0; i < d.count; ++i) {
    if (d.end_reason[i] == (uint8_t)TerminalReason::Lava) continue;
    if (kept != i) copy_row(d, i, kept);
    ++kept;
  }
  d.count = kept;
}

int64_t dataset_deduplicate_scratch_bytes(int64_t rows) {
  int64_t bytes = 0;
  int64_t* head = nullptr;
  int64_t* next = nullptr;
  (void)carve_dedupe_scratch(nullptr, rows, &head, &next, &bytes);
  return bytes;
}

Status dataset_deduplicate(Dataset* dataset, Arena& arena) {
  Dataset& d = *dataset;
  ScratchFrame frame(arena);
  int64_t* head = nullptr;  // per key: the last kept row with that (s, a), or -1
  int64_t* next = nullptr;  // per kept row: the previous kept row with its key, or -1
  int64_t bytes = 0;
  MAORL_TRY(carve_dedupe_scratch(&arena, d.count, &head, &next, &bytes).with_context("de-duplicating the dataset"));
  for (int64_t k = 0; k < kPoseActionKeys; ++k) head[k] = -1;
  int64_t kept = 0;
  for (int64_t i = 0; i < d.count; ++i) {
    const float* s = d.state + kStateDim * i;
    if (!is_integer_in(s[0], -10, 10) || !is_integer_in(s[1], -10, 10) || !is_integer_in(s[2], -1, 2) ||
        d.action[i] < 0 || d.action[i] >= kNumActions) {
      return Status::error("de-duplicating the dataset: row %lld is not a grid pose and action", (long long)i + 1);
    }
    const int64_t key = ((((int64_t)s[1] + 10) * kGridSize + ((int64_t)s[0] + 10)) * kNumDirections + ((int64_t)s[2] + 1)) *
                            kNumActions + d.action[i];
    bool seen = false;
    for (int64_t j = head[key]; j >= 0 && !seen; j = next[j]) seen = same_row(d, j, i);
    if (seen) continue;
    if (kept != i) copy_row(d, i, kept);
    next[kept] = head[key];
    head[key] = kept;
    ++kept;
  }
  d.count = kept;
  return Status::ok();
}

// One row starting at step t of an episode ending before step `end`: false
// when the window reaches `end` before rows_steps steps without terminating.
static bool episode_row(const EpisodeView& v, int64_t first_observation, int64_t t, int64_t end, int32_t rows_steps,
                        double gamma, float* reward, int64_t* next_observation, bool* done) {
  double sum = 0.0;
  double discount = 1.0;
  for (int32_t i = 0; i < rows_steps; ++i) {
    const int64_t step = t + i;
    if (step >= end) return false;
    sum += discount * v.rewards[step];  // Appendix D: sum of gamma^i r_i
    discount *= gamma;
    if (v.terminations[step] != 0 || i == rows_steps - 1) {
      *reward = (float)sum;
      *next_observation = first_observation + (step + 1 - t);
      *done = v.terminations[step] != 0;
      return true;
    }
  }
  return false;
}

int64_t dataset_rows_from_episodes_count(const EpisodeView& v, int32_t rows_steps) {
  int64_t rows = 0;
  for (int64_t e = 0; e < v.episodes; ++e) {
    for (int64_t t = v.offset[e]; t < v.offset[e + 1]; ++t) {
      float reward;
      int64_t next;
      bool done;
      rows += episode_row(v, 0, t, v.offset[e + 1], rows_steps, 1.0, &reward, &next, &done);
    }
  }
  return rows;
}

Status dataset_from_episodes(const EpisodeView& v, int32_t rows_steps, double gamma, const char* source, Arena& arena,
                             Dataset* out) {
  if (rows_steps < 1 || rows_steps > kDatasetStepsMax) {
    return Status::error("%s: %d actions per row is outside 1..%d", source, rows_steps, kDatasetStepsMax);
  }
  Dataset d;
  MAORL_TRY(allocate_rows(arena, dataset_rows_from_episodes_count(v, rows_steps), &d).with_context("%s", source));
  for (int64_t e = 0; e < v.episodes; ++e) {
    const int64_t begin = v.offset[e];
    const int64_t end = v.offset[e + 1];
    for (int64_t t = begin; t < end; ++t) {
      // Observation of step t is at index t + e (each episode has one extra).
      const int64_t observation = t + e;
      float reward;
      int64_t next;
      bool done;
      if (!episode_row(v, observation, t, end, rows_steps, gamma, &reward, &next, &done)) continue;
      const int64_t row = d.count++;
      std::memcpy(d.state + kStateDim * row, v.observations + kStateDim * observation, sizeof(float) * kStateDim);
      std::memcpy(d.next_state + kStateDim * row, v.observations + kStateDim * next, sizeof(float) * kStateDim);
      d.action[row] = v.actions[t];
      d.reward[row] = reward;
      d.done[row] = done;
    }
  }
  MAORL_TRY(dataset_infer_steps_and_reasons(&d, source));
  *out = d;
  return Status::ok();
}

DatasetCounts dataset_counts(const Dataset& d) {
  DatasetCounts counts{d.count, 0, 0, 0};
  for (int64_t i = 0; i < d.count; ++i) {
    counts.terminal += d.done[i] != 0;
    counts.lava += d.done[i] != 0 && d.end_reason[i] == (uint8_t)TerminalReason::Lava;
    counts.goal += d.done[i] != 0 && d.end_reason[i] == (uint8_t)TerminalReason::Goal;
  }
  return counts;
}

int format_float_exact(float value, char* out, size_t capacity) {
  // The shortest of %.6g .. %.9g that reads back to the same bits; %.9g
  // always does for a finite float.
  int length = 0;
  for (int digits = 6; digits <= 9; ++digits) {
    length = std::snprintf(out, capacity, "%.*g", digits, (double)value);
    if (std::strtof(out, nullptr) == value) break;
  }
  return length;
}

Status write_dataset_csv(const Dataset& d, const char* path) {
  char temporary_path[4096];
  if (std::snprintf(temporary_path, sizeof(temporary_path), "%s.tmp", path) >= (int)sizeof(temporary_path)) {
    return Status::error("dataset path '%s' is too long", path);
  }
  std::FILE* file = std::fopen(temporary_path, "wb");
  if (!file) return Status::error("cannot create '%s': %s", temporary_path, std::strerror(errno));
  std::fprintf(file, "%s\n", kCsvHeader);
  for (int64_t i = 0; i < d.count; ++i) {
    const float* s = d.state + kStateDim * i;
    const float* ns = d.next_state + kStateDim * i;
    // Every number reads back to the same float (docs/dataset_format.md).
    char text[kStateDim * 2 + 1][32];
    for (int k = 0; k < kStateDim; ++k) {
      format_float_exact(s[k], text[k], sizeof(text[k]));
      format_float_exact(ns[k], text[kStateDim + k], sizeof(text[kStateDim + k]));
    }
    format_float_exact(d.reward[i], text[2 * kStateDim], sizeof(text[2 * kStateDim]));
    std::fprintf(file, "%s,%s,%s,%d,%s,%s,%s,%s,%d\n", text[0], text[1], text[2], d.action[i], text[6], text[3],
                 text[4], text[5], (int)d.done[i]);
  }
  // Flushed to the disk before the rename, so the name never points at a
  // file whose data is still in flight.
  const bool write_failed = std::fflush(file) != 0 || std::ferror(file) != 0 || ::fsync(fileno(file)) != 0;
  const bool close_failed = std::fclose(file) != 0;
  if (write_failed || close_failed) {
    std::remove(temporary_path);
    return Status::error("writing '%s' failed (disk full?); '%s' was left unchanged", temporary_path, path);
  }
  if (std::rename(temporary_path, path) != 0) {
    const int error_number = errno;
    std::remove(temporary_path);
    return Status::error("cannot rename '%s' to '%s': %s", temporary_path, path, std::strerror(error_number));
  }
  return Status::ok();
}

Status count_dataset_csv_rows(const char* path, int64_t* rows) {
  std::FILE* file = std::fopen(path, "rb");
  if (!file) return Status::error("cannot open dataset '%s': %s", path, std::strerror(errno));
  char buffer[65536];
  int64_t lines = 0;
  bool last_was_newline = true;
  size_t got;
  while ((got = std::fread(buffer, 1, sizeof(buffer), file)) > 0) {
    for (size_t i = 0; i < got; ++i) lines += buffer[i] == '\n';
    last_was_newline = buffer[got - 1] == '\n';
  }
  const bool read_failed = std::ferror(file) != 0;
  std::fclose(file);
  if (read_failed) return Status::error("cannot read dataset '%s'", path);
  if (!last_was_newline) ++lines;  // an unterminated last line still counts (the reader refuses it)
  if (lines == 0) return Status::error("dataset '%s', line 1: the file is empty, expected the header '%s'", path, kCsvHeader);
  *rows = lines - 1;
  return Status::ok();
}

Status read_dataset_csv(const char* path, Arena& arena, Dataset* out) {
  return read_dataset_csv(path, arena, out, DatasetReadOptions());
}

namespace {

// Reads a dataset CSV line by line: each line without its newline; refuses a
// line without one (the file was cut off) and over-long lines.
struct CsvLineReader {
  const char* path;
  std::FILE* file;
  char line[kCsvLineBytesMax + 2];
  int64_t line_number = 0;

  bool read(Status* status) {
    ++line_number;
    if (!std::fgets(line, sizeof(line), file)) {
      *status = Status::error("dataset '%s', line %lld: missing (the file changed while it was read?)", path,
                              (long long)line_number);
      return false;
    }
    size_t length = std::strlen(line);
    if (length == 0 || line[length - 1] != '\n') {
      *status = length > kCsvLineBytesMax
                    ? Status::error("dataset '%s', line %lld: longer than %d characters", path,
                                    (long long)line_number, kCsvLineBytesMax)
                    : Status::error("dataset '%s', line %lld: the line does not end with a newline; the file is truncated",
                                    path, (long long)line_number);
      return false;
    }
    line[--length] = '\0';
    if (length > 0 && line[length - 1] == '\r') line[--length] = '\0';
    return true;
  }
};

// The kCsvColumns numbers of one line.
Status parse_csv_fields(const CsvLineReader& in, float field[kCsvColumns]) {
  const char* begin = in.line;
  int column = 0;
  bool parsed = true;
  while (parsed) {
    const char* end = std::strchr(begin, ',');
    if (!end) end = begin + std::strlen(begin);
    if (column == kCsvColumns || !parse_float_field(begin, end, &field[column])) {
      parsed = false;
      break;
    }
    ++column;
    if (*end == '\0') break;
    begin = end + 1;
  }
  if (!parsed && column < kCsvColumns && field_is_non_finite_number(begin)) {
    return Status::error("dataset '%s', line %lld, column %d: expected a number, got a non-finite value (NaN and infinity are refused)",
                         in.path, (long long)in.line_number, column + 1);
  }
  if (!parsed || column != kCsvColumns) {
    return column >= kCsvColumns
               ? Status::error("dataset '%s', line %lld: more than %d columns", in.path, (long long)in.line_number,
                               kCsvColumns)
               : Status::error("dataset '%s', line %lld, column %d: expected a number (a row has %d numbers: %s)",
                               in.path, (long long)in.line_number, column + 1, kCsvColumns, kCsvHeader);
  }
  return Status::ok();
}

// The row's poses, action and done flag; *on_lattice says whether both
// states are grid poses (required unless options.require_grid_poses is off).
Status check_csv_row(const CsvLineReader& in, const float field[kCsvColumns], const DatasetReadOptions& options,
                     bool* on_lattice) {
  *on_lattice = is_integer_in(field[0], -10, 10) && is_integer_in(field[1], -10, 10) &&
                is_integer_in(field[2], -1, 2) && is_integer_in(field[5], -10, 10) &&
                is_integer_in(field[6], -10, 10) && is_integer_in(field[7], -1, 2);
  if (!*on_lattice && options.require_grid_poses) {
    return Status::error("dataset '%s', line %lld: a state is not a grid pose (x - 10 and y - 10 must be integers in -10..10, dir - 1 an integer in -1..2)",
                         in.path, (long long)in.line_number);
  }
  if (!is_integer_in(field[3], 0, kNumActions - 1)) {
    return Status::error("dataset '%s', line %lld: action %g is not 0, 1 or 2", in.path, (long long)in.line_number,
                         (double)field[3]);
  }
  if (field[8] != 0.0f && field[8] != 1.0f) {
    return Status::error("dataset '%s', line %lld: done is %g, expected 0 or 1", in.path, (long long)in.line_number,
                         (double)field[8]);
  }
  return Status::ok();
}

// Stores one checked row; for a grid row also its action count, the fewest
// actions explaining the pose change (walls can only add actions).
Status store_csv_row(const CsvLineReader& in, const float field[kCsvColumns], bool on_lattice,
                     const MinimumActions& minimum, int64_t row, Dataset& d, int32_t* n_step_inferred) {
  for (int k = 0; k < kStateDim; ++k) {
    d.state[kStateDim * row + k] = field[k];
    d.next_state[kStateDim * row + k] = field[5 + k];
  }
  d.action[row] = (int32_t)field[3];
  d.reward[row] = field[4];
  const bool done = field[8] == 1.0f;
  d.done[row] = done;
  // A terminal row ended on the goal when its discounted reward is positive
  // and on lava otherwise (docs/dataset_format.md).
  d.end_reason[row] = (uint8_t)(!done ? TerminalReason::None
                                      : field[4] > 0.0f ? TerminalReason::Goal : TerminalReason::Lava);
  if (!on_lattice) {
    d.steps[row] = 1;  // off-lattice: no pose change to count actions for
    d.count = row + 1;
    return Status::ok();
  }
  const int dx = (int)(field[5] - field[0]);
  const int dy = (int)(field[6] - field[1]);
  const int d0 = (int)field[2] + 1;
  const int d1 = (int)field[7] + 1;
  int32_t least = kDatasetStepsMax + 1;
  if (dx >= -kReach && dx <= kReach && dy >= -kReach && dy <= kReach) {
    const uint8_t value = minimum.count[d0][dy + kReach][dx + kReach][d1];
    if (value != kUnreached) least = value;
  }
  if (least > kDatasetStepsMax) {
    return Status::error("dataset '%s', line %lld: the pose change needs more than %d actions", in.path,
                         (long long)in.line_number, kDatasetStepsMax);
  }
  d.steps[row] = least < 1 ? 1 : least;
  if (!done && least > *n_step_inferred) *n_step_inferred = least;
  d.count = row + 1;
  return Status::ok();
}

// The header, the rows' arena and every row, in file order.
Status read_csv_rows(CsvLineReader& in, int64_t rows, Arena& arena, const DatasetReadOptions& options, Dataset* out) {
  Status status;
  if (!in.read(&status)) return status;
  if (std::strcmp(in.line, kCsvHeader) != 0) {
    return Status::error("dataset '%s', line 1: header is '%.60s', expected '%s'", in.path, in.line, kCsvHeader);
  }
  Dataset d;
  MAORL_TRY(allocate_rows(arena, rows, &d).with_context("dataset '%s'", in.path));
  MinimumActions minimum;
  compute_minimum_actions(&minimum);
  int32_t n_step_inferred = 1;
  for (int64_t row = 0; row < rows; ++row) {
    if (!in.read(&status)) return status;
    float field[kCsvColumns];
    bool on_lattice = false;
    MAORL_TRY(parse_csv_fields(in, field));
    MAORL_TRY(check_csv_row(in, field, options, &on_lattice));
    MAORL_TRY(store_csv_row(in, field, on_lattice, minimum, row, d, &n_step_inferred));
  }
  // Every non-terminal row of an n-step dataset executed all n actions, so
  // they all bootstrap with gamma^n, n being the longest action count any
  // non-terminal row needs.
  for (int64_t row = 0; row < d.count; ++row) {
    if (!d.done[row]) d.steps[row] = n_step_inferred;
  }
  *out = d;
  return Status::ok();
}

}  // namespace

Status read_dataset_csv(const char* path, Arena& arena, Dataset* out, const DatasetReadOptions& options) {
  int64_t rows = 0;
  MAORL_TRY(count_dataset_csv_rows(path, &rows));
  CsvLineReader in;
  in.path = path;
  in.file = std::fopen(path, "rb");
  if (!in.file) return Status::error("cannot open dataset '%s': %s", path, std::strerror(errno));
  const Status status = read_csv_rows(in, rows, arena, options, out);
  std::fclose(in.file);
  return status;
}

void hash_dataset_transitions(Hasher& hasher, const Dataset& d) {
  const size_t n = (size_t)d.count;
  hasher.update_value(d.count);
  hasher.update(d.state, n * kStateDim * sizeof(float));
  hasher.update(d.action, n * sizeof(int32_t));
  hasher.update(d.reward, n * sizeof(float));
  hasher.update(d.next_state, n * kStateDim * sizeof(float));
  hasher.update(d.done, n);
}

}  // namespace maorl
