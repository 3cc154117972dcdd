// The model-aligned agents in the real step loop: no heap allocation per
// step, and the align / profile command contracts.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "alloc/heap_counter/heap_counter.h"
#include "heap_check.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

RunConfig maorl_config(const char* agent, const char* rollout_mdp) {
  RunConfig config = testing::make_config("v0", agent, 3, 1000);
  config.sngp.epochs = 10;  // the model's quality is not under test
  std::snprintf(config.align.rollout_mdp, sizeof(config.align.rollout_mdp), "%s", rollout_mdp);
  std::snprintf(config.nsa.rollout_mdp, sizeof(config.nsa.rollout_mdp), "%s", rollout_mdp);
  return config;
}

TEST(MaorlAgents, StepLoopDoesNotAllocate) {
  const struct {
    const char* agent;
    const char* mdp;
  } cases[] = {{"gradalign", "learned"}, {"gradalign", "true"}, {"nsa", "true"}, {"nsa", "learned"}, {"mborl", "learned"}};
  for (const auto& c : cases) {
    auto engine = testing::make_engine(maorl_config(c.agent, c.mdp));
    EpisodeMetrics m{};
    for (int i = 0; i < 300; ++i) engine_step(*engine, &m);  // past learning_starts and the first OOD rows
    HeapCounterScope scope;
    int episodes = 0;
    for (int i = 0; i < 3000; ++i) episodes += engine_step(*engine, &m) ? 1 : 0;
    EXPECT_NO_HEAP_ALLOCATIONS(scope) << c.agent << " " << c.mdp;
    EXPECT_GE(episodes, 1) << c.agent << " " << c.mdp;
    EXPECT_TRUE(engine->fault.is_ok()) << engine->fault.message();
  }
}

std::string value_of(const std::string& output, const std::string& key) {
  const size_t at = output.find(key + "=");
  if (at == std::string::npos) return "";
  const size_t end = output.find('\n', at);
  return output.substr(at + key.size() + 1, end - at - key.size() - 1);
}

TEST(AlignCommand, AlignsPrioritiesTowardsTheRolloutAndLowersTheMmd) {
  const std::string dir = testing::temp_dir("align");
  ASSERT_EQ(testing::run_maorl("dataset export --env v0 --n-step 2 --out " + dir + "/y.csv").exit_code, 0);
  // The rollout: the dataset rows that start in one corner, repeated so that
  // its mass is comparable with C (docs/alignment.md, Adam and the projection).
  const std::string y = testing::read_text(dir + "/y.csv");
  std::string rollout = y.substr(0, y.find('\n') + 1);
  size_t start = rollout.size();
  std::string corner;
  std::vector<int> region;  // per dataset row: 1 in the corner, -1 far from it (beyond the kernel's reach), 0 between
  while (start < y.size()) {
    const size_t end = y.find('\n', start);
    const std::string line = y.substr(start, end - start);
    float s0 = 0, s1 = 0;
    if (std::sscanf(line.c_str(), "%f,%f", &s0, &s1) == 2) {
      const bool in_corner = s0 < -5 && s1 < -5;
      if (in_corner) corner += line + "\n";
      region.push_back(in_corner ? 1 : (s0 > -2 || s1 > -2) ? -1 : 0);
    }
    start = end + 1;
  }
  for (int i = 0; i < 20; ++i) rollout += corner;
  FILE* f = std::fopen((dir + "/x.csv").c_str(), "wb");
  ASSERT_NE(f, nullptr);
  std::fwrite(rollout.data(), 1, rollout.size(), f);
  std::fclose(f);
  const testing::CommandResult r =
      testing::run_maorl("align --dataset " + dir + "/y.csv --rollout " + dir + "/x.csv --iterations 100 --out " + dir + "/p.csv");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const double before = std::stod(value_of(r.output, "mmd_before"));
  const double after = std::stod(value_of(r.output, "mmd_after"));
  EXPECT_LT(after, before) << r.output;
  const std::string priorities = testing::read_text(dir + "/p.csv");
  EXPECT_EQ(priorities.rfind("priority\n", 0), 0u);
  EXPECT_EQ(std::count(priorities.begin(), priorities.end(), '\n'), std::count(y.begin(), y.end(), '\n'));
  // The mass moved towards the rollout: the corner rows start with their
  // uniform share and must end with most of the mass, the rows beyond the
  // kernel's reach of every rollout row with almost none (measured: corner
  // 0.973 from 0.049, far 0.023 from 0.810).
  std::vector<double> p;
  for (size_t at = priorities.find('\n') + 1; at < priorities.size(); at = priorities.find('\n', at) + 1) {
    p.push_back(std::strtod(priorities.c_str() + at, nullptr));
  }
  ASSERT_EQ(p.size(), region.size());
  double total = 0.0, near = 0.0, far = 0.0;
  int64_t near_rows = 0, far_rows = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    ASSERT_GE(p[i], 0.0) << "row " << i;
    total += p[i];
    near += region[i] == 1 ? p[i] : 0.0;
    far += region[i] == -1 ? p[i] : 0.0;
    near_rows += region[i] == 1 ? 1 : 0;
    far_rows += region[i] == -1 ? 1 : 0;
  }
  ASSERT_GT(near_rows, 0);
  ASSERT_GT(far_rows, 0);
  const double uniform_near = (double)near_rows / (double)p.size();
  const double uniform_far = (double)far_rows / (double)p.size();
  EXPECT_GT(near / total, 0.9) << "corner share " << near / total << ", uniform " << uniform_near;
  EXPECT_LT(far / total, 0.05) << "far share " << far / total << ", uniform " << uniform_far;
  std::printf("align: corner share %.4f (uniform %.4f), far share %.6f (uniform %.4f)\n", near / total, uniform_near,
              far / total, uniform_far);
  // An existing output is never overwritten.
  const testing::CommandResult again =
      testing::run_maorl("align --dataset " + dir + "/y.csv --rollout " + dir + "/x.csv --out " + dir + "/p.csv");
  EXPECT_EQ(again.exit_code, 1);
  EXPECT_EQ(testing::read_text(dir + "/p.csv"), priorities);
  EXPECT_EQ(testing::run_maorl("align --dataset " + dir + "/y.csv --out " + dir + "/q.csv").exit_code, 2);
}

