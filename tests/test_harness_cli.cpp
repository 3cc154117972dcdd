// The maorl command-line contract: run/resume/verify outputs, and bad input
// getting one clear line and a non-zero exit without touching anything.
#include <gtest/gtest.h>

#include <dirent.h>
#include <sys/stat.h>

#include <algorithm>
#include <string>
#include <vector>

#include "core/hash.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

using testing::read_text;
using testing::run_maorl;

bool exists(const std::string& path) {
  struct stat info;
  return ::stat(path.c_str(), &info) == 0;
}

std::vector<std::string> snapshots_in(const std::string& dir) {
  std::vector<std::string> names;
  DIR* d = ::opendir((dir + "/snapshots").c_str());
  if (d == nullptr) return names;
  while (dirent* e = ::readdir(d)) {
    std::string n = e->d_name;
    if (n.size() > 5 && n.substr(n.size() - 5) == ".snap") names.push_back(dir + "/snapshots/" + n);
  }
  ::closedir(d);
  std::sort(names.begin(), names.end());
  return names;
}

std::string last_line(const std::string& text) {
  std::string t = text;
  while (!t.empty() && t.back() == '\n') t.pop_back();
  const size_t nl = t.find_last_of('\n');
  return nl == std::string::npos ? t : t.substr(nl + 1);
}

void expect_one_line_error(const testing::CommandResult& r, const std::string& needle) {
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  EXPECT_EQ(r.output.rfind("maorl: error: ", 0), 0u) << r.output;
  EXPECT_NE(r.output.find(needle), std::string::npos) << r.output;
}

void write_text(const std::string& path, const std::string& text) {
  FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  std::fwrite(text.data(), 1, text.size(), f);
  std::fclose(f);
}

class Cli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new std::string(testing::temp_dir("cli"));
    const testing::CommandResult r =
        run_maorl("run --agent online --episodes 3 --seed 2 --snapshot-every 700 --out " + *root_ + "/a");
    ASSERT_EQ(r.exit_code, 0) << r.output;
    run_output_ = new std::string(r.output);
  }
  static std::string* root_;
  static std::string* run_output_;
};
std::string* Cli::root_ = nullptr;
std::string* Cli::run_output_ = nullptr;

TEST_F(Cli, RunWritesTheRunFolder) {
  const std::string dir = *root_ + "/a";
  const std::string line = last_line(*run_output_);
  ASSERT_EQ(line.rfind("state_hash=0x", 0), 0u) << line;
  EXPECT_EQ(line.size(), std::string("state_hash=0x").size() + 16);
  const std::string summary = read_text(dir + "/summary.json");
  EXPECT_NE(summary.find("\"state_hash\": \"" + line.substr(11) + "\""), std::string::npos) << summary;
  EXPECT_NE(summary.find("\"final_greedy_return\""), std::string::npos);
  EXPECT_NE(summary.find("\"episodes\": 3"), std::string::npos);
  const std::string metrics = read_text(dir + "/metrics.csv");
  EXPECT_EQ(std::count(metrics.begin(), metrics.end(), '\n'), 4);
  EXPECT_EQ(metrics.rfind("episode,steps,global_step,train_return", 0), 0u);
  EXPECT_TRUE(exists(dir + "/config.toml"));
  EXPECT_GE(snapshots_in(dir).size(), 2u);
}

TEST_F(Cli, SecondRunIntoSameFolderIsRefusedAndChangesNothing) {
  const std::string dir = *root_ + "/a";
  const std::string before = read_text(dir + "/metrics.csv");
  const testing::CommandResult r = run_maorl("run --agent online --episodes 1 --out " + dir);
  expect_one_line_error(r, "already holds a run");
  EXPECT_EQ(read_text(dir + "/metrics.csv"), before);
}

TEST_F(Cli, ResumeFromEverySnapshotReproducesTheRun) {
  const std::string dir = *root_ + "/a";
  const std::string expected_hash = last_line(*run_output_);
  const std::string metrics = testing::metrics_without_wall_time(read_text(dir + "/metrics.csv"));
  const std::vector<std::string> snaps = snapshots_in(dir);
  for (size_t i = 0; i + 1 < snaps.size(); ++i) {
    const std::string out = *root_ + "/resumed" + std::to_string(i);
    const testing::CommandResult r = run_maorl("resume " + snaps[i] + " --out " + out);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_EQ(last_line(r.output), expected_hash) << "resume from " << snaps[i];
    // Every row the resumed run wrote equals the same row of the original.
    const std::string resumed = testing::metrics_without_wall_time(read_text(out + "/metrics.csv"));
    const size_t header_end = resumed.find('\n') + 1;
    const std::string rows = resumed.substr(header_end);
    EXPECT_NE(metrics.find(rows), std::string::npos) << "rows differ after resuming from " << snaps[i];
  }
}

TEST_F(Cli, VerifyReplaysEverySegment) {
  const testing::CommandResult r = run_maorl("verify " + *root_ + "/a");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("mismatches=0"), std::string::npos) << r.output;
}

