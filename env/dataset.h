// The offline dataset (docs/decisions.md D5-D8, report §3.1 and
// Appendix D, Listing D.1): every transition an online agent could ever
// experience, generated exhaustively from the true GridWorld.
//
// One row per (floor cell, direction, sequence of n_step actions), in the
// order y, x, dir, action sequence (lexicographic, first action most
// significant). A row stores the first state, the first action, the
// discounted reward sum over the executed actions (gamma^i r_i), the state
// where the sequence ended, and whether it ended by terminating. A sequence
// that terminates early stops there.
//
// The file format (CSV) is documented in docs/dataset_format.md.
#pragma once

#include <cstddef>
#include <cstdint>

#include "alloc/arena.h"
#include "core/hash.h"
#include "core/status.h"
#include "env/gridworld.h"

namespace maorl {

// Sequences longer than this would need 3^n rows per pose; the report uses
// n_step = 2 (Appendix A), and 8 already means 11 million rows on v0.
inline constexpr int32_t kDatasetStepsMax = 8;

struct DatasetConfig {
  int32_t n_step = 2;
  // Keep sequences that end on lava (the naive offline baseline of §6.1.1);
  // the MAORL agent's data excludes them (§5.2.2, §6.1.1).
  bool include_lava_actions = false;
  // Drop start cells 4-adjacent to a lava cell (Listing D.1).
  bool exclude_lava_neighbours = false;
  // Remove rows identical in (s, a, r, s', done), keeping the first.
  bool deduplicate = true;
  double gamma = 0.98;
  // The report author's dataset (Listing D.1), for the naive offline
  // baseline: also enumerate rows that start on the goal cell (its offline
  // cells include the goal; forward moves leave it, rotations stay on it
  // with no reward), and clear `done` when an n-step sequence (n > 1)
  // terminates on its last action, so such rows bootstrap from the
  // terminal state ("if i == len - 1 and n_step > 1: done = False").
  bool goal_start_rows = false;
  bool bootstrap_last_step = false;
};

// Structure of arrays in arena memory; row i is state[3i..3i+2], action[i], ...
struct Dataset {
  int64_t count = 0;
  int64_t capacity = 0;
  float* state = nullptr;        // count * kStateDim, the first state
  int32_t* action = nullptr;     // the first action
  float* reward = nullptr;       // sum_i gamma^i r_i over the executed actions
  float* next_state = nullptr;   // count * kStateDim, the state the sequence ended in
  uint8_t* done = nullptr;       // 1 only when the sequence really terminated (lava or goal)
  int32_t* steps = nullptr;      // actions executed (1..n_step); a bootstrap discounts by gamma^steps
  uint8_t* end_reason = nullptr; // TerminalReason of the end state: None, Goal or Lava
};

// Upper bound on the rows generate_dataset writes: floor cells x 4 x 3^n.
int64_t dataset_capacity_bound(const Layout& layout, const DatasetConfig& cfg);
// Arena bytes a dataset of `rows` rows takes.
int64_t dataset_plan_bytes_for_rows(int64_t rows);
// Arena bytes generate_dataset needs: the rows of the bound and the
// de-duplication scratch, which is released before it returns.
int64_t dataset_plan_bytes(const Layout& layout, const DatasetConfig& cfg);
// The scratch part alone: a caller that allocates more after the dataset
// from the same arena needs only max(scratch, what follows) on top of the rows.
int64_t dataset_scratch_plan_bytes(const DatasetConfig& cfg);

// Generates the dataset from the true dynamics (gridworld_transition).
Status generate_dataset(const GridWorldConfig& env, const DatasetConfig& cfg, Arena& arena, Dataset* out);

struct DatasetCounts {
  int64_t transitions;
  int64_t terminal;  // rows with done = 1
  int64_t lava;      // terminal rows that ended on lava
  int64_t goal;      // terminal rows that ended on the goal
};
DatasetCounts dataset_counts(const Dataset& dataset);

// Prints `value` in the shortest "%.Ng" form (6 <= N <= 9) that reads back
// to the same float, so files are both exact and readable (-0.005, not
// -0.00499999989). Returns the length written.
int format_float_exact(float value, char* out, size_t capacity);

// Writes the CSV of docs/dataset_format.md atomically: a temporary file
// beside `path` is written, flushed and renamed over `path`, so a failure
// never leaves a partial file and never destroys an existing one.
Status write_dataset_csv(const Dataset& dataset, const char* path);

// Counts the data rows of a dataset CSV (so callers can size the arena).
Status count_dataset_csv_rows(const char* path, int64_t* rows);

// Reads a dataset CSV, refusing a malformed or truncated file with an error
// naming the line. The file has no steps or end_reason columns; they are
// inferred as docs/dataset_format.md describes.
Status read_dataset_csv(const char* path, Arena& arena, Dataset* out);

// What a reader of transition rows may accept besides the dataset rules.
struct DatasetReadOptions {
  // false: a state (s or s') may be any finite triple, on the lattice or off
  // it (rollouts of a learned model; `maorl align --rollout`). The action and
  // done columns keep their rules; NaN and infinity stay refused. An
  // off-lattice row does not count when n_step is inferred.
  bool require_grid_poses = true;
};
Status read_dataset_csv(const char* path, Arena& arena, Dataset* out, const DatasetReadOptions& options);

// Carves the arrays of a `rows`-row dataset (count 0) from `arena`.
Status dataset_allocate(Arena& arena, int64_t rows, Dataset* out);

// Sets `steps` and `end_reason` of every row from (s, r, s', done) alone,
// by exactly the rules the CSV importer applies (docs/dataset_format.md "What
// the importer infers"), so a dataset built from another source equals the
// one its CSV reads back as. Every state must be a grid pose. A pose change
// that needs more than kDatasetStepsMax actions is refused, naming `source`
// and the row (1-based).
Status dataset_infer_steps_and_reasons(Dataset* dataset, const char* source);

// ---- a learned model's one-step data from a file (docs/decisions.md D73) ----
//
// The generated one-step data of the learned model has no lava rows and no
// duplicates (§5.2.2, D34); a file's one-step transitions are made the same
// way by these two, in place, keeping the remaining rows in file order.

// Removes the rows that end on lava (end_reason Lava).
void dataset_drop_lava_rows(Dataset* dataset);
// Removes every row identical in (s, a, r, s', done), bit for bit, to an
// earlier row, keeping the first. Every state s must be a grid pose (the
// file readers refuse anything else). The scratch comes from `arena` and is
// released before it returns.
Status dataset_deduplicate(Dataset* dataset, Arena& arena);
// The scratch bytes dataset_deduplicate needs for `rows` rows (the plan).
int64_t dataset_deduplicate_scratch_bytes(int64_t rows);

// ---- episodes (behaviour-policy data, Minari files) -----------------------
//
// Episodes as flat arrays: episode e has steps offset[e] .. offset[e+1]-1 and
// observations offset[e] + e .. offset[e+1] + e (one more than its steps: the
// reset observation first). One stored step spans `step_actions` environment
// actions (1 for real episodes; n for the exhaustive dataset exported as one
// single-step episode per n-step row).
struct EpisodeView {
  int64_t episodes = 0;
  const int64_t* offset = nullptr;        // episodes + 1 entries, offset[0] = 0
  const float* observations = nullptr;    // (offset[episodes] + episodes) * kStateDim
  const int32_t* actions = nullptr;       // offset[episodes]
  const double* rewards = nullptr;        // offset[episodes]
  const uint8_t* terminations = nullptr;  // offset[episodes], 0/1
  const uint8_t* truncations = nullptr;   // offset[episodes], 0/1
};

// The n-step rows of docs/dataset_format.md "Datasets from episodes": from
// every step t, the next `rows_steps` stored steps with their rewards summed
// as sum_i gamma^i r_{t+i}, stopping at a termination (done = 1); a window
// that reaches the end of a truncated episode first has no full bootstrap
// and is dropped. `rows_steps` is n_step for 1-action steps and 1 when every
// stored step already spans n_step actions. steps and end_reason as the CSV
// importer infers them. Counting first sizes the arena.
int64_t dataset_rows_from_episodes_count(const EpisodeView& episodes, int32_t rows_steps);
Status dataset_from_episodes(const EpisodeView& episodes, int32_t rows_steps, double gamma, const char* source,
                             Arena& arena, Dataset* out);

// Feeds the count and the transition fields (state, action, reward,
// next_state, done) of `d`, in that order, to `hasher`: the part of a
// dataset's identity both the engine's dataset hash and the learned model's
// one-step hash cover (callers add their further fields after it).
void hash_dataset_transitions(Hasher& hasher, const Dataset& d);

}  // namespace maorl
