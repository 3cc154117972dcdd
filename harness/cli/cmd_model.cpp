// maorl model train (see cmd_model.h). The wall clock is read only for the
// fit time printed in the summary; nothing it measures reaches a file.
#include "harness/io/files.h"
#include "harness/io/cli.h"
#include "harness/cli/cmd_model.h"
#include "harness/cli/dataset_suite.h"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cinttypes>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

#include "core/determinism.h"
#include "harness/agents/learned_model.h"
#include "harness/io/json_io.h"
#include "harness/report/png.h"
#include "harness/io/progress.h"
#include "harness/engine/run_config.h"
#include "harness/report/svg.h"

namespace maorl {
namespace {

// The fit's progress line: epochs done, elapsed, ETA, every 2 s (0.5 s on a
// terminal) and at the last epoch. The clock is read here, in the driver.
struct FitProgress {
  ProgressReporter reporter;
  std::chrono::steady_clock::time_point started;
  std::chrono::steady_clock::time_point last;
};

void report_fit_epoch(void* context, int32_t epochs_done, int32_t epochs) {
  FitProgress* p = static_cast<FitProgress*>(context);
  const auto now = std::chrono::steady_clock::now();
  const double every = p->reporter.terminal() ? 0.5 : 2.0;
  if (epochs_done < epochs && std::chrono::duration<double>(now - p->last).count() < every) return;
  p->last = now;
  const double elapsed = std::chrono::duration<double>(now - p->started).count();
  char text[160];
  std::snprintf(text, sizeof(text), "maorl model train: epoch %d/%d  elapsed %s  %s", epochs_done, epochs,
                format_duration(elapsed).c_str(), eta_text(elapsed, (double)epochs_done, (double)(epochs - epochs_done)).c_str());
  p->reporter.status(text);
}

// The thresholds of the table in halt_metrics.json, besides the configured one.
constexpr double kTableThresholds[] = {0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2, 1.5};
// The budget for false HALTs; the JSON reports the best recall any
// threshold reaches within it (a property of the model, not of epsilon).
constexpr double kFalseHaltBudget = 0.05;

const char* const kUsage =
    "usage: maorl model train --env v0|v1|FILE [--seed N] [--agent mborl] [--config FILE] [--model-cache DIR] "
    "[--set table.key=value ...] --out DIR";


double fraction(int64_t numerator, int64_t denominator) {
  return denominator == 0 ? 1.0 : (double)numerator / (double)denominator;
}

// The environment exactly as engine_init derives it from the configuration.
Status env_config_from(const RunConfig& config, GridWorldConfig* env) {
  MAORL_TRY(load_layout(config.run.env, &env->layout).with_context("--env %s", config.run.env));
  env->reward.large_mode = std::strcmp(config.env.reward_mode, "large") == 0;
  env->reward.step_penalty = config.env.step_penalty;
  env->reward.wall_penalty = config.env.wall_penalty;
  env->max_steps = config.env.max_steps;
  return Status::ok();
}

// The best recall any threshold reaches with at most a fraction `budget`
// of in-distribution moves HALTed, and the threshold that does it: the
// (F+1)-th largest in-distribution variance, F = floor(budget * N), since
// HALT is "variance > threshold".
void recall_within_false_halt_budget(const MoveEvaluation* moves, int64_t count, double budget, double* recall,
                                     double* threshold) {
  std::vector<double> in_distribution;
  int64_t lava = 0;
  for (int64_t i = 0; i < count; ++i) {
    if (moves[i].into_lava) {
      ++lava;
    } else {
      in_distribution.push_back(moves[i].normalised_variance);
    }
  }
  std::sort(in_distribution.begin(), in_distribution.end(), [](double a, double b) { return a > b; });
  const int64_t allowed = (int64_t)std::floor(budget * (double)in_distribution.size());
  *threshold = allowed < (int64_t)in_distribution.size() ? in_distribution[(size_t)allowed] : 0.0;
  int64_t found = 0;
  for (int64_t i = 0; i < count; ++i) found += moves[i].into_lava && moves[i].normalised_variance > *threshold ? 1 : 0;
  *recall = fraction(found, lava);
}

// The keys, order and precision of the printf template this replaced
// ("%.6g" thresholds and variances, "%.6f" rates; json_io.h): values read
// back exactly as they did, and the strings (the map path) are escaped.
Json metrics_fields(const HaltMetrics& m) {
  Json out = Json::object();
  out["threshold"] = json_general(m.threshold, 6);
  out["halt_precision"] = json_fixed(m.halt_precision, 6);
  out["halt_recall"] = json_fixed(m.halt_recall, 6);
  out["halt_accuracy"] = json_fixed(m.halt_accuracy, 6);
  out["false_halt_rate"] = json_fixed(m.false_halt_rate, 6);
  out["next_state_accuracy_not_halted"] = json_fixed(m.next_state_accuracy_not_halted, 6);
  out["halts"] = m.halts;
  out["true_halts"] = m.true_halts;
  out["false_halts"] = m.false_halts;
  return out;
}

std::string metrics_json(const RunConfig& config, const SngpConfig& sngp, const HaltMetrics& m,
                         const MoveEvaluation* moves, int64_t count, int64_t training_rows) {
  double best_recall = 0.0;
  double best_threshold = 0.0;
  recall_within_false_halt_budget(moves, count, kFalseHaltBudget, &best_recall, &best_threshold);
  // No lava move: infinity, written as null (the template wrote "inf", which
  // no JSON reader accepts).
  double lava_min = std::numeric_limits<double>::infinity();
  double in_distribution_max = 0.0;
  for (int64_t i = 0; i < count; ++i) {
    if (moves[i].into_lava) lava_min = std::min(lava_min, moves[i].normalised_variance);
    if (!moves[i].into_lava) in_distribution_max = std::max(in_distribution_max, moves[i].normalised_variance);
  }
  Json out = Json::object();
  out["env"] = std::string(config.run.env);
  out["seed"] = config.run.seed;
  out["training_rows"] = training_rows;
  Json& model = out["sngp"];
  model = Json::object();
  model["hidden"] = sngp.hidden;
  model["features"] = sngp.features;
  model["epochs"] = sngp.epochs;
  model["lr"] = json_general((double)sngp.lr, 6);
  model["batch_size"] = sngp.batch_size;
  model["ridge"] = json_general(sngp.ridge, 6);
  model["input_scale"] = json_general((double)sngp.input_scale, 6);
  model["normalise_input_layer"] = (bool)sngp.normalise_input_layer;
  model["variance_normaliser_quantile"] = json_general(sngp.variance_normaliser_quantile, 6);
  model["spectral_c"] = json_general((double)sngp.spectral_c, 6);
  model["train_input_layer"] = (bool)sngp.train_input_layer;
  model["refit_beta"] = (bool)sngp.refit_beta;
  out["moves"] = m.moves;
  out["lava_moves"] = m.lava_moves;
  out["in_distribution_moves"] = m.in_distribution_moves;
  const Json fields = metrics_fields(m);
  for (auto it = fields.begin(); it != fields.end(); ++it) out[it.key()] = it.value();
  out["next_state_accuracy"] = json_fixed(m.next_state_accuracy, 6);
  out["next_state_correct"] = m.next_state_correct;
  out["not_halted_in_distribution_moves"] = m.not_halted_in_distribution_moves;
  out["best_recall_at_false_halt_0.05"] = json_fixed(best_recall, 6);
  out["threshold_for_best_recall_at_false_halt_0.05"] = json_general(best_threshold, 6);
  out["lava_variance_min"] = json_general(lava_min, 6);
  out["in_distribution_variance_max"] = json_general(in_distribution_max, 6);
  const RunHaltMetrics run = run_halt_metrics(moves, count, m.threshold);
  Json& detector = out["run_detector"];
  detector = Json::object();
  detector["halt_unknown_states"] = (bool)config.sngp.halt_unknown_states;
  detector["recall"] = json_fixed(run.recall, 6);
  detector["true_halts"] = run.true_halts;
  detector["false_halts_data"] = run.false_halts_data;
  detector["false_halt_rate_data"] = json_fixed(run.false_halt_rate_data, 6);
  detector["shortest_path_moves"] = run.path_moves;
  detector["false_halts_path"] = run.false_halts_path;
  detector["variance_false_halts_path"] = run.variance_false_halts_path;
  Json& thresholds = out["thresholds"];
  thresholds = Json::array();
  for (const double threshold : kTableThresholds) thresholds.push_back(metrics_fields(halt_metrics_at(moves, count, threshold)));
  return json_text(out);
}

// Four 3-byte arrows and a terminating zero per cell.
struct CellLabel {
  char text[16];
};

// What the HALT and variance maps show per grid cell, from the forward moves.
struct HaltMapCells {
  std::vector<double> halted_directions;
  std::vector<double> variance_max;
  std::vector<CellLabel> halt_labels;
  std::vector<CellLabel> variance_labels;
  std::vector<const char*> halt_label_ptrs;
  std::vector<const char*> variance_label_ptrs;
  double variance_top = 0.0;  // the colour scale's top: the threshold or the largest variance
};

// Per floor cell: the headings whose forward move HALTs (count and arrows)
// and the largest normalised variance over them ("H" above the threshold).
void halt_map_cells(const MoveEvaluation* moves, int64_t count, double threshold, HaltMapCells* cells) {
  static const char* const kArrows[kNumDirections] = {"\xe2\x86\x92", "\xe2\x86\x93", "\xe2\x86\x90", "\xe2\x86\x91"};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  cells->halted_directions.assign(kGridCells, nan);
  cells->variance_max.assign(kGridCells, nan);
  cells->halt_labels.assign(kGridCells, CellLabel{});
  cells->variance_labels.assign(kGridCells, CellLabel{});
  cells->variance_top = threshold;
  for (int64_t i = 0; i < count; ++i) {
    const MoveEvaluation& move = moves[i];
    if (move.action != kActionForward) continue;
    const int32_t c = cell_index(move.x, move.y);
    if (std::isnan(cells->halted_directions[c])) cells->halted_directions[c] = 0.0;
    if (move.normalised_variance > threshold) {
      cells->halted_directions[c] += 1.0;
      const size_t used = std::strlen(cells->halt_labels[c].text);
      std::snprintf(cells->halt_labels[c].text + used, sizeof(CellLabel::text) - used, "%s", kArrows[move.dir]);
    }
    cells->variance_max[c] = std::isnan(cells->variance_max[c]) ? move.normalised_variance
                                                                : std::max(cells->variance_max[c], move.normalised_variance);
    cells->variance_top = std::max(cells->variance_top, move.normalised_variance);
  }
  cells->halt_label_ptrs.assign(kGridCells, nullptr);
  cells->variance_label_ptrs.assign(kGridCells, nullptr);
  for (int32_t c = 0; c < kGridCells; ++c) {
    if (!std::isnan(cells->variance_max[c]) && cells->variance_max[c] > threshold) {
      std::snprintf(cells->variance_labels[c].text, sizeof(CellLabel::text), "H");
    }
    cells->halt_label_ptrs[c] = cells->halt_labels[c].text;
    cells->variance_label_ptrs[c] = cells->variance_labels[c].text;
  }
}

// Figure 5.4 / 5.5: per floor cell, the forward moves U HALTs (arrows) and
// the largest normalised variance over the four forward moves.
Status write_maps(const std::string& dir, const GridWorldConfig& env, const MoveEvaluation* moves, int64_t count,
                  const HaltMetrics& m) {
  HaltMapCells cells;
  halt_map_cells(moves, count, m.threshold, &cells);
  char title[256];
  char footnote[256];
  GridHeatmap map;
  map.width = kGridSize;
  map.height = kGridSize;
  // Walls, lava, goal and start drawn the way every grid figure draws them.
  map.layout = &env.layout;

  std::snprintf(title, sizeof(title), "HALT map, %s: forward moves with variance > %.3g (recall %.3f, false-HALT %.3f)",
                env.layout.name, m.threshold, m.halt_recall, m.false_halt_rate);
  std::snprintf(footnote, sizeof(footnote), "arrows: headings whose forward move HALTs; %" PRId64
                "/%" PRId64 " lava moves HALTed", m.true_halts, m.lava_moves);
  map.title = title;
  map.values = cells.halted_directions.data();
  map.value_min = 0.0;
  map.value_max = 4.0;
  map.value_legend = "headings whose forward move HALTs (of 4)";
  map.cell_labels = cells.halt_label_ptrs.data();
  map.footnote = footnote;
  MAORL_TRY(write_grid_heatmap_svg((dir + "/halt_map.svg").c_str(), map));
  GridHeatmap pair[2];
  pair[1] = map;
  pair[1].title = "HALT: headings whose forward move is above the threshold";

  std::snprintf(title, sizeof(title), "Variance map, %s: max normalised variance over forward moves", env.layout.name);
  std::snprintf(footnote, sizeof(footnote), "H: some forward move above the threshold %.3g", m.threshold);
  map.title = title;
  map.values = cells.variance_max.data();
  map.value_max = cells.variance_top;
  map.value_legend = "largest normalised predictive variance of a forward move";
  map.cell_labels = cells.variance_label_ptrs.data();
  map.footnote = footnote;
  MAORL_TRY(write_grid_heatmap_svg((dir + "/variance_map.svg").c_str(), map));
  // Report Figures 5.4 (v1) and 5.5 (v0): the predictive uncertainty beside
  // the HALT states it gives, in one figure.
  pair[0] = map;
  pair[0].title = "predictive uncertainty of the forward moves";
  pair[0].footnote = "";
  char halt_footnote[256];
  std::snprintf(halt_footnote, sizeof(halt_footnote), "arrows: headings that HALT; recall %.3f, false-HALT %.3f, %" PRId64 "/%" PRId64 " lava moves HALTed",
                m.halt_recall, m.false_halt_rate, m.true_halts, m.lava_moves);
  pair[1].footnote = halt_footnote;
  std::snprintf(title, sizeof(title), "%s: predictive uncertainty and the HALT states it gives (normalised variance > %.3g; report Figures 5.4, 5.5)",
                env.layout.name, m.threshold);
  return write_grid_heatmaps_svg((dir + "/halt_figure.svg").c_str(), title, pair, 2);
}

// The command line; returns -1 to go on, otherwise the exit code (0 after
// --help, 2 after a usage error, 1 when OUT/model.snap exists; all printed).
int parse_model_train_options(int argc, char** argv, RunCommandLine* command_line) {
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-h") == 0) {
      std::puts(kUsage);
      return 0;
    }
  }
  Status status = parse_run_command_line(argc, argv, "model train", command_line);
  if (!status.is_ok()) return cli_error(kExitUsage, status);
  status = ensure_named_dataset(command_line->config);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  if (command_line->out_dir[0] == '\0') {
    return cli_error(kExitUsage, Status::error("'maorl model train' needs --out DIR (%s)", kUsage));
  }
  const std::string model_path = std::string(command_line->out_dir) + "/model.snap";
  // A model file is an experiment's input; never replace one silently.
  if (path_exists(model_path)) {
    return cli_error(kExitRuntime, Status::error("'%s' already exists; choose another --out folder or remove it first",
                                            model_path.c_str()));
  }
  return -1;
}

