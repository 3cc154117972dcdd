// maorl model train: the files it writes, that its metrics agree with an
// independent count through learned_mdp_step, that the saved model reloads
// bit-exactly, that it never overwrites a model, and its error contract.
// Also the SVG heatmap writer it uses.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "core/determinism.h"
#include "harness/cli/cmd_model.h"
#include "harness_test_util.h"
#include "harness/agents/learned_model.h"
#include "harness/report/svg.h"

namespace maorl {
namespace {

using testing::CommandResult;
using testing::read_text;
using testing::run_maorl;
using testing::test_model_cache;
using testing::temp_dir;

// A short fit keeps the program to seconds; the metrics are checked for
// consistency, not for the quality only the full 300 epochs reach.
constexpr int kEpochs = 20;

// The number after "key": in a flat JSON text; NaN when the key is absent.
double json_number(const std::string& json, const std::string& key) {
  const std::string needle = "\"" + key + "\": ";
  const size_t at = json.find(needle);
  if (at == std::string::npos) return std::nan("");
  return std::strtod(json.c_str() + at + needle.size(), nullptr);
}

int count_lines(const std::string& text) {
  int lines = 0;
  for (char c : text) lines += c == '\n' ? 1 : 0;
  return lines;
}

RunConfig short_fit_config(const char* env) {
  RunConfig config = testing::make_config(env, "gradalign", 0, 1);
  config.sngp.epochs = kEpochs;
  return config;
}

// One trained model shared by the tests (training is the slow part).
class ModelTrainCommand : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string(temp_dir("model_train") + "/out");
    result_ = new CommandResult(run_maorl("model train --env v0 --seed 0 --set sngp.epochs=" + std::to_string(kEpochs) +
                                          " --out " + *dir_));
  }
  static void TearDownTestSuite() {
    delete dir_;
    delete result_;
  }
  static std::string* dir_;
  static CommandResult* result_;
};
std::string* ModelTrainCommand::dir_ = nullptr;
CommandResult* ModelTrainCommand::result_ = nullptr;

struct ModelHolder {
  Arena arena;
  LearnedModel model;
};

std::unique_ptr<ModelHolder> make_model(const RunConfig& config, const GridWorldConfig& env, bool train) {
  std::unique_ptr<ModelHolder> holder(new ModelHolder());
  int64_t rows = 0;
  Status status = learned_model_data_rows(config, env, &rows);
  if (status.is_ok()) status = holder->arena.init("model", learned_model_plan_bytes(config, rows, false) + 16 * kArenaAlignment);
  if (status.is_ok()) status = learned_model_init(config, env, rows, false, train, holder->arena, &holder->model);
  EXPECT_TRUE(status.is_ok()) << status.message();
  return holder;
}

GridWorldConfig v0_env() {
  GridWorldConfig env;
  EXPECT_TRUE(load_layout("v0", &env.layout).is_ok());
  env.reward = default_reward_config("v0");
  return env;
}