TEST_F(Cli, BadSnapshotsAreRefusedWithOneLine) {
  const std::vector<std::string> snaps = snapshots_in(*root_ + "/a");
  ASSERT_FALSE(snaps.empty());
  const std::string good = read_text(snaps[0]);
  const std::string bad_dir = *root_ + "/bad";
  ::mkdir(bad_dir.c_str(), 0755);

  std::string flipped = good;
  flipped[flipped.size() / 2] ^= 0x20;
  write_text(bad_dir + "/flipped.snap", flipped);
  expect_one_line_error(run_maorl("resume " + bad_dir + "/flipped.snap --out " + bad_dir + "/o1"), "corrupt");
  EXPECT_FALSE(exists(bad_dir + "/o1"));

  write_text(bad_dir + "/truncated.snap", good.substr(0, good.size() - 10));
  expect_one_line_error(run_maorl("resume " + bad_dir + "/truncated.snap --out " + bad_dir + "/o2"), "truncated");
  EXPECT_FALSE(exists(bad_dir + "/o2"));

  write_text(bad_dir + "/foreign.snap", "hello, I am not a snapshot but I am long enough to be read as one....");
  expect_one_line_error(run_maorl("resume " + bad_dir + "/foreign.snap"), "not a maorl snapshot");

  expect_one_line_error(run_maorl("resume " + bad_dir + "/missing.snap"), "cannot open snapshot");
}

TEST_F(Cli, VerifyRefusesSnapshotOfAnotherConfiguration) {
  const std::string other = *root_ + "/other";
  ASSERT_EQ(run_maorl("run --agent online --episodes 1 --seed 5 --out " + other).exit_code, 0);
  // Plant run a's first snapshot into run other's folder.
  const std::vector<std::string> snaps = snapshots_in(*root_ + "/a");
  write_text(other + "/snapshots/step_000000000001.snap", read_text(snaps[0]));
  const testing::CommandResult r = run_maorl("verify " + other);
  expect_one_line_error(r, "different configuration");
}

TEST_F(Cli, VerifyDetectsATamperedRun) {
  const std::string dir = *root_ + "/tamper";
  ASSERT_EQ(run_maorl("run --agent offline --episodes 2 --seed 3 --snapshot-every 100 --out " + dir).exit_code, 0);
  const std::vector<std::string> snaps = snapshots_in(dir);
  ASSERT_GE(snaps.size(), 3u);
  // A snapshot whose recorded state hash is wrong but whose container is
  // intact (header checksum recomputed): the replay must catch it.
  std::string bytes = read_text(snaps[1]);
  bytes[32] ^= 0x01;  // first byte of the recorded state hash
  const uint64_t checksum = hash_bytes(bytes.data(), 40);
  std::memcpy(bytes.data() + 40, &checksum, 8);
  write_text(snaps[1], bytes);
  const testing::CommandResult r = run_maorl("verify " + dir);
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("MISMATCH"), std::string::npos) << r.output;
}

TEST_F(Cli, VerifyDetectsASnapshotUnderTheWrongName) {
  const std::string dir = *root_ + "/renamed";
  ASSERT_EQ(run_maorl("run --agent offline --episodes 2 --seed 3 --snapshot-every 100 --out " + dir).exit_code, 0);
  const std::vector<std::string> snaps = snapshots_in(dir);
  ASSERT_GE(snaps.size(), 3u);
  write_text(snaps[1], read_text(snaps[2]));
  const testing::CommandResult r = run_maorl("verify " + dir);
  EXPECT_NE(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("MISMATCH"), std::string::npos) << r.output;
}

TEST(CliInput, UnknownFlagAndBadValues) {
  expect_one_line_error(run_maorl("run --episodez 3"), "does not know the option");
  expect_one_line_error(run_maorl("run --agent magic"), "is not one of");
  expect_one_line_error(run_maorl("run --episodes -4"), "out of range");
  expect_one_line_error(run_maorl("run --seed abc"), "expects an integer");
  expect_one_line_error(run_maorl("frobnicate"), "unknown command");
  expect_one_line_error(run_maorl("run --env /nonexistent/map.txt --agent online"), "map.txt");
}

TEST(CliInput, BadConfigFileNamesKeyAndLine) {
  const std::string dir = testing::temp_dir("cfg");
  write_text(dir + "/c.toml", "[dqn]\nlr = 0.001\nbatchsize = 32\n");
  expect_one_line_error(run_maorl("run --config " + dir + "/c.toml"), "line 3, column 13: unknown key dqn.batchsize");
  write_text(dir + "/d.toml", "[dqn]\ngamma = 2.0\n");
  expect_one_line_error(run_maorl("plan --config " + dir + "/d.toml"), "dqn.gamma = 2 is out of range");
}

TEST(CliInput, PlanPrintsComponentsAndTotal) {
  const testing::CommandResult r = run_maorl("plan --agent online");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("replay"), std::string::npos);
  EXPECT_NE(r.output.find("total_bytes="), std::string::npos);
}

}  // namespace
}  // namespace maorl
