// Learning outcomes (issue 32, item 1): short deterministic runs on the small
// room of docs/figures (a map file) that check what the agents learn, not
// only that they run. Each bound was measured first (x86-64-v3, this
// machine's level) and is set with a margin for the other instruction-set
// level, whose float rounding moves every run; a broken replay or aligner
// sampler, a wrong Double-DQN target or a dropped reward boost falls outside
// it. Together they take about 8 s (11 s on a loaded machine).
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "harness/agents/agents_maorl.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

const std::string kRoom = std::string(MAORL_SOURCE_DIR) + "/docs/figures/room.txt";

// What a whole run did, episode by episode.
struct Outcome {
  std::vector<EpisodeMetrics> episodes;
  int64_t greedy_goals(int64_t from_episode) const {
    int64_t goals = 0;
    for (const EpisodeMetrics& m : episodes) goals += m.episode >= from_episode && m.greedy.reason == TerminalReason::Goal;
    return goals;
  }
  int64_t first_greedy_goal() const {
    for (const EpisodeMetrics& m : episodes) {
      if (m.greedy.reason == TerminalReason::Goal) return m.episode;
    }
    return -1;
  }
  int64_t training_goals() const {
    int64_t goals = 0;
    for (const EpisodeMetrics& m : episodes) goals += m.train_reason == TerminalReason::Goal;
    return goals;
  }
};

RunConfig room_config(const char* agent, int64_t seed, int32_t episodes) {
  RunConfig config = testing::make_config(kRoom.c_str(), agent, seed, episodes);
  config.sngp.epochs = 100;  // a shorter fit keeps gradalign cheap; the bounds below were measured with it
  return config;
}

Outcome run_to_end(const RunConfig& config, std::unique_ptr<Engine>* keep = nullptr) {
  std::unique_ptr<Engine> engine = testing::make_engine(config);
  Outcome out;
  EpisodeMetrics m{};
  while (!engine_finished(*engine)) {
    if (engine_step(*engine, &m)) out.episodes.push_back(m);
  }
  EXPECT_TRUE(engine->fault.is_ok()) << engine->fault.message();
  if (keep != nullptr) *keep = std::move(engine);
  return out;
}

std::string greedy_goal_list(const Outcome& o) {
  std::string list;
  for (const EpisodeMetrics& m : o.episodes) {
    if (m.greedy.reason == TerminalReason::Goal) list += std::to_string(m.episode) + " ";
  }
  return list.empty() ? "none" : list;
}

// Online DQN in the true room, 200 episodes. Measured: seed 0 first greedy
// goal at episode 49 and 17 of the last 50 evaluations at the goal; seed 1 at
// episode 43 and 32 of 50.
TEST(Learning, OnlineReachesTheGoalGreedily) {
  for (int64_t seed : {0, 1}) {
    const Outcome o = run_to_end(room_config("online", seed, 200));
    ASSERT_EQ(o.episodes.size(), 200u);
    std::printf("online seed %lld: first greedy goal %lld, last-50 greedy goals %lld\n", (long long)seed,
                (long long)o.first_greedy_goal(), (long long)o.greedy_goals(151));
    EXPECT_GE(o.first_greedy_goal(), 1) << "seed " << seed;
    EXPECT_LE(o.first_greedy_goal(), 120) << "seed " << seed;
    EXPECT_GE(o.greedy_goals(151), 8) << "seed " << seed << ": greedy goals at " << greedy_goal_list(o);
  }
}

// Naive offline DQN, uniform over the same room's dataset, for as long: no
// greedy evaluation of the last 50 reaches the goal (measured: none for
// either seed; seed 1 found it once at episode 35 and lost it).
TEST(Learning, NaiveOfflineDoesNotReachTheGoalGreedily) {
  for (int64_t seed : {0, 1}) {
    const Outcome o = run_to_end(room_config("offline", seed, 200));
    ASSERT_EQ(o.episodes.size(), 200u);
    EXPECT_EQ(o.greedy_goals(151), 0) << "seed " << seed << ": greedy goals at " << greedy_goal_list(o);
  }
}

