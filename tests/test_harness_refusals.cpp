// Inputs that once reached an assertion (docs/reliability.md "Assertions and
// abort paths"): each is now refused with one line naming the key or file.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <sys/stat.h>
#include <string>

#include "harness/engine/engine.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

using testing::CommandResult;
using testing::run_maorl;

bool path_exists(const std::string& path) {
  struct stat info;
  return ::stat(path.c_str(), &info) == 0;
}

void write_text(const std::string& path, const std::string& text) {
  FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr) << path;
  std::fwrite(text.data(), 1, text.size(), f);
  std::fclose(f);
}

int error_lines(const std::string& output) {
  int count = 0;
  for (size_t at = output.find("maorl: error:"); at != std::string::npos; at = output.find("maorl: error:", at + 1)) ++count;
  return count;
}

TEST(Refusals, SngpHiddenBelowTheInputsIsRefusedNamingTheKey) {
  // Before: "internal assertion failed: cfg.input_dim <= h (models/sngp.cpp)" and SIGABRT.
  const std::string dir = testing::temp_dir("refuse_hidden");
  const CommandResult r = run_maorl("run --agent gradalign --episodes 1 --set sngp.hidden=3 --out " + dir + "/run");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_EQ(error_lines(r.output), 1) << r.output;
  EXPECT_NE(r.output.find("sngp.hidden = 3"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("assertion"), std::string::npos) << r.output;
  // A trained input layer has no isometry to keep, and an agent without a
  // learned model does not read the key: both run.
  EXPECT_EQ(run_maorl("plan --agent gradalign --set sngp.hidden=3 --set sngp.train_input_layer=true").exit_code, 0);
  EXPECT_EQ(run_maorl("plan --agent online --set sngp.hidden=3").exit_code, 0);
}

TEST(Refusals, AForgedSnapshotWithAPoseOffTheGridIsRefused) {
  // A snapshot whose checksums and state hash were recomputed over an edited
  // pose: engine_write_snapshot of an edited engine writes exactly that.
  RunConfig config = testing::make_config("v0", "online", 3, 2);
  auto engine = testing::make_engine(config);
  for (int i = 0; i < 40; ++i) engine_step(*engine, nullptr);
  ASSERT_EQ(engine->run.in_episode[0], 1);
  const std::string dir = testing::temp_dir("refuse_forged");
  const std::string path = dir + "/forged.snap";
  engine->train_env.x[0] = 40;
  ASSERT_TRUE(engine_write_snapshot(*engine, path.c_str()).is_ok());
  auto fresh = std::make_unique<Engine>();
  ASSERT_TRUE(engine_init(config, false, fresh.get()).is_ok());
  const Status restored = engine_restore_snapshot(*fresh, path.c_str());
  ASSERT_FALSE(restored.is_ok());
  EXPECT_NE(std::strstr(restored.message(), "outside the grid"), nullptr) << restored.message();
  EXPECT_NE(std::strstr(restored.message(), path.c_str()), nullptr) << restored.message();

  engine->train_env.x[0] = 1;  // the wall border
  engine->train_env.y[0] = 0;
  ASSERT_TRUE(engine_write_snapshot(*engine, path.c_str()).is_ok());
  auto again = std::make_unique<Engine>();
  ASSERT_TRUE(engine_init(config, false, again.get()).is_ok());
  const Status on_wall = engine_restore_snapshot(*again, path.c_str());
  ASSERT_FALSE(on_wall.is_ok());
  EXPECT_NE(std::strstr(on_wall.message(), "wall or lava"), nullptr) << on_wall.message();
}


TEST(Refusals, SetValuesThatAreNotUtf8AreRefusedNamingTheKey) {
  // Before: written raw into config.toml, which then did not read back.
  const std::string dir = testing::temp_dir("refuse_utf8");
  const char* bad_values[] = {"caf\xe9", "\xff", "\xc0\xaf", "\xed\xa0\x80", "ab\xe2\x82", "\xf4\x90\x80\x80"};
  for (const char* value : bad_values) {
    for (const char* key : {"run.env", "sngp.model_path", "align.optimizer"}) {
      const CommandResult r = run_maorl(std::string("run --episodes 1 --set '") + key + "=" + value + "' --out " + dir + "/run");
      EXPECT_EQ(r.exit_code, 2) << key << " " << r.output;
      EXPECT_EQ(error_lines(r.output), 1) << r.output;
      EXPECT_NE(r.output.find(std::string(key) + " is not valid UTF-8"), std::string::npos) << r.output;
    }
  }
  // --env is run.env too; nothing was created.
  const CommandResult env = run_maorl("run --episodes 1 --env '" + dir + "/caf\xe9.txt' --out " + dir + "/run");
  EXPECT_EQ(env.exit_code, 2) << env.output;
  EXPECT_NE(env.output.find("run.env is not valid UTF-8"), std::string::npos) << env.output;
  EXPECT_FALSE(path_exists(dir + "/run"));
  // Well-formed UTF-8 of every length is a value like any other.
  const CommandResult good = run_maorl("config --set 'sngp.model_path=caf\xc3\xa9-\xe2\x82\xac-\xf0\x9f\x98\x80'");
  EXPECT_EQ(good.exit_code, 0) << good.output;
}

TEST(Refusals, ConfigFileValuesThatAreNotUtf8AreRefusedNamingKeyAndLine) {
  const std::string dir = testing::temp_dir("refuse_utf8_file");
  const std::string path = dir + "/bad.toml";
  write_text(path, "[run]\nseed = 3\n\n[sngp]\nepochs = 2\nmodel_path = \"m\xe9.snap\"\n");
  const CommandResult r = run_maorl("run --episodes 1 --config " + path + " --out " + dir + "/run");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_EQ(error_lines(r.output), 1) << r.output;
  EXPECT_NE(r.output.find("line 6, column 16: the value of sngp.model_path is not valid UTF-8"), std::string::npos) << r.output;
  write_text(path, "# caf\xe9\n[run]\nseed = 3\n");
  const CommandResult comment = run_maorl("config --config " + path);
  EXPECT_EQ(comment.exit_code, 2) << comment.output;
  EXPECT_NE(comment.output.find("line 1, column 6: the text is not valid UTF-8"), std::string::npos) << comment.output;
}

TEST(Refusals, SubnormalNumbersAreValuesAndOverflowIsOutOfRange) {
  // Found by the config fuzzer: nextafter(0, 1) was refused as "expects a number".
  const CommandResult tiny = run_maorl("config --set run.eval_epsilon=4.9406564584124654e-324 --set env.wall_penalty=1e-400");
  EXPECT_EQ(tiny.exit_code, 0) << tiny.output;
  EXPECT_NE(tiny.output.find("eval_epsilon = 4.9406564584124654e-324"), std::string::npos) << tiny.output;
  const CommandResult huge = run_maorl("config --set sngp.halt_threshold=1e999");
  EXPECT_EQ(huge.exit_code, 2) << huge.output;
  EXPECT_NE(huge.output.find("sngp.halt_threshold = 1e999 is out of range"), std::string::npos) << huge.output;
}

TEST(Refusals, AFullConfigurationFitsOnTheCommandLine) {
  // Found by the config fuzzer: more than 64 --set options were refused.
  std::string args = "config";
  for (int i = 0; i < 150; ++i) args += " --set run.seed=" + std::to_string(i);
  const CommandResult r = run_maorl(args);
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("seed = 149"), std::string::npos) << r.output;
}

TEST(Refusals, ZeroDiscountIsRefusedNamingTheKeyForAgentsWithADataset) {
  // Before: "dataset gamma is 0, but it must be in (0, 1]", naming no key.
  const CommandResult r = run_maorl("plan --agent offline --set dqn.gamma=0");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("maorl: error: dqn.gamma = 0"), std::string::npos) << r.output;
  EXPECT_EQ(run_maorl("plan --agent online --set dqn.gamma=0").exit_code, 0);
}

}  // namespace
}  // namespace maorl
