#include <gtest/gtest.h>

#include "core/rng.h"

namespace maorl {
namespace {

// Reference outputs of the xoshiro256** 1.0 reference C implementation for
// the state {1, 2, 3, 4}.
TEST(Rng, XoshiroMatchesReferenceVector) {
  Rng rng;
  rng.s[0] = 1;
  rng.s[1] = 2;
  rng.s[2] = 3;
  rng.s[3] = 4;
  const uint64_t expected[] = {11520ULL,
                               0ULL,
                               1509978240ULL,
                               1215971899390074240ULL,
                               1216172134540287360ULL,
                               607988272756665600ULL,
                               16172922978634559625ULL,
                               8476171486693032832ULL,
                               10595114339597558777ULL,
                               2904607092377533576ULL};
  for (uint64_t value : expected) EXPECT_EQ(rng.next_u64(), value);
}

// Reference outputs of Vigna's splitmix64.c seeded with 1234567.
TEST(Rng, SplitMixMatchesReferenceVector) {
  uint64_t state = 1234567;
  const uint64_t expected[] = {6457827717110365317ULL, 3203168211198807973ULL, 9817491932198370423ULL,
                               4593380528125082431ULL, 16408922859458223821ULL};
  for (uint64_t value : expected) EXPECT_EQ(splitmix64_next(&state), value);
}

TEST(Rng, NamedStreamsAreIndependentAndReproducible) {
  Rng a = Rng::from_stream(7, "epsilon");
  Rng b = Rng::from_stream(7, "epsilon");
  Rng c = Rng::from_stream(7, "minibatch");
  Rng d = Rng::from_stream(8, "epsilon");
  const uint64_t va = a.next_u64();
  EXPECT_EQ(va, b.next_u64());
  EXPECT_NE(va, c.next_u64());
  EXPECT_NE(va, d.next_u64());
}

TEST(Rng, UniformIntegerIsInRangeAndUnbiased) {
  Rng rng = Rng::from_seed(42);
  int64_t counts[3] = {0, 0, 0};
  const int draws = 300000;
  for (int i = 0; i < draws; ++i) {
    const uint64_t v = rng.uniform_u64(3);
    ASSERT_LT(v, 3u);
    ++counts[v];
  }
  // Each bucket expects 100000 with standard deviation about 258.
  for (int64_t count : counts) EXPECT_NEAR((double)count, draws / 3.0, 1500.0);
}

TEST(Rng, UniformFloatsAreInUnitInterval) {
  Rng rng = Rng::from_seed(1);
  double sum = 0;
  for (int i = 0; i < 100000; ++i) {
    const float f = rng.uniform_float();
    const double d = rng.uniform_double();
    ASSERT_GE(f, 0.0f);
    ASSERT_LT(f, 1.0f);
    ASSERT_GE(d, 0.0);
    ASSERT_LT(d, 1.0);
    sum += d;
  }
  EXPECT_NEAR(sum / 100000.0, 0.5, 0.01);
}

TEST(Rng, NormalHasUnitMoments) {
  Rng rng = Rng::from_seed(3);
  double sum = 0, sum_sq = 0;
  const int n = 200000;
  for (int i = 0; i < n; ++i) {
    const double x = rng.normal();
    sum += x;
    sum_sq += x * x;
  }
  EXPECT_NEAR(sum / n, 0.0, 0.01);
  EXPECT_NEAR(sum_sq / n, 1.0, 0.02);
}

}  // namespace
}  // namespace maorl
