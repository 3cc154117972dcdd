// The offline baselines as agents (harness/agents/agents_baselines.cpp): cql with
// alpha = 0 is the naive offline agent bit for bit, bcq's greedy actions in a
// run respect its threshold, and the behaviour-cloning network is in the
// state hash and the snapshot. Resume and allocation freedom are in
// test_harness_determinism (parameterised over the agents).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "core/snapshot.h"
#include "harness/agents/agents.h"
#include "harness/agents/agents_baselines.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

using testing::make_config;
using testing::make_engine;

// The hash of the engine's state tables without the configuration hash (which
// names the agent and so always differs between two agents).
uint64_t tables_hash(const Engine& e) {
  Hasher hasher;
  hash_state(hasher, e.run);
  hash_state(hasher, e.train_env, "TrainEnv");
  hash_state(hasher, e.eval_env, "EvalEnv");
  hash_state(hasher, e.dqn);
  return hasher.digest();
}

struct EpisodeTrace {
  std::vector<uint64_t> hashes;
  std::vector<double> greedy_returns, losses;
};

EpisodeTrace run_trace(const RunConfig& config) {
  auto engine = make_engine(config);
  EpisodeTrace t;
  EpisodeMetrics m{};
  while (!engine_finished(*engine)) {
    if (engine_step(*engine, &m)) {
      t.hashes.push_back(tables_hash(*engine));
      t.greedy_returns.push_back(m.greedy.episode_return);
      t.losses.push_back(m.mean_loss);
    }
  }
  return t;
}

TEST(Baselines, CqlWithAlphaZeroIsOfflineBitForBit) {
  for (const char* env : {"v0", "v1"}) {
    const EpisodeTrace offline = run_trace(make_config(env, "offline", 2, 3));
    RunConfig cql = make_config(env, "cql", 2, 3);
    cql.cql.alpha = 0.0;
    const EpisodeTrace cql0 = run_trace(cql);
    EXPECT_EQ(cql0.hashes, offline.hashes) << env;
    EXPECT_EQ(cql0.losses, offline.losses) << env;
    EXPECT_EQ(cql0.greedy_returns, offline.greedy_returns) << env;
    // The default alpha = 1 changes the learning.
    const EpisodeTrace cql1 = run_trace(make_config(env, "cql", 2, 3));
    EXPECT_NE(cql1.hashes.back(), offline.hashes.back()) << env;
  }
}

TEST(Baselines, BcqGreedyActionsInARunRespectTheThreshold) {
  // A high threshold, so that the constraint binds in the enumerated dataset
  // (every action appears at every state there, docs/baselines.md).
  RunConfig config = make_config("v0", "bcq", 3, 3);
  config.bcq.threshold = 0.9;
  auto engine = make_engine(config);
  const float log_tau = baselines_bcq_log_threshold(*engine);
  ASSERT_EQ(log_tau, (float)std::log(0.9));
  int states_checked = 0, constrained = 0;
  EpisodeMetrics m{};
  while (!engine_finished(*engine)) {
    if (!engine_step(*engine, &m)) continue;
    const BcState* bc = baselines_bc_state(*engine);
    BcWorkspace* ws = baselines_bc_workspace(*engine);
    ASSERT_NE(bc, nullptr);
    const BcConfig bc_cfg = baselines_bc_config(engine->config, engine->dqn_cfg);
    for (int64_t row = 0; row < engine->dataset.count; row += 7) {
      float* obs = engine->batch.obs;
      std::memcpy(obs, engine->dataset.state + 3 * row, 3 * sizeof(float));
      const int32_t greedy = agent_greedy_action(*engine, obs, engine->batch.q);
      float logits[kNumActions];
      mlp_forward(bc_cfg.net, bc->params, obs, 1, ws->evaluate, ws->logits);
      std::memcpy(logits, ws->logits, sizeof(logits));
      double max_logit = logits[0];
      for (float l : logits) max_logit = std::max(max_logit, (double)l);
      ASSERT_GT(std::exp((double)logits[greedy] - max_logit), 0.9) << "row " << row;
      constrained += greedy != argmax_action(engine->batch.q, kNumActions) ? 1 : 0;
      ++states_checked;
    }
  }
  EXPECT_GT(states_checked, 1000);
  EXPECT_GT(constrained, 0);  // the constraint changed some greedy action, so the check could fail
}

TEST(Baselines, BehaviourNetworkIsInTheHashAndTheSnapshot) {
  auto engine = make_engine(make_config("v1", "bcq", 1, 1));
  for (int i = 0; i < 50; ++i) engine_step(*engine, nullptr);
  const uint64_t before = engine_state_hash(*engine);
  BcState* bc = const_cast<BcState*>(baselines_bc_state(*engine));
  ASSERT_NE(bc, nullptr);
  EXPECT_EQ(bc->adam_step[0], 50);  // one BC step per gradient step
  const std::string dir = testing::temp_dir("bcq_snapshot");
  const std::string path = dir + "/bcq.snap";
  ASSERT_TRUE(engine_write_snapshot(*engine, path.c_str()).is_ok());
  bc->adam_v[3] += 1.0f;
  EXPECT_NE(engine_state_hash(*engine), before);
  SnapshotReader reader;
  ASSERT_TRUE(reader.open(path.c_str()).is_ok());
  const SnapshotSectionView* view = nullptr;
  EXPECT_TRUE(reader.find_section("BcState", &view).is_ok());
  // Restoring brings the moment back.
  std::unique_ptr<Engine> restored(new Engine());
  ASSERT_TRUE(engine_init(engine->config, false, restored.get()).is_ok());
  ASSERT_TRUE(engine_restore_snapshot(*restored, path.c_str()).is_ok());
  EXPECT_EQ(engine_state_hash(*restored), before);
  // cql holds no extra table.
  auto cql = make_engine(make_config("v1", "cql", 1, 1));
  EXPECT_EQ(baselines_bc_state(*cql), nullptr);
  StateTableList cql_tables;
  agents_tables(*cql, &cql_tables);
  EXPECT_EQ(cql_tables.count, 0);
  StateTableList bcq_tables;
  agents_tables(*engine, &bcq_tables);
  ASSERT_EQ(bcq_tables.count, 1);
  EXPECT_STREQ(bcq_tables.items[0].section, "BcState");
}

}  // namespace
}  // namespace maorl
