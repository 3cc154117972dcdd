// The named dataset suite (harness/cli/dataset_suite.h, docs/decisions.md
// D85): each name's content is what its documentation says (the same rows
// as `maorl dataset collect` or `export` with the documented seed, episodes
// and options), a run by name is the run on that file, existing files are
// kept or refused but never replaced, unknown names are refused with the
// list, and a --datasets sweep gains a dataset column and compares agents
// only within a dataset.
#include <gtest/gtest.h>

#include <string>

#include "harness/io/dataset_names.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

using testing::read_text;
using testing::run_maorl;

std::string without_last_column(const std::string& csv) {
  std::string out;
  size_t start = 0;
  while (start < csv.size()) {
    const size_t end = csv.find('\n', start);
    const std::string line = csv.substr(start, end - start);
    out += line.substr(0, line.rfind(',')) + "\n";
    if (end == std::string::npos) break;
    start = end + 1;
  }
  return out;
}

// The suite of v1 but its replay dataset, written once per test process
// (CTest runs each test in its own, so the replay dataset, whose online run
// of 300 episodes is most of the suite's cost, is written only by its test).
class DatasetSuite : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string(testing::temp_dir("dataset_suite"));
    const testing::CommandResult r =
        run_maorl("dataset suite --envs v1 --names exhaustive,expert,medium,random,mixed --out " + *dir_ + "/suite");
    ASSERT_EQ(r.exit_code, 0) << r.output;
  }
  static void TearDownTestSuite() { delete dir_; }
  static std::string folder(const char* name) { return dataset_suite_folder((*dir_ + "/suite").c_str(), "v1", name); }
  // The file's n-step rows as the engine reads them, as CSV text.
  static std::string rows_csv(const std::string& dataset, const std::string& tag) {
    const std::string csv = *dir_ + "/" + tag + ".csv";
    const testing::CommandResult r = run_maorl("dataset import " + dataset + " --out " + csv);
    EXPECT_EQ(r.exit_code, 0) << r.output;
    return read_text(csv);
  }
  static std::string* dir_;
};
std::string* DatasetSuite::dir_ = nullptr;

TEST_F(DatasetSuite, BehaviourDatasetsAreTheDocumentedCollections) {
  for (const char* policy : {"expert", "medium", "random"}) {
    const std::string collected = *dir_ + "/collected_" + policy;
    const testing::CommandResult r = run_maorl(std::string("dataset collect --env v1 --policy ") + policy +
                                               " --episodes 100 --seed 0 --format minari --out " + collected);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const std::string suite_rows = rows_csv(folder(policy), std::string("suite_") + policy);
    EXPECT_GT(suite_rows.size(), 1000u) << policy;
    EXPECT_EQ(suite_rows, rows_csv(collected, std::string("collected_") + policy)) << policy;
  }
}

TEST_F(DatasetSuite, MixedIsRandomThenExpert) {
  const std::string mixed = rows_csv(folder("mixed"), "mixed");
  const std::string random = rows_csv(folder("random"), "random");
  const std::string expert = rows_csv(folder("expert"), "expert");
  const size_t header = expert.find('\n') + 1;
  EXPECT_EQ(mixed, random + expert.substr(header));
}

TEST_F(DatasetSuite, ExhaustiveIsTheOfflineAgentsGeneratedDataset) {
  const std::string exported = *dir_ + "/exported.csv";
  const testing::CommandResult r = run_maorl("dataset export --env v1 --include-lava-actions --out " + exported);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(rows_csv(folder("exhaustive"), "exhaustive"), read_text(exported));
}

TEST_F(DatasetSuite, ReplayIsTheOnlineRunsLastReplayCapacitySteps) {
  const testing::CommandResult r = run_maorl("dataset suite --envs v1 --names replay --out " + *dir_ + "/suite");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // v1's replay capacity is 8000 (docs/decisions.md D9), counted in single steps.
  const testing::CommandResult info = run_maorl("dataset info " + folder("replay") + " --n-step 1");
  ASSERT_EQ(info.exit_code, 0) << info.output;
  EXPECT_NE(info.output.find("transitions=8000\n"), std::string::npos) << info.output;
  const std::string metadata = read_text(folder("replay") + "/data/metadata.json");
  EXPECT_NE(metadata.find("\"gridworld-v1/replay-v0\""), std::string::npos) << metadata;
}

TEST_F(DatasetSuite, ExistingDatasetsAreKeptAndForeignOnesRefused) {
  const testing::CommandResult again = run_maorl("dataset suite --envs v1 --names expert,medium --out " + *dir_ + "/suite");
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("kept"), std::string::npos) << again.output;
  EXPECT_EQ(again.output.find("wrote"), std::string::npos) << again.output;
  // The expert dataset in medium's folder is refused, and left where it is.
  const std::string other = *dir_ + "/other";
  const std::string target = dataset_suite_folder(other.c_str(), "v1", "medium");
  ASSERT_EQ(std::system(("mkdir -p " + target + " && cp -r " + folder("expert") + "/data " + target + "/").c_str()), 0);
  const std::string before = read_text(target + "/data/main_data.hdf5");
  const testing::CommandResult refused = run_maorl("dataset suite --envs v1 --names medium --out " + other);
  EXPECT_EQ(refused.exit_code, 1) << refused.output;
  EXPECT_NE(refused.output.find("holds dataset 'gridworld-v1/expert-v0', not 'gridworld-v1/medium-v0'"), std::string::npos)
      << refused.output;
  EXPECT_EQ(read_text(target + "/data/main_data.hdf5"), before);
}