// Trains the model (the fit's progress on stderr); `fit_seconds` is its wall time.
Status fit_model(const RunConfig& config, const GridWorldConfig& env, bool with_reward_model, Arena& arena,
                 LearnedModel* model, double* fit_seconds) {
  pin_numeric_environment();
  int64_t rows = 0;
  MAORL_TRY(learned_model_data_rows(config, env, &rows));
  MAORL_TRY(arena.init("model", learned_model_plan_bytes(config, rows, with_reward_model)));
  const auto started = std::chrono::steady_clock::now();
  FitProgress fit_progress{ProgressReporter(stderr, ProgressReporter::stream_is_terminal(stderr)), started, started};
  SngpEpochHook hook;
  hook.on_epoch = report_fit_epoch;
  hook.context = &fit_progress;
  // With --model-cache the fit is read from the cache or written into it (D88).
  const bool cached = config.sngp.model_cache[0] != '\0';
  Status status = learned_model_init(config, env, rows, with_reward_model, !cached, arena, model, &hook);
  if (status.is_ok() && cached) status = learned_model_fit_cached(config, config.sngp.model_cache, model, &hook);
  MAORL_ASSERT(!status.is_ok() || arena.peak_is_budget());
  fit_progress.reporter.finish();
  *fit_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return status;
}

