// libFuzzer target for the Minari (HDF5) reader (harness/io/minari.h:
// dataset_file_count_rows + dataset_file_read), what `dataset.path`,
// `maorl dataset import` and `maorl dataset info` call on an outside file.
//
// The input goes to a file in /dev/shm (memory; /tmp where it is missing),
// one per process: libhdf5 resolves a path to its real name before opening
// it, and the /proc/self/fd/N link of a memfd has none. Inputs without the HDF5 signature would be
// read as CSV, which fuzz_dataset_csv covers; so the signature is put in
// front of any input that lacks it, and every execution reaches libhdf5.
// Each input is read as n_step 1 and 2. An accepted file must give rows the
// engine can use (grid poses, actions 0..2, finite rewards, done 0/1, step
// counts n_step on non-terminal rows) and as many as counted.
//
// tests/test_harness_corpus.cpp includes this file with MAORL_FUZZ_NO_ENTRY
// defined and replays tests/corpus/fuzz_minari/.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "alloc/arena.h"
#include "harness/io/minari.h"
#include "tests/fuzz/fuzz_check.h"
#include "tests/fuzz/fuzz_memory_file.h"

namespace maorl::fuzz {

struct ShmFile {
  char path[96] = {0};
  ShmFile(const uint8_t* data, size_t size) {
    const char* dir = ::access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
    std::snprintf(path, sizeof(path), "%s/maorl_fuzz_minari_%d.hdf5", dir, (int)::getpid());
    std::FILE* f = std::fopen(path, "wb");
    MAORL_FUZZ_CHECK(f != nullptr, "cannot create the fuzz input file");
    MAORL_FUZZ_CHECK(std::fwrite(data, 1, size, f) == size, "cannot write the fuzz input file");
    std::fclose(f);
  }
  ~ShmFile() { std::remove(path); }
  ShmFile(const ShmFile&) = delete;
  ShmFile& operator=(const ShmFile&) = delete;
};

inline Status fuzz_minari_one(const uint8_t* data, size_t size, char* path_out = nullptr, size_t path_capacity = 0) {
  static const uint8_t kSignature[8] = {0x89, 'H', 'D', 'F', '\r', '\n', 0x1a, '\n'};
  std::vector<uint8_t> bytes;
  if (size < sizeof(kSignature) || std::memcmp(data, kSignature, sizeof(kSignature)) != 0) {
    bytes.assign(kSignature, kSignature + sizeof(kSignature));
  }
  bytes.insert(bytes.end(), data, data + size);
  ShmFile file(bytes.data(), bytes.size());
  if (path_out != nullptr) std::snprintf(path_out, path_capacity, "%s", file.path);
  MAORL_FUZZ_CHECK(dataset_file_is_minari(file.path), "a file starting with the HDF5 signature is not taken for Minari");
  Status last = Status::ok();
  for (int32_t n_step = 1; n_step <= 2; ++n_step) {
    int64_t rows = 0;
    Status status = dataset_file_count_rows(file.path, n_step, &rows);
    if (!status.is_ok()) return status;
    MAORL_FUZZ_CHECK(rows >= 0 && rows <= kMinariStepsMax, "dataset_file_count_rows counted an impossible number of rows");
    Arena arena;
    status = arena.init("fuzz minari", dataset_plan_bytes_for_rows(rows));
    MAORL_FUZZ_CHECK(status.is_ok(), "the arena for the counted rows could not be reserved");
    Dataset d;
    status = dataset_file_read(file.path, n_step, 0.98, arena, &d);
    if (!status.is_ok()) {
      last = status;
      continue;
    }
    MAORL_FUZZ_CHECK(d.count == rows, "an accepted file has a different row count than counted");
    for (int64_t i = 0; i < d.count; ++i) {
      MAORL_FUZZ_CHECK(is_grid_pose(d.state + 3 * i) && is_grid_pose(d.next_state + 3 * i), "an accepted row has a non-pose state");
      MAORL_FUZZ_CHECK(d.action[i] >= 0 && d.action[i] <= 2, "an accepted row has an invalid action");
      MAORL_FUZZ_CHECK(std::isfinite(d.reward[i]), "an accepted row has a non-finite reward");
      MAORL_FUZZ_CHECK(d.done[i] <= 1, "an accepted row has an invalid done flag");
      MAORL_FUZZ_CHECK(d.done[i] != 0 || d.steps[i] == n_step, "an accepted non-terminal row does not span n_step actions");
    }
  }
  return last;
}

}  // namespace maorl::fuzz

#ifndef MAORL_FUZZ_NO_ENTRY
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)maorl::fuzz::fuzz_minari_one(data, size);
  return 0;
}
#endif
