// libFuzzer target for the map-file reader (env/layout.h, parse_layout).
//
// Beyond "no crash, no sanitizer report", every accepted map must satisfy
// the invariants the dynamics rely on (validate_layout) and must survive a
// format -> parse round trip unchanged, so a map the engine accepts is also
// one it can write back (the run folder's copy of the map).
//
// tests/test_harness_corpus.cpp includes this file with
// MAORL_FUZZ_NO_ENTRY defined and replays tests/corpus/fuzz_layout/ through
// fuzz_layout_one on every CI run.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "env/layout.h"

#include "tests/fuzz/fuzz_check.h"

namespace maorl::fuzz {

inline constexpr const char kLayoutSourceName[] = "fuzz.map";

inline Status fuzz_layout_one(const uint8_t* data, size_t size) {
  Layout layout;
  const Status status = parse_layout(reinterpret_cast<const char*>(data), size, kLayoutSourceName, &layout);
  if (!status.is_ok()) return status;
  MAORL_FUZZ_CHECK(validate_layout(layout).is_ok(), "parse_layout accepted a map validate_layout refuses");
  MAORL_FUZZ_CHECK(layout.at(layout.start_x, layout.start_y) == Cell::Floor, "the start cell is not floor");
  MAORL_FUZZ_CHECK(layout.at(layout.goal_x, layout.goal_y) == Cell::Goal, "the goal cell is not goal");

  char text[kLayoutTextCapacity];
  format_layout(layout, text, sizeof(text));
  Layout back;
  const Status again = parse_layout(text, std::strlen(text), kLayoutSourceName, &back);
  MAORL_FUZZ_CHECK(again.is_ok(), "format_layout wrote a map parse_layout refuses");
  MAORL_FUZZ_CHECK(std::memcmp(back.cells, layout.cells, sizeof(layout.cells)) == 0, "round trip changed the cells");
  MAORL_FUZZ_CHECK(back.start_x == layout.start_x && back.start_y == layout.start_y, "round trip moved the start");
  MAORL_FUZZ_CHECK(back.goal_x == layout.goal_x && back.goal_y == layout.goal_y, "round trip moved the goal");
  return status;
}

}  // namespace maorl::fuzz

#ifndef MAORL_FUZZ_NO_ENTRY
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)maorl::fuzz::fuzz_layout_one(data, size);
  return 0;
}
#endif