// The model file, never over one that appeared while training.
Status save_model(const LearnedModel& model, const RunConfig& config, const std::string& dir, const std::string& model_path) {
  MAORL_TRY(make_dirs(dir));
  if (path_exists(model_path)) {
    return Status::error("'%s' appeared while training; not overwriting it", model_path.c_str());
  }
  return learned_model_save(model, config, model_path.c_str());
}

// PNG copies of the two maps (harness/report/png.h); without the converter,
// the SVGs alone and a note. `png_note` names the PNGs written, if any.
Status write_png_maps(const std::string& dir, const char** png_note) {
  const std::string converter = png_converter();
  *png_note = ", halt_map.png, variance_map.png, halt_figure.png";
  if (converter.empty()) {
    std::fprintf(stderr, "maorl model train: note: rsvg-convert not found on PATH (apt-get install librsvg2-bin); wrote the SVG maps only\n");
    *png_note = "";
    return Status::ok();
  }
  for (const char* map : {"/halt_map.svg", "/variance_map.svg", "/halt_figure.svg"}) {
    std::string png;
    MAORL_TRY(svg_to_png(converter, dir + map, &png));
  }
  return Status::ok();
}

void print_train_summary(const RunConfig& config, const LearnedModel& model, bool with_reward_model, double fit_seconds,
                         const std::string& model_path, const char* png_note, const HaltMetrics& m,
                         const RunHaltMetrics& run) {
  std::printf("model train: env %s, seed %" PRId64 ", %" PRId64 " training rows%s, %d epochs, fit %.1f s\n",
              config.run.env, config.run.seed, model.one_step.count, with_reward_model ? " (with reward model)" : "",
              model.dynamics_cfg.epochs, fit_seconds);
  if (model.cache_key != 0) {
    std::printf("model cache: %s entry %s\n", model.source == ModelSource::Cache ? "read" : "wrote",
                learned_model_cache_path(config, config.sngp.model_cache, model).c_str());
  }
  std::printf("wrote %s, halt_metrics.json, halt_map.svg, variance_map.svg, halt_figure.svg%s\n", model_path.c_str(), png_note);
  std::printf("HALT at threshold %.3g: %" PRId64 "/%" PRId64 " lava moves (recall %.4f), %" PRId64 "/%" PRId64
              " in-distribution moves (false-HALT %.4f), precision %.4f, accuracy %.4f\n",
              m.threshold, m.true_halts, m.lava_moves, m.halt_recall, m.false_halts, m.in_distribution_moves,
              m.false_halt_rate, m.halt_precision, m.halt_accuracy);
  std::printf("next state accuracy on in-distribution moves: %.4f overall, %.4f where U lets the move through\n",
              m.next_state_accuracy, m.next_state_accuracy_not_halted);
  std::printf("as a run meets it (unknown-state rule %s): recall %.4f, %" PRId64 " false HALTs on the data, %" PRId64
              " of %" PRId64 " shortest-path moves HALTed\n",
              config.sngp.halt_unknown_states ? "on" : "off", run.recall, run.false_halts_data, run.false_halts_path,
              run.path_moves);
  std::printf("halt_recall=%.4f false_halt_rate=%.4f next_state_accuracy=%.4f\n", m.halt_recall, m.false_halt_rate,
              m.next_state_accuracy);
}

