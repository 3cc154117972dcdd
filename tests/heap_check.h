// The zero-allocation check of the tests. Where the heap counter cannot count
// (a sanitizer build) a zero would prove nothing, so the check records a
// skip with the counter's reason instead of a pass; the test's other checks
// still run, and a failure among them still fails the test.
#pragma once

#include <gtest/gtest.h>

#include "alloc/heap_counter/heap_counter.h"

// Use as EXPECT_NO_HEAP_ALLOCATIONS(scope) << "what was measured";
// the skip is recorded from a lambda so that it does not return from the test.
#define EXPECT_NO_HEAP_ALLOCATIONS(scope)                                                        \
  GTEST_AMBIGUOUS_ELSE_BLOCKER_                                                                  \
  if (!::maorl::heap_counter_available())                                                        \
    [] { GTEST_SKIP() << ::maorl::heap_counter_unavailable_reason(); }();                        \
  else                                                                                           \
    EXPECT_EQ((scope).allocations(), 0)
