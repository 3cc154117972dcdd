// Test hook: counts heap allocations made by the current process.
//
// Linking maorl_heap_counter replaces the global operator new/delete family
// and the C malloc family (malloc, calloc, realloc, aligned_alloc,
// posix_memalign, memalign) with counting wrappers over glibc's
// __libc_* entry points. Tests bracket a region with HeapCounterScope and
// assert that allocations() stayed at zero.
#pragma once

#include <cstdint>

namespace maorl {

struct HeapCounts {
  int64_t allocations;
  int64_t frees;
};

void heap_counter_enable(bool on);
// False in AddressSanitizer builds, where counting is disabled.
bool heap_counter_available();
HeapCounts heap_counter_read();

class HeapCounterScope {
 public:
  HeapCounterScope();
  ~HeapCounterScope();
  int64_t allocations() const;

 private:
  HeapCounts start_;
};

}  // namespace maorl