TEST(ProfileCommand, PrintsPhasesTheDenseBaselineAndScaling) {
  const std::string dir = testing::temp_dir("profile");
  // A small room keeps the dense baseline cheap.
  const std::string map = std::string(MAORL_SOURCE_DIR) + "/docs/figures/room.txt";
  const testing::CommandResult r = testing::run_maorl("profile --env " + map + " --rollout-mdp true --steps 200 --out " + dir +
                                                      " --trace " + dir + "/trace.json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* phase : {"new_kernel_row", "linear_term", "gradient_adam", "projection", "sampling", "align_step"}) {
    EXPECT_NE(r.output.find(phase), std::string::npos) << phase;
  }
  EXPECT_GT(std::stod(value_of(r.output, "align_step_us_p50")), 0.0);
  EXPECT_GT(std::stod(value_of(r.output, "dense_align_step_us_p50")), 0.0);
  EXPECT_NE(r.output.find("2M"), std::string::npos);
  // The scaling rows end in K_YY's entries; "2M_apart" is two copies of the
  // data too far apart for the kernel to join them, so exactly twice base's.
  auto last_field_of_row = [&](const std::string& name) -> long long {
    const size_t at = r.output.find("\n" + name + " ");
    if (at == std::string::npos) return -1;
    const size_t end = r.output.find('\n', at + 1);
    const std::string line = r.output.substr(at + 1, end - at - 1);
    return std::stoll(line.substr(line.find_last_of(' ') + 1));
  };
  const long long base_nnz = last_field_of_row("base");
  ASSERT_GT(base_nnz, 0) << r.output;
  EXPECT_EQ(last_field_of_row("2M_apart"), 2 * base_nnz) << r.output;
  EXPECT_GT(last_field_of_row("2M"), 2 * base_nnz) << "the half-cell copies are within the kernel's reach";
  EXPECT_NE(testing::read_text(dir + "/trace.json").find("\"traceEvents\""), std::string::npos);
  EXPECT_NE(testing::read_text(dir + "/warm_start.csv").find("optimisation,warm_us"), std::string::npos);
  // The progress line when stderr is not a terminal: one line, no carriage return.
  EXPECT_NE(r.output.find("\nmaorl profile: step 200/200  elapsed "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("  ETA 0.0s\n"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find('\r'), std::string::npos);
}

}  // namespace
}  // namespace maorl
