#include "alloc/heap_counter/heap_counter.h"

#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <new>

// clang spells the sanitizer checks as __has_feature; gcc defines the macros.
#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(memory_sanitizer) || __has_feature(thread_sanitizer)
#define MAORL_HEAP_COUNTER_OFF 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define MAORL_HEAP_COUNTER_OFF 1
#endif

#if defined(MAORL_HEAP_COUNTER_OFF)
// A sanitizer owns malloc and operator new; replacing them would fight its
// interceptors. In sanitizer builds the counter cannot count: it says so, and
// allocations() is -1 so that an unguarded "== 0" check fails rather than
// passing without having counted (the normal build runs the checks).
namespace maorl {
void heap_counter_enable(bool) {}
HeapCounts heap_counter_read() { return HeapCounts{0, 0}; }
bool heap_counter_available() { return false; }
const char* heap_counter_unavailable_reason() {
  return "the heap counter cannot count in a sanitizer build (the sanitizer owns malloc); the normal build runs this check";
}
HeapCounterScope::HeapCounterScope() : start_{0, 0} {}
HeapCounterScope::~HeapCounterScope() {}
int64_t HeapCounterScope::allocations() const { return -1; }
}  // namespace maorl
#else
extern "C" {
void* __libc_malloc(size_t size);
void* __libc_calloc(size_t count, size_t size);
void* __libc_realloc(void* ptr, size_t size);
void* __libc_memalign(size_t alignment, size_t size);
void __libc_free(void* ptr);
}

namespace {
std::atomic<bool> g_enabled{false};
std::atomic<int64_t> g_allocations{0};
std::atomic<int64_t> g_frees{0};

inline void count_allocation() {
  if (g_enabled.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
}
inline void count_free(void* p) {
  if (p != nullptr && g_enabled.load(std::memory_order_relaxed)) g_frees.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

namespace maorl {
void heap_counter_enable(bool on) { g_enabled.store(on); }
HeapCounts heap_counter_read() { return HeapCounts{g_allocations.load(), g_frees.load()}; }

// One malloc/free pair with counting on must move both counts, or these
// wrappers are not the malloc the program calls. The pair is taken back out of
// the counts, so asking never disturbs an open HeapCounterScope.
bool heap_counter_available() {
  static const bool counts = [] {
    const bool was_enabled = g_enabled.load();
    const HeapCounts before = heap_counter_read();
    heap_counter_enable(true);
    static void* volatile probe = nullptr;  // volatile: the pair cannot be elided
    probe = std::malloc(16);
    std::free(probe);
    heap_counter_enable(was_enabled);
    const HeapCounts after = heap_counter_read();
    g_allocations.fetch_sub(after.allocations - before.allocations);
    g_frees.fetch_sub(after.frees - before.frees);
    return after.allocations > before.allocations && after.frees > before.frees;
  }();
  return counts;
}
const char* heap_counter_unavailable_reason() {
  return heap_counter_available() ? "" : "the heap counter does not see a probe allocation (its malloc wrappers are not linked)";
}
HeapCounterScope::HeapCounterScope() : start_{0, 0} {
  (void)heap_counter_available();  // the one-time probe runs before the start is read
  start_ = heap_counter_read();
  heap_counter_enable(true);
}
HeapCounterScope::~HeapCounterScope() { heap_counter_enable(false); }
int64_t HeapCounterScope::allocations() const {
  if (!heap_counter_available()) return -1;
  return heap_counter_read().allocations - start_.allocations;
}
}  // namespace maorl

extern "C" {
void* malloc(size_t size) {
  count_allocation();
  return __libc_malloc(size);
}
void* calloc(size_t count, size_t size) {
  count_allocation();
  return __libc_calloc(count, size);
}
void* realloc(void* ptr, size_t size) {
  count_allocation();
  return __libc_realloc(ptr, size);
}
void* memalign(size_t alignment, size_t size) {
  count_allocation();
  return __libc_memalign(alignment, size);
}
void* aligned_alloc(size_t alignment, size_t size) {
  count_allocation();
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, size_t alignment, size_t size) {
  count_allocation();
  void* p = __libc_memalign(alignment, size);
  if (p == nullptr) return 12;  // ENOMEM
  *out = p;
  return 0;
}
void free(void* ptr) {
  count_free(ptr);
  __libc_free(ptr);
}
}

// operator new/delete route through the counting malloc above, so each C++
// allocation is counted exactly once.
void* operator new(size_t size) {
  void* p = malloc(size == 0 ? 1 : size);
  if (p == nullptr) std::abort();
  return p;
}
void* operator new[](size_t size) { return operator new(size); }
void* operator new(size_t size, const std::nothrow_t&) noexcept { return malloc(size == 0 ? 1 : size); }
void* operator new[](size_t size, const std::nothrow_t&) noexcept { return malloc(size == 0 ? 1 : size); }
void* operator new(size_t size, std::align_val_t alignment) {
  void* p = memalign((size_t)alignment, size == 0 ? 1 : size);
  if (p == nullptr) std::abort();
  return p;
}
void* operator new[](size_t size, std::align_val_t alignment) { return operator new(size, alignment); }
void* operator new(size_t size, std::align_val_t alignment, const std::nothrow_t&) noexcept {
  return memalign((size_t)alignment, size == 0 ? 1 : size);
}
void operator delete(void* p) noexcept { free(p); }
void operator delete[](void* p) noexcept { free(p); }
void operator delete(void* p, size_t) noexcept { free(p); }
void operator delete[](void* p, size_t) noexcept { free(p); }
void operator delete(void* p, std::align_val_t) noexcept { free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { free(p); }
void operator delete(void* p, size_t, std::align_val_t) noexcept { free(p); }
void operator delete[](void* p, size_t, std::align_val_t) noexcept { free(p); }
#endif  // __SANITIZE_ADDRESS__
