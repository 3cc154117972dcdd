#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <string>

#include "alloc/arena.h"
#include "alloc/fixed.h"
#include "alloc/heap_counter/heap_counter.h"
#include "heap_check.h"

namespace maorl {
namespace {

TEST(Arena, ExhaustionIsAnErrorNamingTheComponent) {
  Arena arena;
  ASSERT_TRUE(arena.init("replay", 1024).is_ok());
  float* a = nullptr;
  EXPECT_TRUE(arena.allocate(128, &a).is_ok());
  float* b = nullptr;
  Status status = arena.allocate(1024, &b);
  ASSERT_FALSE(status.is_ok());
  EXPECT_EQ(b, nullptr);
  const std::string message = status.message();
  EXPECT_NE(message.find("'replay'"), std::string::npos) << message;
  EXPECT_NE(message.find("4096 bytes"), std::string::npos) << message;
}

TEST(Arena, AllocationsAreAlignedAndZeroed) {
  Arena arena;
  ASSERT_TRUE(arena.init("t", 1 << 16).is_ok());
  for (int i = 1; i < 20; ++i) {
    unsigned char* p = nullptr;
    ASSERT_TRUE(arena.allocate(i * 7, &p).is_ok());
    EXPECT_EQ((reinterpret_cast<uintptr_t>(p) % kArenaAlignment), 0u);
    for (int j = 0; j < i * 7; ++j) ASSERT_EQ(p[j], 0);
    std::memset(p, 0xff, (size_t)(i * 7));
  }
}

TEST(Arena, AZeroBudgetArenaGrantsZeroBytesAndRefusesMore) {
  // An empty dataset plans a zero-byte arena; the sanitizer build caught a
  // memset on its null block (UBSan, HarnessCorpus replay of an empty CSV).
  Arena arena;
  ASSERT_TRUE(arena.init("empty", 0).is_ok());
  float* a = reinterpret_cast<float*>(&arena);
  ASSERT_TRUE(arena.allocate(0, &a).is_ok());
  EXPECT_EQ(a, nullptr);
  EXPECT_EQ(arena.used_bytes(), 0);
  float* b = nullptr;
  EXPECT_FALSE(arena.allocate(1, &b).is_ok());
  EXPECT_EQ(b, nullptr);
}

TEST(Arena, ScratchFrameRewinds) {
  Arena arena;
  ASSERT_TRUE(arena.init("t", 1 << 12).is_ok());
  double* keep = nullptr;
  ASSERT_TRUE(arena.allocate(10, &keep).is_ok());
  const int64_t used = arena.used_bytes();
  {
    ScratchFrame frame(arena);
    double* tmp = nullptr;
    ASSERT_TRUE(arena.allocate(100, &tmp).is_ok());
    EXPECT_GT(arena.used_bytes(), used);
  }
  EXPECT_EQ(arena.used_bytes(), used);
}

TEST(RingBuffer, EvictsOldestFirst) {
  Arena arena;
  ASSERT_TRUE(arena.init("t", 1 << 12).is_ok());
  RingBuffer<int> ring;
  ASSERT_TRUE(ring.init(arena, 3).is_ok());
  int evicted = -1;
  EXPECT_FALSE(ring.push(1, &evicted));
  EXPECT_FALSE(ring.push(2, &evicted));
  EXPECT_FALSE(ring.push(3, &evicted));
  EXPECT_TRUE(ring.push(4, &evicted));
  EXPECT_EQ(evicted, 1);
  EXPECT_EQ(ring.at(0), 2);
  EXPECT_EQ(ring.at(2), 4);
}

// The skip of every zero-allocation check rests on heap_counter_available():
// in the normal build it must say the counter counts, and asking it inside a
// scope must not add to the scope's count.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr bool kSanitizerBuild = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(memory_sanitizer) || __has_feature(thread_sanitizer)
constexpr bool kSanitizerBuild = true;
#else
constexpr bool kSanitizerBuild = false;
#endif
#else
constexpr bool kSanitizerBuild = false;
#endif

TEST(HeapCounter, SaysWhetherItCounts) {
  // Only a sanitizer build may go without counting; anywhere else a counter
  // that cannot count would turn every zero-allocation check into a skip.
  ASSERT_TRUE(kSanitizerBuild || heap_counter_available()) << heap_counter_unavailable_reason();
  if (!heap_counter_available()) {
    EXPECT_STRNE(heap_counter_unavailable_reason(), "");
    HeapCounterScope scope;
    EXPECT_EQ(scope.allocations(), -1);  // an unguarded "== 0" fails here
    GTEST_SKIP() << heap_counter_unavailable_reason();
  }
  EXPECT_STREQ(heap_counter_unavailable_reason(), "");
  HeapCounterScope scope;
  EXPECT_TRUE(heap_counter_available());
  EXPECT_EQ(scope.allocations(), 0);
  static void* volatile block = nullptr;
  block = std::malloc(8);
  std::free(block);
  EXPECT_EQ(scope.allocations(), 1);
}

TEST(HeapCounter, CountsAllocations) {
  if (!heap_counter_available()) GTEST_SKIP() << heap_counter_unavailable_reason();
  HeapCounterScope scope;
  // volatile sinks keep the compiler from eliding the new/delete pairs.
  static std::string* volatile text = nullptr;
  text = new std::string(100, 'x');
  delete text;
  static void* volatile block = nullptr;
  block = std::malloc(10);
  std::free(block);
  static int* volatile numbers = nullptr;
  numbers = new int[7];
  delete[] numbers;
  EXPECT_GE(scope.allocations(), 3);
}

// The pattern every component uses in its step: Eigen Maps over arena memory,
// noalias products, scratch frames. It must not touch the heap.
TEST(HeapCounter, ArenaAndEigenMapLoopDoesNotAllocate) {
  Arena arena;
  ASSERT_TRUE(arena.init("loop", 1 << 20).is_ok());
  float* w = nullptr;
  float* x = nullptr;
  float* y = nullptr;
  ASSERT_TRUE(arena.allocate(64 * 64, &w).is_ok());
  ASSERT_TRUE(arena.allocate(64 * 32, &x).is_ok());
  ASSERT_TRUE(arena.allocate(64 * 32, &y).is_ok());
  for (int i = 0; i < 64 * 64; ++i) w[i] = 0.001f * (float)(i % 17);
  for (int i = 0; i < 64 * 32; ++i) x[i] = 0.01f * (float)(i % 5);
  using Matrix = Eigen::Map<Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic>>;
  HeapCounterScope scope;
  float checksum = 0.0f;
  for (int step = 0; step < 1000; ++step) {
    ScratchFrame frame(arena);
    float* tmp = nullptr;
    MAORL_ASSERT(arena.allocate(64 * 32, &tmp).is_ok());
    Matrix W(w, 64, 64), X(x, 64, 32), Y(y, 64, 32), T(tmp, 64, 32);
    T.noalias() = W * X;
    Y = T.cwiseMax(0.0f);
    checksum += Y.sum();
  }
  EXPECT_NO_HEAP_ALLOCATIONS(scope);
  EXPECT_GT(checksum, 0.0f);
}

}  // namespace
}  // namespace maorl
