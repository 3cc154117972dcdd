#include <gtest/gtest.h>

#include <string>

#include "core/config.h"

namespace maorl {
namespace {

struct Settings {
  int32_t episodes = 300;
  double gamma = 0.98;
  bool snap = true;
  char agent[32] = "gradalign";
};

const char* const kAgents[] = {"online", "offline", "gradalign", nullptr};

struct Table {
  Settings s;
  ConfigBinding b[4];
  Table() {
    b[0] = {"run", "episodes", ConfigType::Int32, &s.episodes, 1, 100000, nullptr, 0, "training episodes"};
    b[1] = {"dqn", "gamma", ConfigType::Double, &s.gamma, 0.0, 1.0, nullptr, 0, "discount"};
    b[2] = {"sngp", "snap", ConfigType::Bool, &s.snap, 0, 0, nullptr, 0, "snap to lattice"};
    b[3] = {"run", "agent", ConfigType::Choice, s.agent, 0, 0, kAgents, 32, "agent"};
  }
  Status apply(const std::string& text) { return config_apply_toml(text.data(), text.size(), "test.toml", b, 4); }
};

TEST(Config, AppliesValidFile) {
  Table t;
  Status status = t.apply("[run]\nepisodes = 12\nagent = \"online\"\n[dqn]\ngamma = 0.5\n[sngp]\nsnap = false\n");
  ASSERT_TRUE(status.is_ok()) << status.message();
  EXPECT_EQ(t.s.episodes, 12);
  EXPECT_EQ(t.s.gamma, 0.5);
  EXPECT_FALSE(t.s.snap);
  EXPECT_STREQ(t.s.agent, "online");
}

void expect_error(const std::string& text, const std::string& needle) {
  Table t;
  Status status = t.apply(text);
  ASSERT_FALSE(status.is_ok()) << "accepted: " << text;
  EXPECT_NE(std::string(status.message()).find(needle), std::string::npos) << status.message();
}

TEST(Config, RejectsUnknownKeyWithPosition) {
  expect_error("[run]\nepisodes = 3\nepisodez = 4\n", "test.toml: line 3, column 12: unknown key run.episodez");
}

TEST(Config, RejectsUnknownTable) { expect_error("[runn]\nepisodes = 3\n", "unknown table [runn]"); }

TEST(Config, RejectsWrongType) {
  expect_error("[run]\nepisodes = \"many\"\n", "line 2");
  expect_error("[run]\nepisodes = \"many\"\n", "run.episodes must be an integer");
  expect_error("[dqn]\ngamma = true\n", "dqn.gamma must be a number");
  expect_error("[sngp]\nsnap = 1\n", "sngp.snap must be true or false");
  expect_error("[run]\nepisodes = 2.5\n", "run.episodes must be an integer");
}

TEST(Config, RejectsOutOfRange) {
  expect_error("[run]\nepisodes = 0\n", "run.episodes = 0 is out of range");
  expect_error("[dqn]\ngamma = 1.5\n", "dqn.gamma = 1.5 is out of range");
  expect_error("[dqn]\ngamma = nan\n", "finite");
  expect_error("[run]\nagent = \"magic\"\n", "is not one of: online, offline, gradalign");
}

TEST(Config, RejectsSyntaxErrorWithPosition) { expect_error("[run\nepisodes = 3\n", "test.toml: line 1"); }

TEST(Config, RejectsTopLevelKey) { expect_error("episodes = 3\n", "must be a table"); }

TEST(Config, WrittenConfigReadsBackIdentically) {
  Table t;
  ASSERT_TRUE(t.apply("[dqn]\ngamma = 0.1\n[run]\nagent = \"offline\"\n").is_ok());
  char text[4096];
  const int64_t n = config_write_toml(t.b, 4, text, sizeof(text));
  ASSERT_GT(n, 0);
  Table u;
  u.s.episodes = 1;
  u.s.gamma = 0.7;
  Status status = u.apply(std::string(text, (size_t)n));
  ASSERT_TRUE(status.is_ok()) << status.message() << "\n" << text;
  EXPECT_EQ(u.s.gamma, 0.1);
  EXPECT_EQ(u.s.episodes, 300);
  EXPECT_STREQ(u.s.agent, "offline");
  EXPECT_EQ(config_hash(t.b, 4), config_hash(u.b, 4));
  u.s.episodes = 301;
  EXPECT_NE(config_hash(t.b, 4), config_hash(u.b, 4));
}

TEST(Config, SetFromStringValidates) {
  Table t;
  EXPECT_TRUE(config_set_from_string(t.b, 4, "run", "episodes", "9").is_ok());
  EXPECT_EQ(t.s.episodes, 9);
  EXPECT_FALSE(config_set_from_string(t.b, 4, "run", "episodes", "9x").is_ok());
  EXPECT_FALSE(config_set_from_string(t.b, 4, "run", "episodes", "-1").is_ok());
  EXPECT_FALSE(config_set_from_string(t.b, 4, "run", "nope", "1").is_ok());
}

}  // namespace
}  // namespace maorl