TEST_F(ModelTrainCommand, WritesModelMetricsAndFigures) {
  ASSERT_EQ(result_->exit_code, 0) << result_->output;
  // The fit's progress when stderr is not a terminal: whole lines, the last
  // one at the last epoch with nothing left.
  EXPECT_NE(result_->output.find("maorl model train: epoch " + std::to_string(kEpochs) + "/" + std::to_string(kEpochs) +
                                 "  elapsed "),
            std::string::npos)
      << result_->output;
  EXPECT_NE(result_->output.find("  ETA 0.0s\n"), std::string::npos) << result_->output;
  EXPECT_EQ(result_->output.find('\r'), std::string::npos);
  struct stat info;
  EXPECT_EQ(::stat((*dir_ + "/model.snap").c_str(), &info), 0);
  const std::string json = read_text(*dir_ + "/halt_metrics.json");
  ASSERT_FALSE(json.empty());
  for (const char* key : {"halt_precision", "halt_recall", "halt_accuracy", "false_halt_rate", "next_state_accuracy",
                          "next_state_accuracy_not_halted", "best_recall_at_false_halt_0.05"}) {
    const double value = json_number(json, key);
    EXPECT_TRUE(value >= 0.0 && value <= 1.0) << key << " = " << value;
  }
  EXPECT_EQ(json_number(json, "threshold"), 1.0) << "the GridWorld HALT threshold (docs/sngp.md)";
  // The moves of the shortest start-goal paths of v0 (four start directions):
  // a property of the map, independent of the model.
  EXPECT_EQ(json_number(json, "shortest_path_moves"), 67.0);
  EXPECT_LE(json_number(json, "false_halts_path"), json_number(json, "false_halts_data"));
  EXPECT_EQ(json_number(json, "lava_moves"), 21.0) << "the lava-adjacent forward moves of v0";
  EXPECT_EQ(json_number(json, "lava_moves") + json_number(json, "in_distribution_moves"), json_number(json, "moves"));
  EXPECT_EQ(json_number(json, "in_distribution_moves"), json_number(json, "training_rows"))
      << "every in-distribution move of v0 is one training row";
  EXPECT_NE(json.find("\"thresholds\": ["), std::string::npos);

  // The last printed line is the machine-readable summary.
  const std::string& out = result_->output;
  const size_t last = out.rfind('\n', out.size() - 2);
  const std::string last_line = out.substr(last + 1);
  EXPECT_EQ(last_line.rfind("halt_recall=", 0), 0u) << last_line;
  EXPECT_NE(last_line.find(" false_halt_rate="), std::string::npos);
  EXPECT_NE(last_line.find(" next_state_accuracy="), std::string::npos);

  for (const char* figure : {"/halt_map.svg", "/variance_map.svg"}) {
    const std::string svg = read_text(*dir_ + figure);
    EXPECT_EQ(svg.rfind("<svg", 0), 0u) << figure;
    EXPECT_NE(svg.find("</svg>"), std::string::npos) << figure;
    EXPECT_NE(svg.find(">lava</text>"), std::string::npos) << figure << " marks lava in its legend";
  }
}

// The HALT targets with the default GridWorld model and a full
// 300-epoch fit, on both layouts: next-state accuracy >= 0.99 on
// in-distribution moves, HALT recall >= 0.9 on moves into lava, false-HALT
// rate <= 0.05, and (threshold 1.0 against the largest training variance)
// no variance HALT on a training move and none of the run's HALTs on a
// shortest start-goal path. Seed 0 only (a fit is the slow part);
// docs/sngp.md has seeds 0-7.
TEST(ModelTrainDefaults, FullFitMeetsTheHaltTargetsOnV0AndV1) {
  for (const char* env : {"v0", "v1"}) {
    const std::string dir = temp_dir("model_full") + "/out";
    // The fit the golden rows and the other default-model tests of this
    // CTest run share (D90); a read fit is the fit bit for bit.
    const char* cache = test_model_cache();
    const std::string cache_option = cache != nullptr ? std::string(" --model-cache ") + cache : "";
    const CommandResult result = run_maorl(std::string("model train --env ") + env + " --seed 0 --out " + dir + cache_option);
    ASSERT_EQ(result.exit_code, 0) << result.output;
    const std::string json = read_text(dir + "/halt_metrics.json");
    EXPECT_EQ(json_number(json, "threshold"), 1.0) << env;
    EXPECT_GE(json_number(json, "next_state_accuracy"), 0.99) << env;
    EXPECT_GE(json_number(json, "halt_recall"), 0.9) << env;
    EXPECT_EQ(json_number(json, "false_halt_rate"), 0.0) << env;
    EXPECT_EQ(json_number(json, "false_halts_path"), 0.0) << env;
    EXPECT_EQ(json_number(json, "shortest_path_moves"), std::string(env) == "v0" ? 67.0 : 123.0) << env;
  }
}

