// Numeric faults (docs/decisions.md D35): a NaN in the network stops the step loop with a
// message naming the step and the component; the last good snapshot resumes.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "harness_test_util.h"

namespace maorl {
namespace {

TEST(NumericFaults, NaNWeightIsReportedAndLastSnapshotResumes) {
  const RunConfig config = testing::make_config("v0", "offline", 7, 3);
  auto engine = testing::make_engine(config);
  for (int i = 0; i < 500; ++i) engine_step(*engine, nullptr);
  ASSERT_TRUE(engine->fault.is_ok());
  const std::string path = testing::temp_dir("fault") + "/good.snap";
  ASSERT_TRUE(engine_write_snapshot(*engine, path.c_str()).is_ok());
  const int64_t step_of_snapshot = engine->run.global_step[0];

  engine->dqn.online[5] = std::numeric_limits<float>::quiet_NaN();  // the injected fault
  engine_step(*engine, nullptr);
  ASSERT_FALSE(engine->fault.is_ok());
  const std::string message = engine->fault.message();
  EXPECT_NE(message.find("step " + std::to_string(step_of_snapshot + 1)), std::string::npos) << message;
  EXPECT_NE(message.find("'dqn'"), std::string::npos) << message;

  RunConfig restored;
  ASSERT_TRUE(snapshot_read_config(path.c_str(), &restored).is_ok());
  std::unique_ptr<Engine> resumed(new Engine());
  ASSERT_TRUE(engine_init(restored, false, resumed.get()).is_ok());
  ASSERT_TRUE(engine_restore_snapshot(*resumed, path.c_str()).is_ok());
  while (!engine_finished(*resumed)) engine_step(*resumed, nullptr);
  EXPECT_TRUE(resumed->fault.is_ok()) << resumed->fault.message();
  for (int64_t i = 0; i < resumed->dqn.online_count; ++i) ASSERT_TRUE(std::isfinite(resumed->dqn.online[i]));
}

TEST(NumericFaults, NaNTargetWeightIsFoundAtEpisodeEnd) {
  auto engine = testing::make_engine(testing::make_config("v0", "online", 8, 2));
  // The target network only enters the loss through bootstraps; the episode
  // scan catches it even before it poisons a loss.
  engine->dqn.target[0] = std::numeric_limits<float>::infinity();
  EpisodeMetrics m{};
  while (!engine_finished(*engine) && engine->fault.is_ok()) engine_step(*engine, &m);
  ASSERT_FALSE(engine->fault.is_ok());
  EXPECT_NE(std::string(engine->fault.message()).find("not finite"), std::string::npos) << engine->fault.message();
}

}  // namespace
}  // namespace maorl