// MAORL (gradalign, learned model) on the room, 60 episodes. Measured at
// seed 0: greedy goals at episodes 34-38, 40 and 41 (7), and 49 of the 60
// training episodes reach the goal in the learned model; naive offline on the
// same seed and episodes reaches it in no greedy evaluation and in 19
// training episodes.
TEST(Learning, GradalignReachesTheGoalGreedily) {
  const Outcome o = run_to_end(room_config("gradalign", 0, 60));
  ASSERT_EQ(o.episodes.size(), 60u);
  std::printf("gradalign seed 0: greedy goals at %s, training goals %lld\n", greedy_goal_list(o).c_str(),
              (long long)o.training_goals());
  EXPECT_GE(o.greedy_goals(1), 4) << "greedy goals at " << greedy_goal_list(o);
  EXPECT_LE(o.first_greedy_goal(), 50);
  EXPECT_GE(o.training_goals(), 40);
  const Outcome offline = run_to_end(room_config("offline", 0, 60));
  EXPECT_EQ(offline.greedy_goals(1), 0) << "greedy goals at " << greedy_goal_list(offline);
  EXPECT_GT(o.training_goals(), offline.training_goals() + 15);
}

// Every field of a state table as (name, bytes), for comparing two runs
// table by table: their config hashes differ, so state hashes cannot.
template <typename State>
std::vector<std::pair<std::string, std::string>> table_bytes(const State& state) {
  std::vector<std::pair<std::string, std::string>> fields;
  state.visit([&](const char* name, const auto* ptr, int64_t count) {
    fields.push_back({name, std::string((const char*)ptr, sizeof(*ptr) * (size_t)count)});
  });
  return fields;
}

// cql with cql.alpha = 0 is naive offline DQN (docs/configuration.md): the
// same weights, Adam moments, target network, environments and run state
// after every episode, bit for bit.
TEST(Learning, CqlWithAlphaZeroIsOfflineBitForBit) {
  RunConfig cql = room_config("cql", 2, 25);
  cql.cql.alpha = 0.0;
  std::unique_ptr<Engine> a = testing::make_engine(room_config("offline", 2, 25));
  std::unique_ptr<Engine> b = testing::make_engine(cql);
  EpisodeMetrics ma{}, mb{};
  int64_t episodes = 0;
  while (!engine_finished(*a)) {
    ASSERT_FALSE(engine_finished(*b));
    const bool ended = engine_step(*a, &ma);
    ASSERT_EQ(engine_step(*b, &mb), ended);
    if (!ended) continue;
    ++episodes;
    ASSERT_EQ(table_bytes(a->dqn), table_bytes(b->dqn)) << "episode " << episodes;
    ASSERT_EQ(table_bytes(a->run), table_bytes(b->run)) << "episode " << episodes;
    ASSERT_EQ(table_bytes(a->train_env), table_bytes(b->train_env)) << "episode " << episodes;
    ASSERT_EQ(table_bytes(a->eval_env), table_bytes(b->eval_env)) << "episode " << episodes;
    ASSERT_EQ(ma.greedy.episode_return, mb.greedy.episode_return);
    ASSERT_EQ(ma.mean_loss, mb.mean_loss);
  }
  EXPECT_TRUE(engine_finished(*b));
  EXPECT_EQ(episodes, 25);
  EXPECT_GT(a->dqn.gradient_steps[0], 1000) << "past a target sync";
  // A positive alpha is a different learner: the same seed moves elsewhere.
  RunConfig regularised = cql;
  regularised.cql.alpha = 1.0;
  std::unique_ptr<Engine> c = testing::make_engine(regularised);
  std::unique_ptr<Engine> d = testing::make_engine(room_config("offline", 2, 25));
  for (int i = 0; i < 200; ++i) {
    engine_step(*c, nullptr);
    engine_step(*d, nullptr);
  }
  EXPECT_NE(table_bytes(c->dqn), table_bytes(d->dqn));
}

}  // namespace
}  // namespace maorl
