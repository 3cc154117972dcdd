// libFuzzer target for the dataset CSV reader (env/dataset.h:
// count_dataset_csv_rows + read_dataset_csv). `maorl align` reads both its
// --dataset and its --rollout file with these two functions, so this one
// target covers the dataset file and the rollout file.
//
// The reader takes a path, so every input is written to an anonymous
// in-memory file (memfd) and read through /proc/self/fd/N: nothing touches
// the disk. The arena is sized exactly as the callers size it
// (dataset_plan_bytes_for_rows of the counted rows), so an accepted file that
// writes past its rows fails loudly under AddressSanitizer or the arena.
//
// An accepted file must hold only rows the engine can use: actions 0..2,
// finite rewards, done 0/1, step counts 1..kDatasetStepsMax, grid-pose states.
//
// tests/test_harness_corpus.cpp includes this file with
// MAORL_FUZZ_NO_ENTRY defined and replays tests/corpus/fuzz_dataset_csv/.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sys/mman.h>
#include <unistd.h>

#include "alloc/arena.h"
#include "env/dataset.h"

#include "tests/fuzz/fuzz_check.h"
#include "tests/fuzz/fuzz_memory_file.h"

namespace maorl::fuzz {

// Reads `data` as a dataset CSV the way `maorl align` and `maorl env` do;
// `path_out` (optional) receives the path named in messages.
inline Status fuzz_dataset_csv_one(const uint8_t* data, size_t size, char* path_out = nullptr, size_t path_capacity = 0) {
  MemoryFile file(data, size, "fuzz.csv");
  if (path_out != nullptr) std::snprintf(path_out, path_capacity, "%s", file.path);
  int64_t rows = 0;
  Status status = count_dataset_csv_rows(file.path, &rows);
  if (!status.is_ok()) return status;
  MAORL_FUZZ_CHECK(rows >= 0 && (size_t)rows <= size, "count_dataset_csv_rows counted more rows than bytes");
  Arena arena;
  status = arena.init("fuzz dataset", dataset_plan_bytes_for_rows(rows));
  MAORL_FUZZ_CHECK(status.is_ok(), "the arena for the counted rows could not be reserved");
  // The lenient reader of `maorl align --rollout` (off-lattice states
  // allowed): what it accepts has finite states and valid other columns.
  Arena lenient_arena;
  status = lenient_arena.init("fuzz rollout", dataset_plan_bytes_for_rows(rows));
  MAORL_FUZZ_CHECK(status.is_ok(), "the arena for the counted rows could not be reserved");
  Dataset lenient;
  DatasetReadOptions lenient_options;
  lenient_options.require_grid_poses = false;
  const Status lenient_status = read_dataset_csv(file.path, lenient_arena, &lenient, lenient_options);
  if (lenient_status.is_ok()) {
    MAORL_FUZZ_CHECK(lenient.count == rows, "a leniently accepted file has a different row count than counted");
    for (int64_t i = 0; i < 3 * lenient.count; ++i) {
      MAORL_FUZZ_CHECK(std::isfinite(lenient.state[i]) && std::isfinite(lenient.next_state[i]), "a leniently accepted row has a non-finite state");
    }
    for (int64_t i = 0; i < lenient.count; ++i) {
      MAORL_FUZZ_CHECK(lenient.action[i] >= 0 && lenient.action[i] <= 2, "a leniently accepted row has an invalid action");
      MAORL_FUZZ_CHECK(std::isfinite(lenient.reward[i]) && lenient.done[i] <= 1, "a leniently accepted row has an invalid reward or done");
    }
  }
  Dataset d;
  status = read_dataset_csv(file.path, arena, &d);
  if (!status.is_ok()) return status;
  MAORL_FUZZ_CHECK(lenient_status.is_ok(), "the lenient reader refuses a file the strict reader accepts");
  // A header-only file is a legal empty dataset whose columns are null
  // (a zero-byte arena); memcmp on null is undefined even for zero bytes.
  MAORL_FUZZ_CHECK(d.count == 0 ||
                       (std::memcmp(d.state, lenient.state, (size_t)d.count * 12) == 0 &&
                       std::memcmp(d.next_state, lenient.next_state, (size_t)d.count * 12) == 0 &&
                       std::memcmp(d.action, lenient.action, (size_t)d.count * 4) == 0 &&
                       std::memcmp(d.steps, lenient.steps, (size_t)d.count * 4) == 0),
                   "the lenient reader reads a strictly valid file differently");
  MAORL_FUZZ_CHECK(d.count == rows, "an accepted file has a different row count than counted");
  for (int64_t i = 0; i < d.count; ++i) {
    MAORL_FUZZ_CHECK(is_grid_pose(d.state + 3 * i) && is_grid_pose(d.next_state + 3 * i), "an accepted row has a non-pose state");
    MAORL_FUZZ_CHECK(d.action[i] >= 0 && d.action[i] <= 2, "an accepted row has an invalid action");
    MAORL_FUZZ_CHECK(std::isfinite(d.reward[i]), "an accepted row has a non-finite reward");
    MAORL_FUZZ_CHECK(d.done[i] <= 1, "an accepted row has an invalid done flag");
    MAORL_FUZZ_CHECK(d.steps[i] >= 1 && d.steps[i] <= kDatasetStepsMax, "an accepted row has an invalid step count");
  }
  return status;
}

}  // namespace maorl::fuzz

#ifndef MAORL_FUZZ_NO_ENTRY
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)maorl::fuzz::fuzz_dataset_csv_one(data, size);
  return 0;
}
#endif