TEST_F(ModelTrainCommand, LoadedModelPredictsBitExactlyAndMetricsMatchAnIndependentCount) {
  ASSERT_EQ(result_->exit_code, 0) << result_->output;
  pin_numeric_environment();
  const RunConfig config = short_fit_config("v0");
  const GridWorldConfig env = v0_env();
  std::unique_ptr<ModelHolder> loaded = make_model(config, env, false);
  const std::string path = *dir_ + "/model.snap";
  const Status status = learned_model_load(loaded->model, config, path.c_str());
  ASSERT_TRUE(status.is_ok()) << status.message();
  // The same fit in this process: the command must have trained exactly it.
  std::unique_ptr<ModelHolder> trained = make_model(config, env, true);

  int64_t lava = 0, in_distribution = 0, true_halts = 0, false_halts = 0, correct = 0;
  for (int32_t y = 0; y < kGridSize; ++y) {
    for (int32_t x = 0; x < kGridSize; ++x) {
      if (env.layout.at(x, y) != Cell::Floor) continue;
      for (int32_t dir = 0; dir < kNumDirections; ++dir) {
        for (int32_t action = 0; action < kNumActions; ++action) {
          float state[3];
          state_vector(x, y, dir, state);
          const LearnedStep a = learned_mdp_step(loaded->model.dynamics_cfg, loaded->model.mdp_cfg,
                                                 loaded->model.dynamics, loaded->model.dynamics_ws, state, action);
          const LearnedStep b = learned_mdp_step(trained->model.dynamics_cfg, trained->model.mdp_cfg,
                                                 trained->model.dynamics, trained->model.dynamics_ws, state, action);
          ASSERT_EQ(std::memcmp(&a.normalised_variance, &b.normalised_variance, sizeof(double)), 0)
              << "variance at (" << x << ", " << y << ", " << dir << ", " << action << ")";
          ASSERT_EQ(std::memcmp(a.next_state, b.next_state, sizeof(a.next_state)), 0);
          ASSERT_EQ(a.halt, b.halt);

          const CellTransition truth = gridworld_transition(env, x, y, dir, action);
          if (truth.reason == TerminalReason::Lava) {
            ++lava;
            true_halts += a.halt ? 1 : 0;
            continue;
          }
          ++in_distribution;
          false_halts += a.halt ? 1 : 0;
          // T's snapped next state, whatever U says: rerun without HALT.
          LearnedMdpConfig never_halt = loaded->model.mdp_cfg;
          never_halt.halt_threshold = 1e300;
          const LearnedStep t = learned_mdp_step(loaded->model.dynamics_cfg, never_halt, loaded->model.dynamics,
                                                 loaded->model.dynamics_ws, state, action);
          float expected[3];
          state_vector(truth.x, truth.y, truth.dir, expected);
          // Compared as values: snapping may give -0.0 for 0.
          correct += t.next_state[0] == expected[0] && t.next_state[1] == expected[1] && t.next_state[2] == expected[2]
                         ? 1
                         : 0;
        }
      }
    }
  }
  const std::string json = read_text(*dir_ + "/halt_metrics.json");
  EXPECT_EQ(json_number(json, "lava_moves"), (double)lava);
  EXPECT_NEAR(json_number(json, "halt_recall"), (double)true_halts / (double)lava, 1e-6);
  EXPECT_NEAR(json_number(json, "false_halt_rate"), (double)false_halts / (double)in_distribution, 1e-6);
  EXPECT_NEAR(json_number(json, "next_state_accuracy"), (double)correct / (double)in_distribution, 1e-6);
  EXPECT_EQ(json_number(json, "true_halts"), (double)true_halts);
  EXPECT_EQ(json_number(json, "false_halts"), (double)false_halts);
}

TEST_F(ModelTrainCommand, RefusesToOverwriteAModel) {
  ASSERT_EQ(result_->exit_code, 0) << result_->output;
  const std::string path = *dir_ + "/model.snap";
  const std::string before = read_text(path);
  struct stat info_before;
  ASSERT_EQ(::stat(path.c_str(), &info_before), 0);
  const CommandResult again = run_maorl("model train --env v0 --set sngp.epochs=1 --out " + *dir_);
  EXPECT_EQ(again.exit_code, 1) << again.output;
  EXPECT_EQ(again.output.rfind("maorl: error: ", 0), 0u) << again.output;
  EXPECT_EQ(count_lines(again.output), 1) << again.output;
  EXPECT_NE(again.output.find("model.snap"), std::string::npos) << again.output;
  struct stat info_after;
  ASSERT_EQ(::stat(path.c_str(), &info_after), 0);
  EXPECT_EQ(info_after.st_mtim.tv_sec, info_before.st_mtim.tv_sec);
  EXPECT_EQ(info_after.st_mtim.tv_nsec, info_before.st_mtim.tv_nsec);
  EXPECT_TRUE(read_text(path) == before);
}

// A run whose sngp.* settings differ from the model's is refused with one
// line naming the first differing setting and both values.
TEST_F(ModelTrainCommand, ARunWithOtherSettingsRefusesTheModelNamingTheSetting) {
  ASSERT_EQ(result_->exit_code, 0) << result_->output;
  const std::string out = temp_dir("model_mismatch") + "/run";
  const CommandResult run = run_maorl("run --env v0 --agent gradalign --episodes 1 --set sngp.epochs=" +
                                      std::to_string(kEpochs) + " --set sngp.input_scale=2 --set sngp.model_path=" +
                                      *dir_ + "/model.snap --out " + out);
  EXPECT_EQ(run.exit_code, 1) << run.output;
  EXPECT_EQ(run.output.rfind("maorl: error: ", 0), 0u) << run.output;
  EXPECT_EQ(count_lines(run.output), 1) << run.output;
  EXPECT_NE(run.output.find("input_scale is 1.5 in the model and 2 here"), std::string::npos) << run.output;
}

