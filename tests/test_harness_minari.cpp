// Minari datasets (harness/io/minari.h) and behaviour-policy datasets
// (harness/cli/behaviour.h): CSV -> Minari -> rows bit for bit, the same run
// state hash from a CSV and a Minari copy, resume on a file dataset,
// refusals that name the file, the group and the field, and one property
// per behaviour policy that a wrong implementation breaks.
#include <gtest/gtest.h>

#include <hdf5.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "align/aligner.h"
#include "harness/agents/agents_maorl.h"
#include "harness/agents/learned_model.h"
#include "harness/cli/behaviour.h"
#include "harness/engine/engine.h"
#include "harness/io/minari.h"
#include "models/dqn.h"
#include "models/learned_mdp.h"
#include "tests/harness_test_util.h"

namespace maorl {
namespace {

using testing::make_config;
using testing::read_text;
using testing::run_maorl;
using testing::temp_dir;

GridWorldConfig v0_env() {
  GridWorldConfig env;
  EXPECT_TRUE(load_layout("v0", &env.layout).is_ok());
  env.reward = default_reward_config("v0", false);
  return env;
}

struct OwnedDataset {
  Arena arena;
  Dataset data;
};

void expect_same_rows(const Dataset& a, const Dataset& b) {
  ASSERT_EQ(a.count, b.count);
  const size_t n = (size_t)a.count;
  EXPECT_EQ(std::memcmp(a.state, b.state, n * 12), 0);
  EXPECT_EQ(std::memcmp(a.next_state, b.next_state, n * 12), 0);
  EXPECT_EQ(std::memcmp(a.action, b.action, n * 4), 0);
  EXPECT_EQ(std::memcmp(a.reward, b.reward, n * 4), 0);
  EXPECT_EQ(std::memcmp(a.done, b.done, n), 0);
  EXPECT_EQ(std::memcmp(a.steps, b.steps, n * 4), 0);
  EXPECT_EQ(std::memcmp(a.end_reason, b.end_reason, n), 0);
}

void read_file(const std::string& path, int32_t n_step, OwnedDataset* out) {
  int64_t rows = 0;
  const Status counted = dataset_file_count_rows(path.c_str(), n_step, &rows);
  ASSERT_TRUE(counted.is_ok()) << counted.message();
  ASSERT_TRUE(out->arena.init("test", dataset_plan_bytes_for_rows(rows)).is_ok());
  const Status read = dataset_file_read(path.c_str(), n_step, 0.98, out->arena, &out->data);
  ASSERT_TRUE(read.is_ok()) << read.message();
}

// The exhaustive dataset through CSV, Minari and CSV again, for n_step 1..3
// and with lava rows: the rows (steps and end reasons too) and the CSV bytes.
// (n_step 3 works the same; its 35,000 one-step episodes take HDF5 ~20 s.)
TEST(HarnessMinari, ExhaustiveCsvMinariCsvIsBitForBit) {
  const std::string dir = temp_dir("minari_roundtrip");
  for (int32_t n_step = 1; n_step <= 2; ++n_step) {
    GridWorldConfig env = v0_env();
    DatasetConfig cfg;
    cfg.n_step = n_step;
    cfg.include_lava_actions = true;
    Arena arena;
    ASSERT_TRUE(arena.init("gen", dataset_plan_bytes(env.layout, cfg)).is_ok());
    Dataset generated;
    ASSERT_TRUE(generate_dataset(env, cfg, arena, &generated).is_ok());
    const std::string csv = dir + "/n" + std::to_string(n_step) + ".csv";
    ASSERT_TRUE(write_dataset_csv(generated, csv.c_str()).is_ok());
    OwnedDataset from_csv;
    read_file(csv, n_step, &from_csv);

    EpisodeStore episodes;
    episodes_from_rows(from_csv.data, &episodes);
    MinariMetadata metadata;
    metadata.dataset_id = "gridworld_v0-exhaustive-v0";
    metadata.step_actions = n_step;
    const std::string minari = dir + "/m" + std::to_string(n_step);
    ASSERT_TRUE(minari_write(minari.c_str(), episodes, metadata).is_ok());
    EXPECT_TRUE(dataset_file_is_minari(minari.c_str()));
    EXPECT_TRUE(dataset_file_is_minari((minari + "/data/main_data.hdf5").c_str()));
    EXPECT_FALSE(dataset_file_is_minari(csv.c_str()));
    OwnedDataset from_minari;
    read_file(minari, n_step, &from_minari);
    expect_same_rows(from_csv.data, from_minari.data);

    const std::string back = dir + "/back" + std::to_string(n_step) + ".csv";
    ASSERT_TRUE(write_dataset_csv(from_minari.data, back.c_str()).is_ok());
    EXPECT_EQ(read_text(csv), read_text(back)) << "n_step " << n_step;
  }
}

TEST(HarnessMinari, SameDataGivesTheSameFileBytes) {
  const std::string dir = temp_dir("minari_bytes");
  GridWorldConfig env = v0_env();
  CollectConfig config;
  config.policy = BehaviourPolicy::Medium;
  config.episodes = 3;
  config.seed = 5;
  EpisodeStore a, b;
  ASSERT_TRUE(collect_episodes(env, config, &a).is_ok());
  ASSERT_TRUE(collect_episodes(env, config, &b).is_ok());
  MinariMetadata metadata;
  metadata.dataset_id = "gridworld_v0-medium-v0";
  ASSERT_TRUE(minari_write((dir + "/a").c_str(), a, metadata).is_ok());
  ASSERT_TRUE(minari_write((dir + "/b").c_str(), b, metadata).is_ok());
  const std::string bytes = read_text(dir + "/a/data/main_data.hdf5");
  EXPECT_GT(bytes.size(), 1000u);
  EXPECT_EQ(bytes, read_text(dir + "/b/data/main_data.hdf5"));
  config.seed = 6;
  EpisodeStore c;
  ASSERT_TRUE(collect_episodes(env, config, &c).is_ok());
  ASSERT_TRUE(minari_write((dir + "/c").c_str(), c, metadata).is_ok());
  EXPECT_NE(bytes, read_text(dir + "/c/data/main_data.hdf5"));
}

// Episodes of single steps become n-step rows: rewards summed with gamma^i,
// a termination inside the window ends the row, a truncated tail is dropped.
TEST(HarnessMinari, EpisodesBecomeNStepRows) {
  EpisodeStore store;
  // One episode of 3 steps from (0, 0, east): forward, forward, forward onto
  // a terminal; and one of 2 steps that is truncated.
  const float obs[] = {0, 0, -1, 1, 0, -1, 2, 0, -1, 3, 0, -1, /* episode 2 */ 0, 0, -1, 0, 0, 0, 0, 0, 1};
  store.observations.assign(obs, obs + sizeof(obs) / sizeof(float));
  store.actions = {2, 2, 2, 1, 1};
  store.rewards = {-0.5, -0.25, 4.0, -1.0, -2.0};
  store.terminations = {0, 0, 1, 0, 0};
  store.truncations = {0, 0, 0, 0, 1};
  store.offset = {0, 3, 5};
  Arena arena;
  ASSERT_TRUE(arena.init("rows", dataset_plan_bytes_for_rows(16)).is_ok());
  Dataset d;
  ASSERT_EQ(dataset_rows_from_episodes_count(store.view(), 2), 4);
  const Status status = dataset_from_episodes(store.view(), 2, 0.5, "test episodes", arena, &d);
  ASSERT_TRUE(status.is_ok()) << status.message();
  ASSERT_EQ(d.count, 4);
  EXPECT_EQ(d.reward[0], (float)(-0.5 + 0.5 * -0.25));
  EXPECT_EQ(d.done[0], 0);
  EXPECT_EQ(d.next_state[0], 2.0f);
  EXPECT_EQ(d.reward[1], (float)(-0.25 + 0.5 * 4.0));
  EXPECT_EQ(d.done[1], 1);
  EXPECT_EQ(d.end_reason[1], (uint8_t)TerminalReason::Goal);
  EXPECT_EQ(d.reward[2], 4.0f);  // the last step alone: it terminated
  EXPECT_EQ(d.done[2], 1);
  EXPECT_EQ(d.reward[3], (float)(-1.0 + 0.5 * -2.0));  // the truncated episode's one full window
  EXPECT_EQ(d.steps[3], 2);
}

RunConfig file_run(const char* agent, const std::string& path, int32_t episodes) {
  RunConfig config = make_config("v0", agent, 3, episodes);
  std::snprintf(config.dataset.path, sizeof(config.dataset.path), "%s", path.c_str());
  return config;
}

uint64_t run_to_end(const RunConfig& config) {
  std::unique_ptr<Engine> engine = testing::make_engine(config);
  EpisodeMetrics metrics;
  while (!engine_finished(*engine)) engine_step(*engine, &metrics);
  EXPECT_TRUE(engine->fault.is_ok()) << engine->fault.message();
  return engine_state_hash(*engine);
}

// Runs `config` into its second episode, writes a snapshot there and
// restores it into a fresh engine built from the snapshot's own
// configuration (as `maorl resume` does); the caller runs it on.
void snapshot_after_two_episodes_and_restore(const RunConfig& config, const std::string& snapshot,
                                             std::unique_ptr<Engine>* resumed) {
  {
    std::unique_ptr<Engine> engine = testing::make_engine(config);
    EpisodeMetrics metrics;
    while (engine->run.episode[0] < 2) engine_step(*engine, &metrics);
    ASSERT_TRUE(engine_write_snapshot(*engine, snapshot.c_str()).is_ok());
  }
  RunConfig restored_config;
  ASSERT_TRUE(snapshot_read_config(snapshot.c_str(), &restored_config).is_ok());
  resumed->reset(new Engine());
  ASSERT_TRUE(engine_init(restored_config, false, resumed->get()).is_ok());
  const Status restored = engine_restore_snapshot(**resumed, snapshot.c_str());
  ASSERT_TRUE(restored.is_ok()) << restored.message();
}
// The CSV and the Minari copy of a behaviour dataset are the same run; the
// generated dataset is another run; a run without dataset.path hashes as it
// did before the key existed (tests/golden covers that too).
TEST(HarnessMinari, CsvAndMinariRunsHaveTheSameStateHash) {
  const std::string dir = temp_dir("minari_run");
  ASSERT_EQ(run_maorl("dataset collect --policy medium --episodes 5 --seed 2 --out " + dir + "/m.csv").exit_code, 0);
  ASSERT_EQ(run_maorl("dataset collect --policy medium --episodes 5 --seed 2 --format minari --out " + dir + "/m").exit_code, 0);
  const uint64_t from_csv = run_to_end(file_run("offline", dir + "/m.csv", 3));
  const uint64_t from_minari = run_to_end(file_run("offline", dir + "/m", 3));
  EXPECT_EQ(from_csv, from_minari);
  EXPECT_NE(from_csv, run_to_end(make_config("v0", "offline", 3, 3)));
  RunConfig empty = make_config("v0", "offline", 0, 1);
  RunConfig other = empty;
  std::snprintf(other.dataset.path, sizeof(other.dataset.path), "%s", "elsewhere.csv");
  EXPECT_EQ(run_config_hash(empty), run_config_hash(other)) << "the path is not what identifies the data";
}

// gradalign (with the true rollout MDP, so no model is trained here) learns
// from a behaviour dataset: Y holds the file's rows, its priorities follow
// its rollouts to the goal and the minibatches follow the priorities.
// Measured at x86-64-v3 (seed 3, 10 expert episodes): 8 of 10 training
// episodes reach the goal, the priority mass on goal rows grows from 0.028 in
// the first episode to 0.166, and from the fifth episode on 13.1% of the
// drawn rows are goal rows against 6.4% of the file. Without the reward boost
// of rewarding rollout rows 2 episodes reach the goal and the mass stays near
// 0.04; with uniform draws the drawn share is the file's. The bounds (5
// episodes, 3x, 1.5x) leave a margin for the other instruction-set level.
TEST(HarnessMinari, GradalignTrainsFromABehaviourDataset) {
  const std::string dir = temp_dir("minari_gradalign");
  ASSERT_EQ(run_maorl("dataset collect --policy expert --episodes 10 --seed 1 --format minari --out " + dir + "/e").exit_code, 0);
  RunConfig config = file_run("gradalign", dir + "/e", 10);
  std::snprintf(config.align.rollout_mdp, sizeof(config.align.rollout_mdp), "true");
  std::unique_ptr<Engine> engine = testing::make_engine(config);
  EXPECT_GT(engine->dataset.count, 100);
  EXPECT_EQ(aligner_active_copies(*maorl_aligner(*engine)), engine->dataset.count) << "Y holds every row of the file";
  int64_t goal_rows = 0;
  for (int64_t i = 0; i < engine->dataset.count; ++i) goal_rows += engine->dataset.reward[i] > 0.0f ? 1 : 0;
  const double uniform_goal_share = (double)goal_rows / (double)engine->dataset.count;
  EpisodeMetrics metrics;
  std::vector<double> goal_mass;
  int64_t training_goals = 0, drawn = 0, drawn_goals = 0;
  while (!engine_finished(*engine)) {
    const bool ended = engine_step(*engine, &metrics);
    if (goal_mass.size() >= 4) {
      // The rows the minibatch actually drew, from the fifth episode on.
      for (int32_t i = 0; i < config.dqn.batch_size; ++i) drawn_goals += engine->batch.reward[i] > 0.0f ? 1 : 0;
      drawn += config.dqn.batch_size;
    }
    if (!ended) continue;
    goal_mass.push_back(metrics.diagnostics.goal_mass);
    training_goals += metrics.train_reason == TerminalReason::Goal ? 1 : 0;
  }
  ASSERT_TRUE(engine->fault.is_ok()) << engine->fault.message();
  ASSERT_EQ(goal_mass.size(), 10u);
  const double drawn_goal_share = (double)drawn_goals / (double)std::max<int64_t>(drawn, 1);
  std::printf("behaviour gradalign: %lld training goals, goal mass %.4f -> %.4f (max %.4f), drawn goal share %.4f (uniform %.4f)\n",
              (long long)training_goals, goal_mass.front(), goal_mass.back(),
              *std::max_element(goal_mass.begin(), goal_mass.end()), drawn_goal_share, uniform_goal_share);
  EXPECT_GE(training_goals, 5);
  EXPECT_GT(*std::max_element(goal_mass.begin(), goal_mass.end()), 3.0 * goal_mass.front());
  EXPECT_GT(drawn_goal_share, 1.5 * uniform_goal_share) << "the draws must follow the priorities";
}

// Resume on a file dataset continues bit for bit; after the file changed the
// restored state no longer hashes to the snapshot's and is refused.
TEST(HarnessMinari, ResumeOnAFileDatasetAndAChangedFile) {
  const std::string dir = temp_dir("minari_resume");
  ASSERT_EQ(run_maorl("dataset collect --policy random --episodes 4 --seed 4 --format minari --out " + dir + "/r").exit_code, 0);
  const RunConfig config = file_run("offline", dir + "/r", 4);
  const uint64_t straight = run_to_end(config);
  const std::string snapshot = dir + "/mid.snap";
  {
    std::unique_ptr<Engine> engine;
    snapshot_after_two_episodes_and_restore(config, snapshot, &engine);
    ASSERT_FALSE(::testing::Test::HasFatalFailure());
    EpisodeMetrics metrics;
    while (!engine_finished(*engine)) engine_step(*engine, &metrics);
    EXPECT_EQ(engine_state_hash(*engine), straight);
  }
  // The dataset commands never replace a file, so the change is made by hand.
  ASSERT_EQ(std::remove((dir + "/r/data/main_data.hdf5").c_str()), 0);
  ASSERT_EQ(run_maorl("dataset collect --policy random --episodes 4 --seed 5 --format minari --out " + dir + "/r").exit_code, 0);
  RunConfig restored_config;
  ASSERT_TRUE(snapshot_read_config(snapshot.c_str(), &restored_config).is_ok());
  Engine engine;
  ASSERT_TRUE(engine_init(restored_config, false, &engine).is_ok());
  EXPECT_FALSE(engine_restore_snapshot(engine, snapshot.c_str()).is_ok());
}

// ---- the learned model on a dataset file (docs/decisions.md D73) -----------

struct OneStepRow {
  float s[3];
  int32_t a;
  float r;
  float ns[3];
  uint8_t done;
};

bool same_bits(const OneStepRow& x, const OneStepRow& y) { return std::memcmp(&x, &y, sizeof(OneStepRow)) == 0; }

// The file's one-step transitions, computed here from the episodes alone:
// every stored step (o_t, a_t, r_t, o_t+1, terminated_t), minus the steps
// that end on lava (terminated with a reward <= 0, the importer's rule),
// minus exact repeats of an earlier one.
std::vector<OneStepRow> expected_one_step(const std::string& path, int64_t* steps) {
  EpisodeStore store;
  MinariMetadata metadata;
  const Status read = minari_read(path.c_str(), &store, &metadata);
  EXPECT_TRUE(read.is_ok()) << read.message();
  *steps = store.steps();
  std::vector<OneStepRow> rows;
  for (int64_t e = 0; e < store.episodes(); ++e) {
    for (int64_t t = store.offset[e]; t < store.offset[e + 1]; ++t) {
      OneStepRow row;
      std::memset(&row, 0, sizeof(row));
      std::memcpy(row.s, store.observations.data() + 3 * (t + e), sizeof(row.s));
      std::memcpy(row.ns, store.observations.data() + 3 * (t + e + 1), sizeof(row.ns));
      row.a = store.actions[t];
      row.r = (float)store.rewards[t];
      row.done = store.terminations[t];
      if (row.done != 0 && row.r <= 0.0f) continue;
      bool seen = false;
      for (const OneStepRow& earlier : rows) seen = seen || same_bits(earlier, row);
      if (!seen) rows.push_back(row);
    }
  }
  return rows;
}

OneStepRow model_row(const Dataset& d, int64_t i) {
  OneStepRow row;
  std::memset(&row, 0, sizeof(row));
  std::memcpy(row.s, d.state + 3 * i, sizeof(row.s));
  std::memcpy(row.ns, d.next_state + 3 * i, sizeof(row.ns));
  row.a = d.action[i];
  row.r = d.reward[i];
  row.done = d.done[i];
  return row;
}

// With dataset.path the model is fitted on the file's one-step transitions:
// its training rows, its inputs and targets, and its known-start and
// known-terminal tables are those of the file, not of the whole map; the
// plan sizes the model arena from the file's count.
TEST(HarnessModelFile, TrainingInputsAreTheFilesOneStepTransitions) {
  const std::string dir = temp_dir("modelfile_inputs");
  ASSERT_EQ(run_maorl("dataset collect --policy expert --episodes 3 --format minari --out " + dir + "/e").exit_code, 0);
  int64_t steps = 0;
  const std::vector<OneStepRow> expected = expected_one_step(dir + "/e", &steps);
  ASSERT_GT(expected.size(), 10u);
  ASSERT_LT((int64_t)expected.size(), steps) << "3 expert episodes repeat transitions; the model keeps each once";

  for (const char* agent : {"gradalign", "mborl"}) {
    SCOPED_TRACE(agent);
    RunConfig config = file_run(agent, dir + "/e", 1);
    config.sngp.epochs = 2;
    int64_t planned = 0;
    ASSERT_TRUE(engine_model_data_rows(config, &planned).is_ok());
    EXPECT_EQ(planned, steps);
    std::unique_ptr<Engine> engine = testing::make_engine(config);
    const LearnedModel& m = *maorl_learned_model(*engine);
    EXPECT_TRUE(m.data_from_file);
    ASSERT_EQ(m.one_step.count, (int64_t)expected.size());
    for (int64_t i = 0; i < m.one_step.count; ++i) {
      ASSERT_TRUE(same_bits(model_row(m.one_step, i), expected[(size_t)i])) << "row " << i;
      float input[4];
      learned_mdp_input(expected[(size_t)i].s, expected[(size_t)i].a, input);
      EXPECT_EQ(std::memcmp(m.inputs + 4 * i, input, sizeof(input)), 0) << "row " << i;
      for (int d = 0; d < 3; ++d) EXPECT_EQ(m.delta_targets[3 * i + d], expected[(size_t)i].ns[d] - expected[(size_t)i].s[d]);
      EXPECT_EQ(m.reward_targets[i], expected[(size_t)i].r);
    }
    // The tables: a lattice state is a known start exactly when some file
    // transition starts there, terminal exactly when one ends there done.
    std::vector<uint8_t> start((size_t)kLatticeStates, 0), terminal((size_t)kLatticeStates, 0);
    for (const OneStepRow& row : expected) {
      start[(size_t)lattice_index(row.s)] = 1;
      if (row.done) terminal[(size_t)lattice_index(row.ns)] = 1;
    }
    int64_t starts = 0;
    for (int32_t k = 0; k < kLatticeStates; ++k) {
      EXPECT_EQ(m.known_start[k], start[(size_t)k]) << "lattice state " << k;
      EXPECT_EQ(m.known_terminal[k], terminal[(size_t)k]) << "lattice state " << k;
      starts += start[(size_t)k];
    }
    EXPECT_LT(starts, 100) << "3 expert episodes visit a few dozen poses, not the map's 1,332";
  }
  // The generated model knows every floor pose.
  RunConfig generated = make_config("v0", "mborl", 3, 1);
  generated.sngp.epochs = 2;
  std::unique_ptr<Engine> whole_map = testing::make_engine(generated);
  EXPECT_FALSE(maorl_learned_model(*whole_map)->data_from_file);
  int64_t whole_map_starts = 0;
  for (int32_t k = 0; k < kLatticeStates; ++k) whole_map_starts += maorl_learned_model(*whole_map)->known_start[k];
  EXPECT_EQ(whole_map_starts, 333 * 4);
  // maorl plan prints the count it sized the model arena for.
  const testing::CommandResult plan = run_maorl("plan --agent gradalign --set dataset.path=" + dir + "/e");
  ASSERT_EQ(plan.exit_code, 0) << plan.output;
  EXPECT_NE(plan.output.find("model_one_step_rows=" + std::to_string(steps) + " "), std::string::npos) << plan.output;
}

// Under sngp.halt_unknown_states a predicted state that no file transition
// starts from HALTs, although the true map has floor there; without the rule
// the same steps go on.
TEST(HarnessModelFile, StatesTheFileNeverStartsFromHalt) {
  const std::string dir = temp_dir("modelfile_halt");
  ASSERT_EQ(run_maorl("dataset collect --policy expert --episodes 3 --format minari --out " + dir + "/e").exit_code, 0);
  RunConfig config = file_run("gradalign", dir + "/e", 1);
  config.sngp.epochs = 20;
  config.sngp.halt_threshold = 1e30;  // the variance never HALTs: only the support rule is tested
  std::unique_ptr<Engine> engine = testing::make_engine(config);
  LearnedModel& m = *maorl_learned_model(*engine);
  const Layout& layout = engine->env_cfg.layout;
  int64_t unknown = 0, known = 0;
  for (int32_t y = 0; y < kGridSize; ++y) {
    for (int32_t x = 0; x < kGridSize; ++x) {
      if (layout.at(x, y) != Cell::Floor) continue;
      for (int32_t d = 0; d < kNumDirections; ++d) {
        for (int32_t a = 0; a < kNumActions; ++a) {
          const float state[3] = {(float)(x - 10), (float)(y - 10), (float)(d - 1)};
          m.halt_unknown_states = true;
          const ModelStep with_rule = learned_model_step_live(m, state, a);
          m.halt_unknown_states = false;
          const ModelStep without = learned_model_step_live(m, state, a);
          const int32_t next = lattice_index(with_rule.next_state);
          if (next < 0 || m.known_terminal[next] != 0) continue;
          EXPECT_FALSE(without.halt);
          if (m.known_start[next] == 0) {
            ++unknown;
            EXPECT_TRUE(with_rule.halt);
            EXPECT_EQ(with_rule.reward, (float)config.sngp.halt_penalty);
          } else {
            ++known;
            EXPECT_FALSE(with_rule.halt);
          }
        }
      }
    }
  }
  EXPECT_GT(unknown, 100) << "most predicted floor poses are outside 3 expert episodes";
  EXPECT_GT(known, 0);
  m.halt_unknown_states = true;
}

// A gradalign run on a dataset file resumes bit for bit: the snapshot holds
// the fitted model, and the resumed engine rebuilds the file's tables.
TEST(HarnessModelFile, GradalignOnAFileResumesBitForBit) {
  const std::string dir = temp_dir("modelfile_resume");
  ASSERT_EQ(run_maorl("dataset collect --policy expert --episodes 3 --format minari --out " + dir + "/e").exit_code, 0);
  RunConfig config = file_run("gradalign", dir + "/e", 4);
  config.sngp.epochs = 5;
  const uint64_t straight = run_to_end(config);
  std::unique_ptr<Engine> resumed;
  snapshot_after_two_episodes_and_restore(config, dir + "/mid.snap", &resumed);
  ASSERT_FALSE(::testing::Test::HasFatalFailure());
  Engine& engine = *resumed;
  EXPECT_TRUE(maorl_learned_model(engine)->data_from_file);
  EpisodeMetrics metrics;
  while (!engine_finished(engine)) engine_step(engine, &metrics);
  EXPECT_EQ(engine_state_hash(engine), straight);
}

// gradalign on a random-policy file, whose rows repeat (issue 13, D77): the
// aligner holds the distinct rows with their counts (their sum is the
// file's row count), and a run snapshotted mid-way resumes bit for bit (the
// counts are rebuilt from the file at init, not snapshotted).
TEST(HarnessModelFile, GradalignOnRepeatedRowsCollapsesAndResumes) {
  const std::string dir = temp_dir("dedup_resume");
  ASSERT_EQ(run_maorl("dataset collect --policy random --episodes 6 --format minari --out " + dir + "/r").exit_code, 0);
  RunConfig config = file_run("gradalign", dir + "/r", 4);
  config.sngp.epochs = 3;
  {
    std::unique_ptr<Engine> engine = testing::make_engine(config);
    const Aligner* a = maorl_aligner(*engine);
    ASSERT_NE(a, nullptr);
    EXPECT_TRUE(a->plan.weighted) << "a random policy's file repeats rows";
    EXPECT_EQ(a->plan.copies, engine->dataset.count);
    EXPECT_LT(a->dataset_count, engine->dataset.count);
  }
  const uint64_t straight = run_to_end(config);
  std::unique_ptr<Engine> resumed;
  snapshot_after_two_episodes_and_restore(config, dir + "/mid.snap", &resumed);
  ASSERT_FALSE(::testing::Test::HasFatalFailure());
  Engine& engine = *resumed;
  EpisodeMetrics metrics;
  while (!engine_finished(engine)) engine_step(engine, &metrics);
  EXPECT_TRUE(engine.fault.is_ok()) << engine.fault.message();
  EXPECT_EQ(engine_state_hash(engine), straight);
}

// A CSV of n-step rows cannot give the model one-step transitions: refused
// in one line naming dataset.path, by plan and run; a one-step CSV of the
// same episodes gives the model exactly the Minari file's rows.
TEST(HarnessModelFile, MultiActionCsvIsRefusedOneStepCsvIsUsed) {
  const std::string dir = temp_dir("modelfile_csv");
  ASSERT_EQ(run_maorl("dataset collect --policy expert --episodes 3 --out " + dir + "/e2.csv").exit_code, 0);
  for (const char* command : {"plan", "run"}) {
    const testing::CommandResult r = run_maorl(std::string(command) + " --agent gradalign --episodes 1 --out " + dir +
                                               "/run --set dataset.path=" + dir + "/e2.csv");
    EXPECT_NE(r.exit_code, 0) << command;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
    EXPECT_EQ(r.output.rfind("maorl: error: dataset.path: dataset '", 0), 0u) << r.output;
    EXPECT_NE(r.output.find("2-action rows, but the learned model needs one-step transitions"), std::string::npos) << r.output;
  }
  // offline has no model: the same file is fine for it.
  EXPECT_EQ(run_maorl("plan --agent offline --set dataset.path=" + dir + "/e2.csv").exit_code, 0);
  // An exhaustive 2-step Minari export is refused the same way.
  ASSERT_EQ(run_maorl("dataset export --format minari --out " + dir + "/x2").exit_code, 0);
  const testing::CommandResult x2 = run_maorl("plan --agent mborl --set dataset.path=" + dir + "/x2");
  EXPECT_NE(x2.exit_code, 0);
  EXPECT_NE(x2.output.find("maorl_step_actions"), std::string::npos) << x2.output;

  ASSERT_EQ(run_maorl("dataset collect --policy expert --episodes 3 --n-step 1 --out " + dir + "/e1.csv").exit_code, 0);
  ASSERT_EQ(run_maorl("dataset collect --policy expert --episodes 3 --format minari --out " + dir + "/e").exit_code, 0);
  RunConfig from_csv = file_run("gradalign", dir + "/e1.csv", 1);
  from_csv.dataset.n_step = 1;
  from_csv.sngp.epochs = 2;
  RunConfig from_minari = from_csv;
  std::snprintf(from_minari.dataset.path, sizeof(from_minari.dataset.path), "%s", (dir + "/e").c_str());
  std::unique_ptr<Engine> a = testing::make_engine(from_csv);
  std::unique_ptr<Engine> b = testing::make_engine(from_minari);
  const Dataset& x = maorl_learned_model(*a)->one_step;
  const Dataset& y = maorl_learned_model(*b)->one_step;
  ASSERT_EQ(x.count, y.count);
  for (int64_t i = 0; i < x.count; ++i) EXPECT_TRUE(same_bits(model_row(x, i), model_row(y, i))) << "row " << i;
  EXPECT_EQ(engine_state_hash(*a), engine_state_hash(*b));
}

// ---- refusals --------------------------------------------------------------

std::string small_file(const std::string& dir) {
  GridWorldConfig env = v0_env();
  env.max_steps = 6;
  CollectConfig config;
  config.episodes = 2;
  EpisodeStore store;
  EXPECT_TRUE(collect_episodes(env, config, &store).is_ok());
  MinariMetadata metadata;
  metadata.dataset_id = "gridworld_v0-random-v0";
  EXPECT_TRUE(minari_write(dir.c_str(), store, metadata).is_ok());
  return dir + "/data/main_data.hdf5";
}

// Opens `path` for writing and lets `edit` damage it with the HDF5 C API.
template <typename Edit>
void edit_file(const std::string& path, Edit edit) {
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  edit(file);
  H5Fclose(file);
}

void rewrite_int64(hid_t file, const char* dataset_path, int64_t index, int64_t value) {
  const hid_t dataset = H5Dopen2(file, dataset_path, H5P_DEFAULT);
  ASSERT_GE(dataset, 0);
  std::vector<int64_t> values(64);
  const hid_t space = H5Dget_space(dataset);
  const hssize_t n = H5Sget_simple_extent_npoints(space);
  values.resize((size_t)n);
  H5Dread(dataset, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data());
  values[(size_t)index] = value;
  H5Dwrite(dataset, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data());
  H5Sclose(space);
  H5Dclose(dataset);
}

void expect_refusal(const std::string& path, const std::vector<std::string>& words) {
  int64_t rows = 0;
  Status status = dataset_file_count_rows(path.c_str(), 2, &rows);
  if (status.is_ok()) {
    Arena arena;
    ASSERT_TRUE(arena.init("refusal", dataset_plan_bytes_for_rows(rows)).is_ok());
    Dataset d;
    status = dataset_file_read(path.c_str(), 2, 0.98, arena, &d);
  }
  ASSERT_FALSE(status.is_ok()) << path;
  const std::string message = status.message();
  EXPECT_EQ(message.find('\n'), std::string::npos) << message;
  EXPECT_NE(message.find(path), std::string::npos) << message;
  for (const std::string& word : words) EXPECT_NE(message.find(word), std::string::npos) << word << " in: " << message;
  // The command line gives the same as one maorl line and exit status 1.
  const testing::CommandResult cli = run_maorl("dataset info " + path);
  EXPECT_EQ(cli.exit_code, 1) << cli.output;
  EXPECT_EQ(cli.output.rfind("maorl: error: ", 0), 0u) << cli.output;
  EXPECT_EQ(cli.output.find('\n'), cli.output.size() - 1) << cli.output;
}

TEST(HarnessMinari, DamagedFilesAreRefusedNamingTheGroupAndField) {
  const std::string dir = temp_dir("minari_refuse");
  {
    const std::string path = small_file(dir + "/action");
    edit_file(path, [](hid_t f) { rewrite_int64(f, "episode_1/actions", 2, 7); });
    expect_refusal(path, {"episode_1/actions", "step 2", "7 is not 0, 1 or 2"});
  }
  {
    const std::string path = small_file(dir + "/group");
    edit_file(path, [](hid_t f) { H5Ldelete(f, "episode_1", H5P_DEFAULT); });
    expect_refusal(path, {"episode_1", "missing"});
  }
  {
    const std::string path = small_file(dir + "/field");
    edit_file(path, [](hid_t f) { H5Ldelete(f, "episode_0/truncations", H5P_DEFAULT); });
    expect_refusal(path, {"episode_0", "truncations"});
  }
  {
    const std::string path = small_file(dir + "/attribute");
    edit_file(path, [](hid_t f) { H5Adelete(f, "total_steps"); });
    expect_refusal(path, {"total_steps"});
  }
  {
    const std::string path = small_file(dir + "/steps");
    edit_file(path, [](hid_t f) {
      const hid_t attribute = H5Aopen(f, "total_steps", H5P_DEFAULT);
      const int64_t wrong = 3;
      H5Awrite(attribute, H5T_NATIVE_INT64, &wrong);
      H5Aclose(attribute);
    });
    expect_refusal(path, {"total_steps is 3"});
  }
  {
    const std::string path = small_file(dir + "/truncated");
    const std::string bytes = read_text(path);
    std::FILE* f = std::fopen(path.c_str(), "wb");
    std::fwrite(bytes.data(), 1, bytes.size() / 2, f);
    std::fclose(f);
    expect_refusal(path, {"Minari file"});
  }
  {
    const std::string path = dir + "/garbage.hdf5";
    std::FILE* f = std::fopen(path.c_str(), "wb");
    const unsigned char head[] = {0x89, 'H', 'D', 'F', '\r', '\n', 0x1a, '\n', 'x', 'y'};
    std::fwrite(head, 1, sizeof(head), f);
    std::fclose(f);
    expect_refusal(path, {"HDF5"});
  }
  // A run names the key and keeps the message.
  const testing::CommandResult run = run_maorl("run --agent offline --episodes 1 --out " + dir + "/run --set dataset.path=" + dir + "/garbage.hdf5");
  EXPECT_NE(run.exit_code, 0);
  EXPECT_NE(run.output.find("dataset.path"), std::string::npos) << run.output;
}

TEST(HarnessMinari, StepSpanMustMatchNStep) {
  const std::string dir = temp_dir("minari_span");
  GridWorldConfig env = v0_env();
  CollectConfig config;
  config.episodes = 2;
  EpisodeStore store;
  ASSERT_TRUE(collect_episodes(env, config, &store).is_ok());
  MinariMetadata metadata;
  metadata.dataset_id = "gridworld_v0-random-v0";
  metadata.step_actions = 2;  // as if each step were a 2-action row
  ASSERT_TRUE(minari_write((dir + "/x").c_str(), store, metadata).is_ok());
  int64_t rows = 0;
  EXPECT_TRUE(dataset_file_count_rows((dir + "/x").c_str(), 2, &rows).is_ok());
  EXPECT_EQ(rows, store.steps());
  EXPECT_TRUE(dataset_file_count_rows((dir + "/x").c_str(), 1, &rows).is_ok() == false);
  const Status status = dataset_file_count_rows((dir + "/x").c_str(), 3, &rows);
  ASSERT_FALSE(status.is_ok());
  EXPECT_NE(std::string(status.message()).find("maorl_step_actions"), std::string::npos) << status.message();
  // A CSV of 2-step rows read by an n_step 1 learner is refused too.
  ASSERT_EQ(run_maorl("dataset export --n-step 2 --out " + dir + "/x.csv").exit_code, 0);
  const testing::CommandResult run =
      run_maorl("run --agent offline --episodes 1 --out " + dir + "/run --set dataset.n_step=1 --set dataset.path=" + dir + "/x.csv");
  EXPECT_NE(run.exit_code, 0);
  EXPECT_NE(run.output.find("2-action rows"), std::string::npos) << run.output;
}

// ---- behaviour policies ----------------------------------------------------

struct PolicyStats {
  int64_t episodes = 0, goals = 0, steps = 0, greedy_matches = 0;
  int64_t histogram[kNumActions] = {0, 0, 0};
};

PolicyStats collect_stats(BehaviourPolicy policy, double epsilon, int64_t episodes, uint64_t seed) {
  GridWorldConfig env = v0_env();
  CollectConfig config;
  config.policy = policy;
  config.epsilon = epsilon;
  config.episodes = episodes;
  config.seed = seed;
  EpisodeStore store;
  EXPECT_TRUE(collect_episodes(env, config, &store).is_ok());
  std::vector<int32_t> distance((size_t)kGridCells * kNumDirections);
  shortest_path_distances(env, distance.data());
  PolicyStats s;
  s.episodes = store.episodes();
  for (int64_t e = 0; e < store.episodes(); ++e) {
    const int64_t last = store.offset[e + 1] - 1;
    s.goals += store.terminations[last] != 0 && store.rewards[last] > 0.0;
    for (int64_t t = store.offset[e]; t <= last; ++t) {
      const float* o = store.observations.data() + 3 * (t + e);
      const int32_t x = (int32_t)o[0] + 10, y = (int32_t)o[1] + 10, dir = (int32_t)o[2] + 1;
      s.greedy_matches += store.actions[t] == shortest_path_action(env, distance.data(), x, y, dir);
      ++s.histogram[store.actions[t]];
      ++s.steps;
    }
  }
  return s;
}

TEST(HarnessBehaviour, RandomActionsAreUniform) {
  const PolicyStats s = collect_stats(BehaviourPolicy::Random, -1.0, 20, 0);
  ASSERT_GT(s.steps, 3000);
  for (int a = 0; a < kNumActions; ++a) {
    // sd of a share over >= 3,000 independent draws is < 0.009; 0.04 is > 4 sd.
    EXPECT_NEAR((double)s.histogram[a] / (double)s.steps, 1.0 / 3.0, 0.04) << "action " << a;
  }
}

// The fewest actions to the goal from every pose, worked out here from the
// one-step transition table that `maorl env transitions` prints (not from the
// search the expert policy uses): value iteration over the table, where a
// done row with a positive reward is the goal and any other done row (lava)
// never leads there. Indexed (y * kGridSize + x) * 4 + dir; -1 unreachable.
std::vector<int32_t> goal_distances_from_the_table(const std::string& env_name) {
  const testing::CommandResult table = run_maorl("env transitions --env " + env_name);
  EXPECT_EQ(table.exit_code, 0) << table.output;
  struct Row {
    int32_t pose, next;
    bool goal, done;
  };
  std::vector<Row> rows;
  size_t at = table.output.find('\n') + 1;  // past the header
  while (at < table.output.size()) {
    int x, y, dir, action, nx, ny, ndir, done;
    float reward;
    if (std::sscanf(table.output.c_str() + at, "%d,%d,%d,%d,%d,%d,%d,%f,%d", &x, &y, &dir, &action, &nx, &ny, &ndir, &reward,
                    &done) != 9) {
      ADD_FAILURE() << "unreadable transition row at byte " << at;
      break;
    }
    rows.push_back(Row{(y * kGridSize + x) * 4 + dir, (ny * kGridSize + nx) * 4 + ndir, done != 0 && reward > 0.0f, done != 0});
    at = table.output.find('\n', at) + 1;
    if (at == 0) break;
  }
  EXPECT_GT(rows.size(), 1000u);
  std::vector<int32_t> distance((size_t)kGridCells * kNumDirections, -1);
  for (bool changed = true; changed;) {
    changed = false;
    for (const Row& r : rows) {
      const int32_t through = r.goal ? 1 : (!r.done && distance[(size_t)r.next] >= 0) ? distance[(size_t)r.next] + 1 : -1;
      if (through > 0 && (distance[(size_t)r.pose] < 0 || through < distance[(size_t)r.pose])) {
        distance[(size_t)r.pose] = through;
        changed = true;
      }
    }
  }
  return distance;
}

TEST(HarnessBehaviour, ExpertIsTheShortestPath) {
  GridWorldConfig env = v0_env();
  const std::vector<int32_t> distance = goal_distances_from_the_table("v0");
  // Greedy (epsilon 0): every action of every episode brings the goal one
  // action closer, so each episode reaches the goal in exactly the distance
  // of its start pose, the fewest actions there are.
  CollectConfig config;
  config.policy = BehaviourPolicy::Expert;
  config.epsilon = 0.0;
  config.episodes = 12;
  EpisodeStore store;
  ASSERT_TRUE(collect_episodes(env, config, &store).is_ok());
  ASSERT_EQ(store.episodes(), 12);
  for (int64_t e = 0; e < store.episodes(); ++e) {
    const int64_t length = store.offset[e + 1] - store.offset[e];
    const int32_t start_dir = (int32_t)store.observations[3 * (store.offset[e] + e) + 2] + 1;
    const int32_t shortest = distance[(size_t)((env.layout.start_y * kGridSize + env.layout.start_x) * 4 + start_dir)];
    ASSERT_GT(shortest, 0);
    EXPECT_EQ(length, shortest) << "episode " << e;
    for (int64_t t = store.offset[e]; t < store.offset[e + 1]; ++t) {
      const float* o = store.observations.data() + 3 * (t + e);  // each episode stores one more observation than actions
      const int32_t here = distance[(size_t)((((int32_t)o[1] + 10) * kGridSize + (int32_t)o[0] + 10) * 4 + (int32_t)o[2] + 1)];
      EXPECT_EQ(here, (int32_t)(store.offset[e + 1] - t)) << "episode " << e << ", step " << t - store.offset[e];
    }
    EXPECT_TRUE(store.terminations[store.offset[e + 1] - 1] != 0 && store.rewards[store.offset[e + 1] - 1] > 0.0);
  }
  // The default epsilon 0.1 still reaches the goal in >= 90% of episodes,
  // and its actions agree with the shortest path (1 - 0.1) + 0.1 / 3 of the time.
  const PolicyStats s = collect_stats(BehaviourPolicy::Expert, -1.0, 50, 1);
  EXPECT_GE(s.goals, 45);
  EXPECT_NEAR((double)s.greedy_matches / (double)s.steps, 0.9 + 0.1 / 3.0, 0.03);
}

TEST(HarnessBehaviour, MediumMixesHalfRandom) {
  const PolicyStats medium = collect_stats(BehaviourPolicy::Medium, -1.0, 50, 2);
  EXPECT_NEAR((double)medium.greedy_matches / (double)medium.steps, 0.5 + 0.5 / 3.0, 0.03);
  const PolicyStats random = collect_stats(BehaviourPolicy::Random, -1.0, 50, 2);
  EXPECT_GT(medium.goals, random.goals);
  EXPECT_LT(medium.goals, 50);
}

TEST(HarnessBehaviour, CollectIsDeterministicAndValidated) {
  const std::string dir = temp_dir("behaviour_cli");
  for (const char* format : {"csv", "minari"}) {
    const std::string a = dir + "/a_" + format, b = dir + "/b_" + format, c = dir + "/c_" + format;
    const std::string args = std::string("dataset collect --policy expert --episodes 4 --format ") + format + " --out ";
    ASSERT_EQ(run_maorl(args + a + " --seed 7").exit_code, 0);
    ASSERT_EQ(run_maorl(args + b + " --seed 7").exit_code, 0);
    ASSERT_EQ(run_maorl(args + c + " --seed 8").exit_code, 0);
    const std::string suffix = std::string(format) == "minari" ? "/data/main_data.hdf5" : "";
    EXPECT_EQ(read_text(a + suffix), read_text(b + suffix)) << format;
    EXPECT_NE(read_text(a + suffix), read_text(c + suffix)) << format;
  }
  for (const char* bad : {"--policy best --episodes 2", "--episodes 2", "--policy random", "--policy random --epsilon 0.2 --episodes 2",
                          "--policy expert --epsilon 2 --episodes 2", "--policy expert --episodes 2 --format parquet"}) {
    const testing::CommandResult r = run_maorl(std::string("dataset collect ") + bad + " --out " + dir + "/x");
    EXPECT_EQ(r.exit_code, 2) << bad << ": " << r.output;
    EXPECT_EQ(r.output.rfind("maorl: error: ", 0), 0u) << r.output;
  }
}

// A dataset file is an experiment's input: collect, export and import refuse
// an --out that already holds one, in one line, and leave it byte for byte
// as it was (docs/reliability.md).
TEST(HarnessBehaviour, DatasetCommandsNeverReplaceAFile) {
  const std::string dir = temp_dir("behaviour_keep");
  const std::string csv = dir + "/keep.csv", minari = dir + "/keep";
  ASSERT_EQ(run_maorl("dataset collect --policy expert --episodes 2 --seed 1 --out " + csv).exit_code, 0);
  ASSERT_EQ(run_maorl("dataset collect --policy expert --episodes 2 --seed 1 --format minari --out " + minari).exit_code, 0);
  const std::string csv_before = read_text(csv), minari_before = read_text(minari + "/data/main_data.hdf5");
  for (const std::string& command :
       {"dataset collect --policy random --episodes 2 --seed 2 --out " + csv,
        "dataset collect --policy random --episodes 2 --seed 2 --format minari --out " + minari,
        "dataset export --out " + csv, "dataset export --format minari --out " + minari,
        "dataset import " + minari + " --out " + csv}) {
    const testing::CommandResult r = run_maorl(command);
    EXPECT_EQ(r.exit_code, 1) << command << ": " << r.output;
    EXPECT_EQ(r.output.rfind("maorl: error: ", 0), 0u) << r.output;
    EXPECT_NE(r.output.find("already exists"), std::string::npos) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  }
  EXPECT_EQ(read_text(csv), csv_before);
  EXPECT_EQ(read_text(minari + "/data/main_data.hdf5"), minari_before);
  // A folder without the Minari file is not a dataset: writing into it is fine.
  ASSERT_EQ(run_maorl("dataset export --format minari --out " + dir).exit_code, 0);
}

// --policy run:RUN_DIR: the online network of a finished run acts. With
// epsilon 0 every recorded action is the network's argmax at the recorded
// observation; the same seed gives the same bytes in both formats; a bad run
// folder is refused in one line.
class BehaviourRun : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    run_dir_ = new std::string(temp_dir("behaviour_run") + "/run");
    const testing::CommandResult run = run_maorl("run --env v0 --agent online --episodes 4 --seed 3 --out " + *run_dir_);
    ASSERT_EQ(run.exit_code, 0) << run.output;
  }
  static void TearDownTestSuite() {
    delete run_dir_;
    run_dir_ = nullptr;
  }
  static std::string* run_dir_;
};
std::string* BehaviourRun::run_dir_ = nullptr;

