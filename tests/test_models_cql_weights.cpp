// The CQL regulariser's per-row weights (cql.states = missing_actions,
// docs/decisions.md D86): all-ones weights are the unweighted regulariser bit
// for bit; a row of weight 0 adds nothing to the value or the gradient, so
// the weighted regulariser of a batch is the unweighted one of its weight-1
// rows, rescaled to the whole batch's size.
#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "core/rng.h"
#include "models/offline_baselines.h"

namespace maorl {
namespace {

struct Batch {
  std::vector<float> q;
  std::vector<int32_t> action;
};

Batch random_batch(int32_t rows, int32_t actions, uint64_t seed) {
  Rng rng = Rng::from_seed(seed);
  Batch b;
  for (int32_t i = 0; i < rows * actions; ++i) b.q.push_back((float)(4.0 * rng.uniform_double() - 2.0));
  for (int32_t i = 0; i < rows; ++i) b.action.push_back(rng.uniform_int(actions));
  return b;
}

TEST(CqlWeights, OnesAreTheUnweightedRegulariserBitForBit) {
  const Batch b = random_batch(32, 3, 1);
  std::vector<float> grad_plain(b.q.size(), 0.25f), grad_ones(b.q.size(), 0.25f);
  const std::vector<float> ones(32, 1.0f);
  const float plain = cql_regulariser(b.q.data(), b.action.data(), 32, 3, 0.03125f, grad_plain.data());
  const float weighted = cql_regulariser(b.q.data(), b.action.data(), 32, 3, 0.03125f, grad_ones.data(), ones.data());
  EXPECT_EQ(plain, weighted);
  EXPECT_EQ(grad_plain, grad_ones);
}

TEST(CqlWeights, ARowOfWeightZeroAddsNothing) {
  const int32_t rows = 32, actions = 3;
  const Batch b = random_batch(rows, actions, 2);
  std::vector<float> weight(rows);
  Batch kept;  // the weight-1 rows on their own
  for (int32_t i = 0; i < rows; ++i) {
    weight[i] = (i % 3 == 1) ? 0.0f : 1.0f;
    if (weight[i] == 0.0f) continue;
    kept.q.insert(kept.q.end(), b.q.begin() + i * actions, b.q.begin() + (i + 1) * actions);
    kept.action.push_back(b.action[i]);
  }
  const int32_t kept_rows = (int32_t)kept.action.size();
  ASSERT_GT(kept_rows, 0);
  ASSERT_LT(kept_rows, rows);
  const float scale = 0.5f;
  std::vector<float> grad(b.q.size(), 0.0f), kept_grad(kept.q.size(), 0.0f);
  const float weighted = cql_regulariser(b.q.data(), b.action.data(), rows, actions, scale, grad.data(), weight.data());
  const float alone = cql_regulariser(kept.q.data(), kept.action.data(), kept_rows, actions, scale, kept_grad.data());
  // Both are means: over the whole batch with zeros, and over the kept rows.
  EXPECT_NEAR(weighted, alone * (float)kept_rows / (float)rows, 1e-6f);
  for (int32_t i = 0, k = 0; i < rows; ++i) {
    for (int32_t a = 0; a < actions; ++a) {
      if (weight[i] == 0.0f) {
        EXPECT_EQ(grad[i * actions + a], 0.0f) << i;
      } else {
        EXPECT_EQ(grad[i * actions + a], kept_grad[k * actions + a]) << i;
      }
    }
    k += weight[i] != 0.0f ? 1 : 0;
  }
}

}  // namespace
}  // namespace maorl