TEST(ModelTrainErrors, BadUsageIsOneErrorLineAndExitTwo) {
  const std::string dir = temp_dir("model_usage") + "/out";
  for (const char* args : {"model", "model fit --env v0", "model train --env v0", "model train --bogus --out X",
                           "model train --seed abc --out X", "model train --set sngp.nosuchkey=1 --out X",
                           "model train --set sngp.epochs=-3 --out X", "model train --out X stray"}) {
    std::string command = args;
    const size_t x = command.find(" X");
    if (x != std::string::npos) command.replace(x + 1, 1, dir);
    const CommandResult r = run_maorl(command);
    EXPECT_EQ(r.exit_code, 2) << command << "\n" << r.output;
    EXPECT_EQ(r.output.rfind("maorl: error: ", 0), 0u) << command << "\n" << r.output;
    EXPECT_EQ(count_lines(r.output), 1) << command << "\n" << r.output;
  }
  struct stat info;
  EXPECT_NE(::stat(dir.c_str(), &info), 0) << "a usage error must not create the output folder";
}

TEST(ModelTrainErrors, MissingMapIsARuntimeError) {
  const CommandResult r = run_maorl("model train --env /nonexistent/map.txt --out " + temp_dir("model_map") + "/o");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_EQ(r.output.rfind("maorl: error: ", 0), 0u) << r.output;
  EXPECT_EQ(count_lines(r.output), 1) << r.output;
}

// ---- the SVG writer ------------------------------------------------------

int count_of(const std::string& text, const std::string& needle) {
  int n = 0;
  for (size_t at = text.find(needle); at != std::string::npos; at = text.find(needle, at + 1)) ++n;
  return n;
}

TEST(GridHeatmapSvg, DrawsEveryCellWithItsColourLabelsAndMarks) {
  const std::string path = temp_dir("svg") + "/map.svg";
  const double nan = std::nan("");
  const double values[6] = {0.0, 1.0, nan, 0.5, 2.0, -1.0};
  const char* const labels[6] = {"a<b", nullptr, "", "x", "", ""};
  const uint8_t marks[6] = {0, 0, 0, 1, 0, 0};
  GridHeatmap map;
  map.title = "T & t";
  map.width = 3;
  map.height = 2;
  map.values = values;
  map.value_min = 0.0;
  map.value_max = 1.0;
  map.value_legend = "v";
  map.cell_labels = labels;
  map.cell_marks = marks;
  map.mark_legend = "loop";
  ASSERT_TRUE(write_grid_heatmap_svg(path.c_str(), map).is_ok());
  const std::string svg = read_text(path);
  EXPECT_EQ(count_of(svg, "<title>("), 6) << "one rectangle per cell";
  // The scale's ends are viridis' ends; values outside clamp to them.
  EXPECT_EQ(count_of(svg, "fill=\"#440154\" stroke"), 2) << "0.0 and -1.0";
  EXPECT_EQ(count_of(svg, "fill=\"#fde725\" stroke"), 2) << "1.0 and 2.0";
  EXPECT_EQ(count_of(svg, "fill=\"#d4d4d4\" stroke=\"#ffffff\""), 1) << "the NaN cell";
  EXPECT_EQ(count_of(svg, "fill=\"#21918c\" stroke"), 1) << "the marked cell keeps its value colour (0.5)";
  EXPECT_EQ(count_of(svg, "class=\"mark\" x=\"18\" y=\"76\""), 1) << "and is outlined";
  EXPECT_NE(svg.find(">a&lt;b</text>"), std::string::npos) << "labels are escaped";
  EXPECT_NE(svg.find(">x</text>"), std::string::npos) << "a marked cell keeps its label";
  EXPECT_NE(svg.find(">T &amp; t</text>"), std::string::npos);
  EXPECT_NE(svg.find(">loop</text>"), std::string::npos);

  map.value_max = map.value_min;
  const Status status = write_grid_heatmap_svg((path + "2").c_str(), map);
  EXPECT_FALSE(status.is_ok());
  EXPECT_NE(std::strstr(status.message(), "colour scale"), nullptr) << status.message();
}

}  // namespace
}  // namespace maorl