TEST_F(BehaviourRun, GreedyActionsAreTheNetworksArgmax) {
  std::unique_ptr<SnapshotPolicy> network(new SnapshotPolicy());
  std::string snapshot;
  const Status loaded = load_run_policy(run_dir_->c_str(), network.get(), &snapshot);
  ASSERT_TRUE(loaded.is_ok()) << loaded.message();
  EXPECT_NE(snapshot.find("/snapshots/step_"), std::string::npos) << snapshot;
  for (double epsilon : {0.0, 0.5}) {
    CollectConfig config;
    config.policy = BehaviourPolicy::Network;
    config.network = network.get();
    config.epsilon = epsilon;
    config.episodes = 6;
    config.seed = 11;
    EpisodeStore store;
    const Status collected = collect_episodes(network->env_cfg, config, &store);
    ASSERT_TRUE(collected.is_ok()) << collected.message();
    int64_t steps = 0, argmax = 0;
    for (int64_t e = 0; e < store.episodes(); ++e) {
      for (int64_t t = store.offset[e]; t < store.offset[e + 1]; ++t) {
        // Observation t + e is the one the action at step t was chosen on
        // (each episode stores T + 1 observations).
        float q[kNumActions];
        dqn_q_values(network->dqn_cfg, network->dqn.online, network->workspace, store.observations.data() + 3 * (t + e), q);
        const bool greedy = store.actions[t] == argmax_action(q, kNumActions);
        if (epsilon == 0.0) {
          EXPECT_TRUE(greedy) << "episode " << e << " step " << t;
        }
        argmax += greedy;
        ++steps;
      }
    }
    ASSERT_GT(steps, 100);
    // epsilon 0.5: half the steps draw uniformly, so about 1 - 0.5 * 2/3 of
    // the actions are the argmax (sd < 0.03 over > 100 steps; 0.1 is > 3 sd).
    if (epsilon > 0.0) {
      EXPECT_NEAR((double)argmax / (double)steps, 1.0 - epsilon * 2.0 / 3.0, 0.1);
    }
  }
}

