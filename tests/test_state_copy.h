// Copies one state table into another of the same sizes, field by field
// through visit(): what a snapshot restore does to the memory, for tests that
// restore in process. Shared by the models/ and align/ tests.
#pragma once

#include <gtest/gtest.h>

#include <cstring>
#include <utility>
#include <vector>

namespace maorl::testing_state {

template <typename State>
void copy_state(const State& from, State& to) {
  std::vector<std::pair<const void*, size_t>> fields;
  from.visit([&](const char*, const auto* ptr, int64_t count) { fields.push_back({ptr, sizeof(*ptr) * (size_t)count}); });
  size_t i = 0;
  to.visit([&](const char*, auto* ptr, int64_t count) {
    ASSERT_LT(i, fields.size());
    ASSERT_EQ(fields[i].second, sizeof(*ptr) * (size_t)count);
    std::memcpy(ptr, fields[i].first, fields[i].second);
    ++i;
  });
  ASSERT_EQ(i, fields.size());
}

}  // namespace maorl::testing_state
