// Minari datasets (HDF5) in and out, and the one entry point for "a dataset
// file": the engine's CSV or a Minari file, told apart by the HDF5 signature
// (docs/dataset_format.md "Minari files", docs/decisions.md D52-D54).
//
// The layout is the one Minari 0.5 reads (checked with 0.5.3) and 0.4 reads
// too: DIR/data/main_data.hdf5 with one group episode_<i> per episode holding
// observations (T+1 x 3, float32), actions (T, int64), rewards (T, float64),
// terminations and truncations (T, bool as h5py writes it), the dataset
// attributes on its root group (Minari 0.4), and DIR/data/metadata.json with
// the same metadata (Minari 0.5). The reader takes either: a file without
// the root counts (Minari 0.5's own) is counted from its episode groups.
// All HDF5 calls live in minari.cpp (the C API, which has no exceptions);
// nothing below harness/ includes HDF5.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "alloc/arena.h"
#include "core/status.h"
#include "env/dataset.h"

namespace maorl {

// Episodes in growable storage (harness side); view() gives the env/ view.
struct EpisodeStore {
  std::vector<int64_t> offset{0};
  std::vector<float> observations;
  std::vector<int32_t> actions;
  std::vector<double> rewards;
  std::vector<uint8_t> terminations;
  std::vector<uint8_t> truncations;

  int64_t episodes() const { return (int64_t)offset.size() - 1; }
  int64_t steps() const { return offset.back(); }
  EpisodeView view() const;
};

// The exhaustive dataset's rows as single-step episodes: row i becomes
// episode i with observations (s, s'), its action and reward, terminated =
// done and truncated = !done. Read back with rows_steps = 1 it gives the rows
// again, bit for bit.
void episodes_from_rows(const Dataset& dataset, EpisodeStore* out);

// What a file says about itself beyond the episodes.
struct MinariMetadata {
  std::string dataset_id;      // Minari syntax (namespace/)dataset_name-v(version)
  std::string algorithm_name;  // the behaviour policy, or "exhaustive"
  std::string layout = "v0";   // the GridWorld map (maorl_layout)
  int64_t step_actions = 1;    // actions one stored step spans (maorl_step_actions)
  double gamma = 0.98;         // discount of a multi-action step's reward (maorl_gamma)
  int32_t max_episode_steps = 1764;
};

// Writes out_dir/data/main_data.hdf5 (folders created), through a temporary
// file renamed over the final name, so a failure never leaves a partial file.
Status minari_write(const char* out_dir, const EpisodeStore& episodes, const MinariMetadata& metadata);

// Reads a Minari file (the main_data.hdf5 itself, or a dataset folder
// holding data/main_data.hdf5). Refuses anything outside the layout above
// with one line naming the file, the group and the field; never crashes.
Status minari_read(const char* path, EpisodeStore* out, MinariMetadata* metadata);

// More stored steps than this are refused before anything is allocated
// (a GridWorld dataset of 10 million steps is 30 times the exhaustive one).
inline constexpr int64_t kMinariStepsMax = 10000000;

// ---- dataset files (dataset.path, maorl dataset import) -------------------

// True when `path` is a folder or starts with the HDF5 signature.
bool dataset_file_is_minari(const char* path);

// The rows an n_step learner reads from a dataset file: a CSV as it is (its
// inferred step count must equal n_step), a Minari file converted by
// dataset_from_episodes (rows_steps = 1 when each stored step spans n_step
// actions, n_step when it spans one; anything else is refused).
Status dataset_file_count_rows(const char* path, int32_t n_step, int64_t* rows);
Status dataset_file_read(const char* path, int32_t n_step, double gamma, Arena& arena, Dataset* out);

// The one-step transitions a learned model is fitted on (docs/dataset_format.md
// "The learned model on a dataset file", docs/decisions.md D73): every stored
// step of a Minari file of single-action steps (maorl_step_actions = 1), the
// truncated episodes' last steps included; or every row of a CSV whose rows
// each span one action. Rows that span more actions are refused in one line
// naming the file: they do not record the states in between.
Status dataset_file_count_one_step(const char* path, int64_t* rows);
Status dataset_file_read_one_step(const char* path, Arena& arena, Dataset* out);

}  // namespace maorl
