// The learner as a key for every sampler (run.learner, docs/decisions.md
// D84): offline with learner cql (bcq) is the cql (bcq) agent bit for bit,
// naming an agent's own learner is the same run as auto, gradalign with the
// cql or bcq learner learns differently from gradalign and from the offline
// baselines and resumes bit-exactly, and a learner that contradicts cql or
// bcq is refused.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "harness/agents/agents.h"
#include "harness/agents/agents_baselines.h"
#include "harness/agents/agents_maorl.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

using testing::make_config;
using testing::make_engine;

// Short gradalign runs: the model's quality and the episodes' length are not
// under test, only which gradient step the run takes.
RunConfig short_run(const char* agent, int64_t seed, int32_t episodes) {
  RunConfig config = make_config("v1", agent, seed, episodes);
  config.sngp.epochs = 10;
  config.env.max_steps = 300;
  return config;
}

RunConfig with_learner(RunConfig config, const char* learner) {
  std::snprintf(config.run.learner, sizeof(config.run.learner), "%s", learner);
  return config;
}

// Every state table of the run (the agent's included) without the
// configuration hash, which names the agent and so differs between two
// agent names for the same run.
uint64_t tables_hash(const Engine& e) {
  StateTableList list;
  engine_tables(e, &list);
  Hasher hasher;
  hash_state_tables(list, hasher);
  return hasher.digest();
}

struct Trace {
  std::vector<uint64_t> tables, state_hashes;
  std::vector<double> losses;
};

Trace run_trace(const RunConfig& config) {
  auto engine = make_engine(config);
  Trace t;
  EpisodeMetrics m{};
  while (!engine_finished(*engine)) {
    if (engine_step(*engine, &m)) {
      t.tables.push_back(tables_hash(*engine));
      t.state_hashes.push_back(m.state_hash);
      t.losses.push_back(m.mean_loss);
    }
  }
  return t;
}

TEST(Learners, OfflineWithTheCqlOrBcqLearnerIsThatAgentBitForBit) {
  for (const char* env : {"v0", "v1"}) {
    for (const char* learner : {"cql", "bcq"}) {
      const Trace agent = run_trace(make_config(env, learner, 2, 3));
      const Trace offline = run_trace(with_learner(make_config(env, "offline", 2, 3), learner));
      EXPECT_EQ(offline.tables, agent.tables) << env << " " << learner;
      EXPECT_EQ(offline.losses, agent.losses) << env << " " << learner;
      // The agents' names differ, so the configuration (and state) hashes do.
      EXPECT_NE(offline.state_hashes.back(), agent.state_hashes.back()) << env << " " << learner;
      // And the learner changes offline's learning: the check above can fail.
      const Trace dqn = run_trace(make_config(env, "offline", 2, 3));
      EXPECT_NE(dqn.tables.back(), offline.tables.back()) << env << " " << learner;
    }
  }
}

TEST(Learners, NamingTheAgentsOwnLearnerIsTheSameRunAsAuto) {
  const RunConfig gradalign = short_run("gradalign", 1, 2);
  EXPECT_EQ(run_config_hash(with_learner(gradalign, "dqn")), run_config_hash(gradalign));
  EXPECT_NE(run_config_hash(with_learner(gradalign, "cql")), run_config_hash(gradalign));
  const RunConfig cql = make_config("v1", "cql", 1, 2);
  EXPECT_EQ(run_config_hash(with_learner(cql, "cql")), run_config_hash(cql));
  const Trace a = run_trace(gradalign);
  const Trace b = run_trace(with_learner(gradalign, "dqn"));
  EXPECT_EQ(a.state_hashes, b.state_hashes);
}

TEST(Learners, ContradictingCqlOrBcqIsRefused) {
  for (const char* agent : {"cql", "bcq"}) {
    for (const char* learner : {"dqn", "cql", "bcq"}) {
      const Status status = run_config_validate(with_learner(make_config("v1", agent, 1, 1), learner));
      EXPECT_EQ(status.is_ok(), std::string(agent) == learner) << agent << " " << learner;
      if (!status.is_ok()) {
        EXPECT_NE(std::string(status.message()).find("contradicts"), std::string::npos);
      }
    }
  }
  const testing::CommandResult r = testing::run_maorl("plan --env v1 --agent cql --learner bcq");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("contradicts agent cql"), std::string::npos) << r.output;
}

// cql.states = missing_actions (D86): on the offline agents' exhaustive
// dataset every pose has all three actions, so the regulariser acts on no
// row and cql is offline table for table; on a behaviour dataset (the
// expert's few actions per state) it acts, and differs from offline.
TEST(Learners, CqlOnMissingActionsOnlyIsOfflineWhereTheDatasetHoldsEveryAction) {
  RunConfig cql = make_config("v1", "cql", 3, 3);
  std::snprintf(cql.cql.states, sizeof(cql.cql.states), "missing_actions");
  const Trace offline = run_trace(make_config("v1", "offline", 3, 3));
  EXPECT_EQ(run_trace(cql).tables, offline.tables);
  EXPECT_NE(run_trace(make_config("v1", "cql", 3, 3)).tables, offline.tables);

  const std::string dir = testing::temp_dir("learners_expert");
  const testing::CommandResult r =
      testing::run_maorl("dataset collect --env v1 --policy expert --episodes 30 --seed 0 --format minari --out " + dir + "/expert");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::snprintf(cql.dataset.path, sizeof(cql.dataset.path), "%s/expert", dir.c_str());
  RunConfig offline_expert = make_config("v1", "offline", 3, 3);
  std::snprintf(offline_expert.dataset.path, sizeof(offline_expert.dataset.path), "%s/expert", dir.c_str());
  RunConfig cql_all = make_config("v1", "cql", 3, 3);
  std::snprintf(cql_all.dataset.path, sizeof(cql_all.dataset.path), "%s/expert", dir.c_str());
  const Trace missing = run_trace(cql);
  EXPECT_NE(missing.tables, run_trace(offline_expert).tables);
  EXPECT_NE(missing.tables, run_trace(cql_all).tables);
}