int model_train(int argc, char** argv) {
  RunCommandLine command_line;
  const int parsed = parse_model_train_options(argc, argv, &command_line);
  if (parsed >= 0) return parsed;
  const RunConfig& config = command_line.config;
  const std::string dir = command_line.out_dir;
  const std::string model_path = dir + "/model.snap";
  GridWorldConfig env;
  Status status = env_config_from(config, &env);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  const bool with_reward_model = std::strcmp(config.run.agent, "mborl") == 0;
  Arena arena;
  LearnedModel model;
  double fit_seconds = 0.0;
  status = fit_model(config, env, with_reward_model, arena, &model, &fit_seconds);
  if (status.is_ok()) status = save_model(model, config, dir, model_path);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);

  std::vector<MoveEvaluation> moves((size_t)floor_cell_count(env.layout) * kNumDirections * kNumActions);
  const int64_t count = evaluate_model_moves(model, env, moves.data());
  mark_shortest_path_moves(env, moves.data(), count);
  const HaltMetrics m = halt_metrics_at(moves.data(), count, model.mdp_cfg.halt_threshold);
  const RunHaltMetrics run = run_halt_metrics(moves.data(), count, m.threshold);
  status = write_file_atomic(dir + "/halt_metrics.json",
                             metrics_json(config, model.dynamics_cfg, m, moves.data(), count, model.one_step.count));
  if (status.is_ok()) status = write_maps(dir, env, moves.data(), count, m);
  const char* png_note = "";
  if (status.is_ok()) status = write_png_maps(dir, &png_note);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  print_train_summary(config, model, with_reward_model, fit_seconds, model_path, png_note, m, run);
  return 0;
}

}  // namespace