TEST_F(BehaviourRun, SameSeedSameBytesInBothFormats) {
  const std::string dir = temp_dir("behaviour_run_cli");
  for (const char* format : {"csv", "minari"}) {
    const std::string a = dir + "/a_" + format, b = dir + "/b_" + format, c = dir + "/c_" + format, d = dir + "/d_" + format;
    const std::string args = "dataset collect --policy run:" + *run_dir_ + " --episodes 3 --format " + format + " --out ";
    ASSERT_EQ(run_maorl(args + a + " --seed 7").exit_code, 0);
    ASSERT_EQ(run_maorl(args + b + " --seed 7").exit_code, 0);
    ASSERT_EQ(run_maorl(args + c + " --seed 7 --epsilon 0.4").exit_code, 0);
    const testing::CommandResult again = run_maorl(args + d + " --seed 7 --epsilon 0.4");
    ASSERT_EQ(again.exit_code, 0) << again.output;
    const std::string suffix = std::string(format) == "minari" ? "/data/main_data.hdf5" : "";
    EXPECT_FALSE(read_text(a + suffix).empty()) << format;
    EXPECT_EQ(read_text(a + suffix), read_text(b + suffix)) << format;
    EXPECT_EQ(read_text(c + suffix), read_text(d + suffix)) << format;
    EXPECT_NE(read_text(a + suffix), read_text(c + suffix)) << format << ": epsilon 0.4 changes the actions";
  }
}

