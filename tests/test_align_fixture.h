// An aligner planned and built over given dataset rows in its own arena,
// shared by the align/ tests.
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <vector>

#include "align/aligner.h"

namespace maorl::align_test {

struct Fixture {
  AlignConfig config;
  AlignPlan plan;
  std::unique_ptr<Arena> arena = std::make_unique<Arena>();
  Aligner aligner;
  std::vector<float> rows;
};

inline std::unique_ptr<Fixture> make(const AlignConfig& config, std::vector<float> rows) {
  auto f = std::make_unique<Fixture>();
  f->config = config;
  f->config.dataset_rows = (int64_t)rows.size() / kTransitionWidth;
  f->rows = std::move(rows);
  Status status = aligner_plan(f->config, f->rows.data(), &f->plan);
  EXPECT_TRUE(status.is_ok()) << status.message();
  status = f->arena->init("align-test", f->plan.total_bytes + 4096);
  EXPECT_TRUE(status.is_ok()) << status.message();
  status = aligner_init(f->config, f->plan, f->rows.data(), *f->arena, &f->aligner);
  EXPECT_TRUE(status.is_ok()) << status.message();
  return f;
}

}  // namespace maorl::align_test