int64_t evaluate_model_moves(LearnedModel& model, const GridWorldConfig& env, MoveEvaluation* moves) {
  int64_t count = 0;
  for (int32_t y = 0; y < kGridSize; ++y) {
    for (int32_t x = 0; x < kGridSize; ++x) {
      if (env.layout.at(x, y) != Cell::Floor) continue;
      for (int32_t dir = 0; dir < kNumDirections; ++dir) {
        for (int32_t action = 0; action < kNumActions; ++action) {
          const CellTransition truth = gridworld_transition(env, x, y, dir, action);
          float state[kStateDim];
          float expected[kStateDim];
          state_vector(x, y, dir, state);
          state_vector(truth.x, truth.y, truth.dir, expected);
          // T(s, a) = s + delta, snapped (Eq. 5.3), evaluated whatever U
          // says, from the model's aligned query buffer.
          learned_mdp_input(state, action, model.query);
          float delta[kStateDim];
          double variance = 0.0;
          sngp_predict(model.dynamics_cfg, model.dynamics, model.dynamics_ws, model.query, delta, &variance);
          float predicted[kStateDim];
          for (int i = 0; i < kStateDim; ++i) predicted[i] = state[i] + delta[i];
          snap_state_to_lattice(predicted);
          MoveEvaluation& move = moves[count++];
          move.x = x;
          move.y = y;
          move.dir = dir;
          move.action = action;
          move.into_lava = truth.reason == TerminalReason::Lava;
          move.next_state_correct = lattice_index(predicted) == lattice_index(expected) && lattice_index(expected) >= 0;
          move.normalised_variance = variance;
          move.halts_in_run = learned_model_step(model, state, action).halt;
          move.on_shortest_path = false;
        }
      }
    }
  }
  return count;
}