// cql.states = action_entropy (D86): a pose's weight is 1 - H / log 3 of the
// dataset's actions there, recomputed here from the rows; on the offline
// agents' exhaustive dataset (every action at every pose) it is near 0
// everywhere, on an expert file 1 wherever the expert took one action.
TEST(Learners, CqlActionEntropyWeightsFollowTheDatasetsActions) {
  const std::string dir = testing::temp_dir("learners_entropy");
  const testing::CommandResult r =
      testing::run_maorl("dataset collect --env v1 --policy expert --episodes 30 --seed 0 --format minari --out " + dir + "/expert");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const bool expert : {false, true}) {
    RunConfig config = make_config("v1", "cql", 1, 1);
    std::snprintf(config.cql.states, sizeof(config.cql.states), "action_entropy");
    if (expert) std::snprintf(config.dataset.path, sizeof(config.dataset.path), "%s/expert", dir.c_str());
    auto engine = make_engine(config);
    const float* weight = baselines_cql_pose_weights(*engine);
    ASSERT_NE(weight, nullptr);
    std::vector<std::array<int64_t, kNumActions>> counts((size_t)kGridCells * kNumDirections);
    for (int64_t i = 0; i < engine->dataset.count; ++i) {
      const float* s = engine->dataset.state + 3 * i;
      const int64_t pose = (int64_t)state_cell_index(s) * kNumDirections + (int64_t)std::lround(s[2]) + 1;
      counts[(size_t)pose][(size_t)engine->dataset.action[i]] += 1;
    }
    int64_t single_action_poses = 0;
    double largest = 0.0;
    for (size_t pose = 0; pose < counts.size(); ++pose) {
      int64_t total = 0;
      for (int64_t c : counts[pose]) total += c;
      double h = 0.0;
      for (int64_t c : counts[pose]) h -= c > 0 ? (double)c / (double)total * std::log((double)c / (double)total) : 0.0;
      const double expected = total == 0 ? 1.0 : 1.0 - h / std::log(3.0);
      EXPECT_NEAR(weight[pose], expected, 1e-6) << "pose " << pose;
      if (total > 0) largest = std::max(largest, expected);
      single_action_poses += total > 0 && h == 0.0 ? 1 : 0;
    }
    if (expert) {
      EXPECT_GT(single_action_poses, 10);
    } else {
      // De-duplication leaves some poses with unequal counts: at most 0.086 measured on v1.
      EXPECT_LT(largest, 0.1) << "the exhaustive dataset holds every action about equally often";
    }
  }
}

// gradalign's aligned minibatches trained with the cql and bcq steps: the
// learner's gradient step is used (the run differs from gradalign's and from
// the offline baseline's), bcq's behaviour network sits after the aligner's
// tables in the model arena, and a snapshot mid-run resumes bit-exactly.
class AlignedLearner : public ::testing::TestWithParam<const char*> {};

TEST_P(AlignedLearner, DiffersFromGradalignAndResumesBitExactly) {
  const bool bcq = std::string(GetParam()) == "bcq";
  // cql_missing_actions: the cql learner with cql.states = missing_actions,
  // whose pose table is rebuilt from the dataset when the run resumes.
  const bool missing = std::string(GetParam()) == "cql_missing_actions";
  const char* learner = bcq ? "bcq" : "cql";
  RunConfig gradalign = short_run("gradalign", 5, 3);
  RunConfig baseline = short_run(learner, 5, 3);
  if (missing) std::snprintf(gradalign.cql.states, sizeof(gradalign.cql.states), "missing_actions");
  // A threshold that binds early, so that bcq's Q step differs from the
  // Double DQN's within these few episodes (at 0.3 it does only once the
  // behaviour model has peaked).
  gradalign.bcq.threshold = baseline.bcq.threshold = 0.9;
  const RunConfig config = with_learner(gradalign, learner);
  const Trace reference = run_trace(config);
  ASSERT_EQ(reference.tables.size(), 3u);
  EXPECT_NE(reference.losses, run_trace(gradalign).losses);
  if (missing) {
    EXPECT_NE(reference.losses, run_trace(with_learner(short_run("gradalign", 5, 3), "cql")).losses);
  }
  EXPECT_NE(reference.losses, run_trace(baseline).losses);
  {
    auto engine = make_engine(config);
    EXPECT_EQ(engine->learner, bcq ? Learner::Bcq : Learner::Cql);
    EXPECT_NE(maorl_aligner(*engine), nullptr);
    EXPECT_EQ(baselines_bc_state(*engine) != nullptr, bcq);
  }
  const std::string dir = testing::temp_dir("aligned_learner");
  RunConfig snapshot_config;
  for (int64_t cut : {1, 450}) {
    std::vector<uint64_t> hashes = testing::hashes_resumed_at(config, cut, dir + "/cut.snap");
    ASSERT_FALSE(hashes.empty()) << "the run ended before step " << cut;
    hashes.pop_back();  // the final state hash; the reference holds the rows' only
    EXPECT_EQ(hashes, reference.state_hashes) << "diverged after resuming at step " << cut;
  }
  ASSERT_TRUE(snapshot_read_config((dir + "/cut.snap").c_str(), &snapshot_config).is_ok());
  EXPECT_STREQ(snapshot_config.run.learner, learner);
}

INSTANTIATE_TEST_SUITE_P(Learners, AlignedLearner, ::testing::Values("cql", "bcq", "cql_missing_actions"));

}  // namespace
}  // namespace maorl
