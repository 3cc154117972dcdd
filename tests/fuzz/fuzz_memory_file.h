// Shared by the file-reader fuzz targets: an in-memory file named by a
// /proc/self/fd path (nothing touches the disk), and the grid-pose check.
#pragma once

#include <sys/mman.h>
#include <unistd.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>

#include "tests/fuzz/fuzz_check.h"

namespace maorl::fuzz {

// An in-memory file holding `size` bytes, named by a /proc/self/fd path.
struct MemoryFile {
  int fd = -1;
  char path[64] = {0};

  MemoryFile(const uint8_t* data, size_t size, const char* name) {
    fd = memfd_create(name, MFD_CLOEXEC);
    MAORL_FUZZ_CHECK(fd >= 0, "memfd_create failed");
    size_t done = 0;
    while (done < size) {
      const ssize_t n = ::write(fd, data + done, size - done);
      MAORL_FUZZ_CHECK(n > 0, "writing the memfd failed");
      done += (size_t)n;
    }
    std::snprintf(path, sizeof(path), "/proc/self/fd/%d", fd);
  }
  ~MemoryFile() {
    if (fd >= 0) ::close(fd);
  }
  MemoryFile(const MemoryFile&) = delete;
  MemoryFile& operator=(const MemoryFile&) = delete;
};

inline bool is_grid_pose(const float* s) {
  for (int k = 0; k < 3; ++k) {
    if (!std::isfinite(s[k]) || s[k] != std::nearbyint(s[k])) return false;
  }
  return s[0] >= -10 && s[0] <= 10 && s[1] >= -10 && s[1] <= 10 && s[2] >= -1 && s[2] <= 2;
}

}  // namespace maorl::fuzz