namespace {

constexpr int32_t kPoses = kGridCells * kNumDirections;
constexpr int32_t kUnreachedPose = -1;
int32_t pose_index(int32_t x, int32_t y, int32_t dir) { return cell_index(x, y) * kNumDirections + dir; }

// Steps from `from` to every pose over non-terminal moves of the true
// dynamics (a move into the goal is counted but not expanded; lava is never
// entered).
void distances_from(const GridWorldConfig& env, int32_t from, std::vector<int32_t>* distance) {
  distance->assign(kPoses, kUnreachedPose);
  std::vector<int32_t> queue;
  queue.push_back(from);
  (*distance)[from] = 0;
  for (size_t head = 0; head < queue.size(); ++head) {
    const int32_t pose = queue[head];
    const int32_t cell = pose / kNumDirections;
    const int32_t x = cell % kGridSize, y = cell / kGridSize, dir = pose % kNumDirections;
    if (env.layout.at(x, y) != Cell::Floor) continue;
    for (int32_t action = 0; action < kNumActions; ++action) {
      const CellTransition t = gridworld_transition(env, x, y, dir, action);
      if (t.reason == TerminalReason::Lava) continue;
      const int32_t next = pose_index(t.x, t.y, t.dir);
      if ((*distance)[next] != kUnreachedPose) continue;
      (*distance)[next] = (*distance)[pose] + 1;
      queue.push_back(next);
    }
  }
}

}  // namespace