TEST_F(DatasetSuite, UnknownNamesAreRefusedWithTheList) {
  const char* list = "exhaustive, expert, medium, random, mixed, replay";
  for (const std::string& args : {std::string("dataset suite --names nope --out ") + *dir_ + "/x",
                                  std::string("plan --env v1 --agent offline --set dataset.name=nope"),
                                  std::string("sweep --envs v1 --agents offline --seeds 0 --datasets nope --out ") + *dir_ + "/y"}) {
    const testing::CommandResult r = run_maorl(args);
    EXPECT_NE(r.exit_code, 0) << args;
    EXPECT_NE(r.output.find(list), std::string::npos) << args << ": " << r.output;
  }
}

TEST_F(DatasetSuite, ARunByNameIsTheRunOnItsFile) {
  const std::string suite = *dir_ + "/suite";
  const std::string by_name = *dir_ + "/by_name";
  const std::string by_path = *dir_ + "/by_path";
  const testing::CommandResult a = run_maorl("run --env v1 --agent cql --episodes 2 --set dataset.name=medium --set dataset.suite=" +
                                             suite + " --out " + by_name);
  ASSERT_EQ(a.exit_code, 0) << a.output;
  const testing::CommandResult b =
      run_maorl("run --env v1 --agent cql --episodes 2 --set dataset.path=" + folder("medium") + " --out " + by_path);
  ASSERT_EQ(b.exit_code, 0) << b.output;
  // Every column but the state hash, which holds the configuration's hash
  // (dataset.name is in it, dataset.path is not).
  const std::string named = without_last_column(testing::metrics_without_wall_time(read_text(by_name + "/metrics.csv")));
  EXPECT_GT(named.size(), 200u);
  EXPECT_EQ(named, without_last_column(testing::metrics_without_wall_time(read_text(by_path + "/metrics.csv"))));
  // The run's own config.toml names both, and runs again.
  const std::string config = read_text(by_name + "/config.toml");
  EXPECT_NE(config.find("name = \"medium\""), std::string::npos) << config;
  const testing::CommandResult again = run_maorl("plan --config " + by_name + "/config.toml");
  EXPECT_EQ(again.exit_code, 0) << again.output;
  // A name and another path are two datasets.
  const testing::CommandResult both = run_maorl("plan --env v1 --agent cql --set dataset.name=medium --set dataset.path=" +
                                                folder("expert"));
  EXPECT_EQ(both.exit_code, 2) << both.output;
  EXPECT_NE(both.output.find("name two datasets"), std::string::npos) << both.output;
}

TEST_F(DatasetSuite, ARunWritesAMissingNamedDatasetFirst) {
  const std::string suite = *dir_ + "/fresh_suite";
  const testing::CommandResult r = run_maorl("plan --env v1 --agent offline --set dataset.name=expert --set dataset.suite=" + suite);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("wrote the expert dataset"), std::string::npos) << r.output;
  EXPECT_EQ(rows_csv(dataset_suite_folder(suite.c_str(), "v1", "expert"), "fresh"), rows_csv(folder("expert"), "expert2"));
}

TEST_F(DatasetSuite, ASweepOverDatasetsComparesWithinADataset) {
  const std::string out = *dir_ + "/sweep";
  const testing::CommandResult r =
      run_maorl("sweep --envs v1 --agents offline,cql --datasets expert,exhaustive --seeds 0-1 --episodes 2 --jobs 2 --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string table = read_text(out + "/table.csv");
  EXPECT_EQ(table.rfind("dataset,env,agent,", 0), 0u) << table;
  EXPECT_NE(table.find("\nexpert,v1,cql,"), std::string::npos) << table;
  EXPECT_NE(table.find("\nexhaustive,v1,offline,"), std::string::npos) << table;
  // 2 datasets x 2 ordered pairs x 2 scores, never across datasets.
  const std::string improvement = read_text(out + "/improvement.csv");
  EXPECT_EQ(improvement.rfind("env,dataset,agent_x,agent_y,", 0), 0u) << improvement;
  size_t lines = 0;
  for (char c : improvement) lines += c == '\n';
  EXPECT_EQ(lines, 1u + 2 * 2 * 2) << improvement;
  // The runs read the suite the sweep wrote into OUT/datasets.
  EXPECT_NE(read_text(out + "/expert/runs/v1-cql-seed0/config.toml").find(out + "/datasets"), std::string::npos);
}

}  // namespace
}  // namespace maorl