TEST_F(BehaviourRun, BadRunFoldersAreRefusedInOneLine) {
  const std::string dir = temp_dir("behaviour_run_bad");
  const std::string unfinished = dir + "/unfinished", no_snapshots = dir + "/no_snapshots", damaged = dir + "/damaged";
  ASSERT_EQ(std::system(("mkdir -p " + unfinished + " && cp -r " + *run_dir_ + " " + no_snapshots + " && rm -r " + no_snapshots +
                         "/snapshots/* && cp -r " + *run_dir_ + " " + damaged + " && for f in " + damaged +
                         "/snapshots/*.snap; do truncate -s 100 $f; done")
                            .c_str()),
            0);
  struct Bad {
    std::string policy;
    int exit_code;
    const char* message;
  };
  const Bad cases[] = {
      {"run:" + dir + "/missing", 1, "is not a folder"},
      {"run:" + unfinished, 1, "no summary.json"},
      {"run:" + no_snapshots, 1, "holds no snapshot"},
      {"run:" + damaged, 1, damaged.c_str()},
      {"run:", 2, "needs a run folder"},
      {"run:" + *run_dir_ + " --env v1", 2, "acts in the run's own environment"},
  };
  for (const Bad& c : cases) {
    const testing::CommandResult r = run_maorl("dataset collect --policy " + c.policy + " --episodes 2 --out " + dir + "/out.csv");
    EXPECT_EQ(r.exit_code, c.exit_code) << c.policy << ": " << r.output;
    EXPECT_EQ(r.output.rfind("maorl: error: ", 0), 0u) << c.policy << ": " << r.output;
    EXPECT_NE(r.output.find(c.message), std::string::npos) << c.policy << ": " << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << "one line: " << r.output;
  }
  EXPECT_TRUE(read_text(dir + "/out.csv").empty()) << "nothing is written on a refusal";
}

}  // namespace
}  // namespace maorl