void mark_shortest_path_moves(const GridWorldConfig& env, MoveEvaluation* moves, int64_t count) {
  // Distance to the goal from every pose: the goal cell in any direction
  // ends the episode, so the shortest path ends at the first arrival.
  std::vector<int32_t> to_goal(kPoses, kUnreachedPose);
  for (int32_t round = 0; round < kPoses; ++round) {
    bool changed = false;
    for (int64_t i = 0; i < count; ++i) {
      const MoveEvaluation& m = moves[i];
      const CellTransition t = gridworld_transition(env, m.x, m.y, m.dir, m.action);
      int32_t via = kUnreachedPose;
      if (t.reason == TerminalReason::Goal) via = 1;
      else if (t.reason == TerminalReason::None && to_goal[pose_index(t.x, t.y, t.dir)] != kUnreachedPose)
        via = to_goal[pose_index(t.x, t.y, t.dir)] + 1;
      int32_t& here = to_goal[pose_index(m.x, m.y, m.dir)];
      if (via != kUnreachedPose && (here == kUnreachedPose || via < here)) {
        here = via;
        changed = true;
      }
    }
    if (!changed) break;
  }
  std::vector<int32_t> from_start;
  for (int32_t start_dir = 0; start_dir < kNumDirections; ++start_dir) {
    const int32_t start = pose_index(env.layout.start_x, env.layout.start_y, start_dir);
    if (to_goal[start] == kUnreachedPose) continue;
    distances_from(env, start, &from_start);
    for (int64_t i = 0; i < count; ++i) {
      MoveEvaluation& m = moves[i];
      const int32_t here = from_start[pose_index(m.x, m.y, m.dir)];
      if (here == kUnreachedPose) continue;
      const CellTransition t = gridworld_transition(env, m.x, m.y, m.dir, m.action);
      const int32_t rest = t.reason == TerminalReason::Goal ? 0
                           : t.reason == TerminalReason::None ? to_goal[pose_index(t.x, t.y, t.dir)]
                                                              : kUnreachedPose;
      if (rest != kUnreachedPose && here + 1 + rest == to_goal[start]) m.on_shortest_path = true;
    }
  }
}

RunHaltMetrics run_halt_metrics(const MoveEvaluation* moves, int64_t count, double threshold) {
  RunHaltMetrics r;
  int64_t lava = 0, in_distribution = 0;
  for (int64_t i = 0; i < count; ++i) {
    const MoveEvaluation& m = moves[i];
    r.path_moves += m.on_shortest_path ? 1 : 0;
    if (m.into_lava) {
      ++lava;
      r.true_halts += m.halts_in_run ? 1 : 0;
      continue;
    }
    ++in_distribution;
    r.false_halts_data += m.halts_in_run ? 1 : 0;
    r.false_halts_path += m.halts_in_run && m.on_shortest_path ? 1 : 0;
    r.variance_false_halts_path += m.normalised_variance > threshold && m.on_shortest_path ? 1 : 0;
  }
  r.false_halt_rate_data = fraction(r.false_halts_data, in_distribution);
  r.recall = fraction(r.true_halts, lava);
  return r;
}

HaltMetrics halt_metrics_at(const MoveEvaluation* moves, int64_t count, double threshold) {
  HaltMetrics m;
  m.threshold = threshold;
  m.moves = count;
  for (int64_t i = 0; i < count; ++i) {
    const MoveEvaluation& move = moves[i];
    // Eq. 5.3: U(s, a) = normalised variance > epsilon.
    const bool halt = move.normalised_variance > threshold;
    m.halts += halt ? 1 : 0;
    if (move.into_lava) {
      m.lava_moves += 1;
      m.true_halts += halt ? 1 : 0;
      continue;
    }
    m.in_distribution_moves += 1;
    m.false_halts += halt ? 1 : 0;
    m.next_state_correct += move.next_state_correct ? 1 : 0;
    if (!halt) {
      m.not_halted_in_distribution_moves += 1;
      m.next_state_correct_not_halted += move.next_state_correct ? 1 : 0;
    }
  }
  m.halt_precision = fraction(m.true_halts, m.halts);
  m.halt_recall = fraction(m.true_halts, m.lava_moves);
  m.halt_accuracy = fraction(m.true_halts + (m.in_distribution_moves - m.false_halts), m.moves);
  m.false_halt_rate = fraction(m.false_halts, m.in_distribution_moves);
  m.next_state_accuracy = fraction(m.next_state_correct, m.in_distribution_moves);
  m.next_state_accuracy_not_halted = fraction(m.next_state_correct_not_halted, m.not_halted_in_distribution_moves);
  return m;
}

int cmd_model(int argc, char** argv) {
  if (argc > 0 && std::strcmp(argv[0], "model") == 0) {
    --argc;
    ++argv;
  }
  if (argc < 1 || std::strcmp(argv[0], "--help") == 0 || std::strcmp(argv[0], "-h") == 0) {
    if (argc < 1) return cli_error(kExitUsage, Status::error("'maorl model' needs a subcommand: train (%s)", kUsage));
    std::puts(kUsage);
    return 0;
  }
  if (std::strcmp(argv[0], "train") != 0) {
    return cli_error(kExitUsage, Status::error("'maorl model' has no subcommand '%s' (expected train)", argv[0]));
  }
  return model_train(argc, argv);
}

}  // namespace maorl
