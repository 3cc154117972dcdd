// Test hook: counts heap allocations made by the current process.
//
// Linking maorl_heap_counter replaces the global operator new/delete family
// and the C malloc family (malloc, calloc, realloc, aligned_alloc,
// posix_memalign, memalign) with counting wrappers over glibc's
// __libc_* entry points. Tests bracket a region with HeapCounterScope and
// assert that allocations() stayed at zero.
//
// Where the counter cannot count (a sanitizer build, which owns malloc) a
// zero from allocations() would prove nothing, so tests ask
// heap_counter_available() first and skip with heap_counter_unavailable_reason();
// allocations() then returns -1, so a check that forgot to ask fails
// instead of passing.
#pragma once

#include <cstdint>

namespace maorl {

struct HeapCounts {
  int64_t allocations;
  int64_t frees;
};

void heap_counter_enable(bool on);
// Whether the counter counts: false in sanitizer builds, where the wrappers
// are compiled out, and false if a probe allocation made on the first call is
// not seen (the wrappers were not the ones linked). The probe leaves the
// counts as they were.
bool heap_counter_available();
// Why the counter cannot count, for a test's skip message; "" when it counts.
const char* heap_counter_unavailable_reason();
HeapCounts heap_counter_read();

class HeapCounterScope {
 public:
  HeapCounterScope();
  ~HeapCounterScope();
  // Allocations since construction; -1 when the counter cannot count.
  int64_t allocations() const;

 private:
  HeapCounts start_;
};

}  // namespace maorl
