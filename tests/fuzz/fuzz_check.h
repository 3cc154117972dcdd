// MAORL_FUZZ_CHECK(cond, what): a broken invariant is a bug, not bad input,
// so a fuzz target stops loudly and libFuzzer records the input as a crash.
// The corpus replay test (tests/test_harness_corpus.cpp) defines its own
// version, reporting a test failure, before it includes the targets.
#pragma once

#include <cstdio>
#include <cstdlib>

#ifndef MAORL_FUZZ_CHECK
#define MAORL_FUZZ_CHECK(cond, what)                                   \
  do {                                                                 \
    if (!(cond)) {                                                     \
      std::fprintf(stderr, "fuzz invariant violated: %s\n", what);    \
      std::abort();                                                    \
    }                                                                  \
  } while (0)
#endif
