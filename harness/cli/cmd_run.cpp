// maorl run / resume / verify / plan: the run folder, metrics.csv,
// summary.json, snapshots and their replay. This is the only place that
// reads the wall clock, and only for the progress line and the wall-time
// column: neither feeds back into the engine.
#include "harness/io/files.h"
#include "harness/io/cli.h"
#include "harness/cli/cmd_run.h"
#include "harness/cli/dataset_suite.h"

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <dirent.h>
#include <memory>
#include <string>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

#include "core/determinism.h"
#include "harness/agents/agents_maorl.h"
#include "harness/engine/engine.h"
#include "harness/io/json_io.h"
#include "harness/agents/learned_model.h"
#include "harness/engine/memory_budget.h"
#include "harness/io/progress.h"
#include "harness/engine/run_config.h"

namespace maorl {
namespace {

using Clock = std::chrono::steady_clock;

// maorl run --profile: the hooks the engine and the aligner call at each
// phase boundary. Only these read the clock.
struct ProfileRecorder {
  RunProfile* out = nullptr;
  Clock::time_point open[(int)RunPhase::kCount];
  Clock::time_point align_open[(int)AlignPhase::kCount];
};

void record_run_phase(void* context, RunPhase phase, bool begin) {
  ProfileRecorder& r = *static_cast<ProfileRecorder*>(context);
  const int p = (int)phase;
  const Clock::time_point now = Clock::now();
  if (begin) {
    r.open[p] = now;
    return;
  }
  r.out->seconds[p] += std::chrono::duration<double>(now - r.open[p]).count();
  r.out->calls[p] += 1;
}

void record_align_phase(void* context, AlignPhase phase, bool begin) {
  ProfileRecorder& r = *static_cast<ProfileRecorder*>(context);
  const int p = (int)phase;
  const Clock::time_point now = Clock::now();
  if (begin) {
    r.align_open[p] = now;
    return;
  }
  r.out->align_seconds[p] += std::chrono::duration<double>(now - r.align_open[p]).count();
  r.out->align_calls[p] += 1;
}

// Every metrics.csv column once: X(name, printf format, value of EpisodeMetrics m).
// The header, each row and the column indices the summary reads all come
// from this list (docs/decisions.md D48).
#define MAORL_METRICS_COLUMNS(X)                                          \
  X(episode, "%" PRId64, m.episode)                                       \
  X(steps, "%" PRId64, m.steps)                                           \
  X(global_step, "%" PRId64, m.global_step)                               \
  X(train_return, "%.6f", m.train_return)                                 \
  X(train_reason, "%s", terminal_reason_name(m.train_reason))             \
  X(greedy_return, "%.6f", m.greedy.episode_return)                       \
  X(greedy_length, "%" PRId64, m.greedy.length)                           \
  X(greedy_reason, "%s", terminal_reason_name(m.greedy.reason))           \
  X(greedy_distance, "%d", m.greedy.distance_to_goal)                     \
  X(explore_return, "%.6f", m.explore.episode_return)                     \
  X(explore_reason, "%s", terminal_reason_name(m.explore.reason))         \
  X(explore_distance, "%d", m.explore.distance_to_goal)                   \
  X(epsilon, "%.6f", m.epsilon)                                           \
  X(mean_loss, "%.8g", m.mean_loss)                                       \
  X(mmd, "%.8g", m.diagnostics.mmd)                                       \
  X(nonzero_priorities, "%" PRId64, m.diagnostics.nonzero_priorities)     \
  X(max_priority, "%.8g", m.diagnostics.max_priority)                     \
  X(goal_mass, "%.8g", m.diagnostics.goal_mass)                           \
  X(ood_rows, "%" PRId64, m.diagnostics.ood_rows)                         \
  X(halts, "%" PRId64, m.diagnostics.halts)                               \
  X(state_hash, "0x%016" PRIx64, m.state_hash)                            \
  X(wall_seconds, "%.3f", wall_seconds)

enum MetricsColumn : int {
#define MAORL_METRICS_COLUMN_ENUM(name, format, value) kColumn_##name,
  MAORL_METRICS_COLUMNS(MAORL_METRICS_COLUMN_ENUM)
#undef MAORL_METRICS_COLUMN_ENUM
  kMetricsColumnCount
};

std::string metrics_header() {
  std::string header;
#define MAORL_METRICS_COLUMN_NAME(name, format, value) header += header.empty() ? #name : "," #name;
  MAORL_METRICS_COLUMNS(MAORL_METRICS_COLUMN_NAME)
#undef MAORL_METRICS_COLUMN_NAME
  return header + "\n";
}

std::string format_metrics_row(const EpisodeMetrics& m, double wall_seconds) {
  std::string row;
  char cell[64];
#define MAORL_METRICS_COLUMN_VALUE(name, format, value) \
  std::snprintf(cell, sizeof(cell), format, value);     \
  if (kColumn_##name > 0) row += ',';                   \
  row += cell;
  MAORL_METRICS_COLUMNS(MAORL_METRICS_COLUMN_VALUE)
#undef MAORL_METRICS_COLUMN_VALUE
  return row + "\n";
}

std::string snapshot_path(const std::string& dir, int64_t step) {
  char name[64];
  std::snprintf(name, sizeof(name), "/snapshots/step_%012" PRId64 ".snap", step);
  return dir + name;
}

struct RunTotals {
  double final_greedy_return = 0.0;
  int64_t greedy_successes_last50 = 0;
  int64_t explore_successes_last50 = 0;
  int64_t train_successes_last50 = 0;
  int64_t evaluations_last50 = 0;
  int64_t first_success_episode = -1;
};

// heatmaps/episode_<6 digits>.csv: x, y, sampling_mass, visitation per cell.
Status write_heatmap(const std::string& dir, const Engine& engine, int64_t episode) {
  MAORL_TRY(make_dirs(dir + "/heatmaps"));
  std::string text = "x,y,sampling_mass,visitation\n";
  char line[128];
  for (int y = 0; y < kGridSize; ++y) {
    for (int x = 0; x < kGridSize; ++x) {
      const int c = y * kGridSize + x;
      if (engine.env_cfg.layout.at(x, y) == Cell::Wall) {
        std::snprintf(line, sizeof(line), "%d,%d,nan,nan\n", x, y);  // drawn grey
      } else {
        std::snprintf(line, sizeof(line), "%d,%d,%.9g,%.9g\n", x, y, engine.heatmap_mass[c], engine.heatmap_visits[c]);
      }
      text += line;
    }
  }
  char name[64];
  std::snprintf(name, sizeof(name), "/heatmaps/episode_%06lld.csv", (long long)episode);
  return write_file_atomic(dir + name, text);
}

// Drives an engine to the end of its run, writing metrics rows, snapshots,
// the progress line and the summary. `metrics` is the open metrics.csv.
Status drive(Engine& engine, const std::string& dir, FILE* metrics, Clock::time_point started,
             double wall_offset_seconds, RunTotals* totals, std::vector<EpisodeMetrics>* history,
             const RunControl& control, RunOutcome* outcome) {
  const int64_t snapshot_every = engine.config.run.snapshot_every;
  std::string last_snapshot = "(none: rerun from the seed)";
  Clock::time_point last_progress = Clock::now();
  int64_t last_progress_steps = engine.run.global_step[0];
  // The ETA extrapolates this process's rate: a resumed run counts from the
  // episode it resumed at.
  const Clock::time_point progress_started = Clock::now();
  const int64_t first_episode = engine.run.episode[0];
  std::unique_ptr<ProgressReporter> reporter;
  if (control.progress) reporter.reset(new ProgressReporter(stderr, ProgressReporter::stream_is_terminal(stderr)));
  // A terminal's line is cheap to rewrite, so it updates more often.
  const double progress_every = reporter != nullptr && reporter->terminal() ? 0.5 : 2.0;
  EpisodeMetrics m{};
  while (!engine_finished(engine)) {
    const bool episode_ended = engine_step(engine, &m);
    if (!engine.fault.is_ok()) {
      return Status::error("%s; the run stopped; last good snapshot: %s", engine.fault.message(), last_snapshot.c_str());
    }
    if (episode_ended) {
      {
        RunPhaseScope phase(engine.phase_hook, RunPhase::kMetricsIo);
        const double wall = wall_offset_seconds + std::chrono::duration<double>(Clock::now() - started).count();
        const std::string row = format_metrics_row(m, wall);
        if (std::fputs(row.c_str(), metrics) < 0 || std::fflush(metrics) != 0) {
          return Status::error("cannot append to '%s/metrics.csv' (disk full?)", dir.c_str());
        }
        if (history != nullptr) history->push_back(m);
      }
      if (m.heatmap_ready) {
        RunPhaseScope phase(engine.phase_hook, RunPhase::kHeatmaps);
        MAORL_TRY(write_heatmap(dir, engine, m.episode));
      }
      const Clock::time_point now = Clock::now();
      const double since = std::chrono::duration<double>(now - last_progress).count();
      if (reporter != nullptr && (since >= progress_every || engine_finished(engine))) {
        const double rate = (double)(engine.run.global_step[0] - last_progress_steps) / (since > 0 ? since : 1.0);
        const double elapsed = std::chrono::duration<double>(now - progress_started).count();
        char text[256];
        std::snprintf(text, sizeof(text), "episode %" PRId64 "/%d  steps/s %.0f  last greedy return %.3f (%s)  elapsed %s  %s",
                      m.episode, engine.config.run.episodes, rate, m.greedy.episode_return, terminal_reason_name(m.greedy.reason),
                      format_duration(elapsed).c_str(),
                      eta_text(elapsed, (double)(m.episode - first_episode), (double)(engine.config.run.episodes - m.episode)).c_str());
        reporter->status(text);
        last_progress = now;
        last_progress_steps = engine.run.global_step[0];
      }
    }
    const int64_t step = engine.run.global_step[0];
    if (snapshot_every > 0 && step % snapshot_every == 0 && !engine_finished(engine)) {
      RunPhaseScope phase(engine.phase_hook, RunPhase::kSnapshots);
      MAORL_TRY(engine_write_snapshot(engine, snapshot_path(dir, step).c_str()));
      last_snapshot = snapshot_path(dir, step);
      outcome->last_snapshot = last_snapshot;
    }
    if (control.should_stop != nullptr && !engine_finished(engine) && control.should_stop(control.context)) {
      outcome->stopped = true;
      break;
    }
  }
  const std::string final_snapshot = snapshot_path(dir, engine.run.global_step[0]);
  if (final_snapshot != last_snapshot) {
    RunPhaseScope phase(engine.phase_hook, RunPhase::kSnapshots);
    MAORL_TRY(engine_write_snapshot(engine, final_snapshot.c_str()));
  }
  outcome->last_snapshot = final_snapshot;
  (void)totals;
  return Status::ok();
}

// Reads metrics.csv back for the summary (works for resumed runs too).
Status summarise_metrics(const std::string& path, RunTotals* totals, int64_t* rows_out) {
  FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return Status::error("cannot read '%s': %s", path.c_str(), std::strerror(errno));
  char line[2048];
  std::vector<std::string> rows;
  bool header = true;
  while (std::fgets(line, sizeof(line), f) != nullptr) {
    if (header) {
      header = false;
      continue;
    }
    rows.push_back(line);
  }
  std::fclose(f);
  *rows_out = (int64_t)rows.size();
  const size_t first_window = rows.size() > 50 ? rows.size() - 50 : 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    const std::vector<std::string> cols = split_csv_line(rows[i]);
    if (cols.size() < (size_t)kMetricsColumnCount) return Status::error("'%s' row %zu is malformed", path.c_str(), i + 2);
    const bool greedy_goal = cols[kColumn_greedy_reason] == "goal";
    if (greedy_goal && totals->first_success_episode < 0) totals->first_success_episode = std::atoll(cols[kColumn_episode].c_str());
    if (i + 1 == rows.size()) totals->final_greedy_return = std::atof(cols[kColumn_greedy_return].c_str());
    if (i >= first_window) {
      totals->evaluations_last50 += 1;
      totals->greedy_successes_last50 += greedy_goal ? 1 : 0;
      totals->explore_successes_last50 += cols[kColumn_explore_reason] == "goal" ? 1 : 0;
      totals->train_successes_last50 += cols[kColumn_train_reason] == "goal" ? 1 : 0;
    }
  }
  return Status::ok();
}

Status write_summary(const std::string& dir, const Engine& engine, double wall_seconds) {
  RunTotals totals;
  int64_t rows = 0;
  MAORL_TRY(summarise_metrics(dir + "/metrics.csv", &totals, &rows));
  const double n = totals.evaluations_last50 > 0 ? (double)totals.evaluations_last50 : 1.0;
  // The keys, their order and their precision are those of the printf
  // template this replaced (json_fixed: the value "%.4f" printed, read back),
  // so readers and the sweep tables see the same numbers; the strings are
  // escaped, so a map path with quotes or non-ASCII letters stays readable.
  char hash[32];
  std::snprintf(hash, sizeof(hash), "0x%016" PRIx64, engine_state_hash(engine));
  Json summary = Json::object();
  summary["env"] = std::string(engine.config.run.env);
  summary["agent"] = std::string(engine.config.run.agent);
  summary["seed"] = engine.config.run.seed;
  summary["episodes"] = engine.run.episode[0];
  summary["steps"] = engine.run.global_step[0];
  summary["state_hash"] = hash;
  summary["isa"] = std::string(build_isa_name());
  summary["final_greedy_return"] = json_fixed(totals.final_greedy_return, 6);
  summary["greedy_success_rate_last50"] = json_fixed((double)totals.greedy_successes_last50 / n, 4);
  summary["explore_success_rate_last50"] = json_fixed((double)totals.explore_successes_last50 / n, 4);
  summary["train_success_rate_last50"] = json_fixed((double)totals.train_successes_last50 / n, 4);
  summary["first_greedy_success_episode"] = totals.first_success_episode;
  summary["metrics_rows"] = rows;
  summary["wall_seconds"] = json_fixed(wall_seconds, 3);
  if (const LearnedModel* model = maorl_learned_model(engine)) {
    // Where the SNGP state came from, and the model cache's key of the fit when the cache was used (D88).
    Json source = Json::object();
    source["source"] = std::string(model_source_name(model->source));
    if (model->cache_key != 0) {
      char key[32];
      std::snprintf(key, sizeof(key), "%016" PRIx64, model->cache_key);
      source["cache_key"] = std::string(key);
    }
    summary["model"] = source;
  }
  return write_file_atomic(dir + "/summary.json", json_text(summary));
}

Status write_config_file(const std::string& dir, const RunConfig& config) {
  static char text[1 << 16];
  const int64_t n = write_run_config_toml(config, text, sizeof(text));
  if (n < 0) return Status::error("resolved configuration does not fit the output buffer");
  return write_file_atomic(dir + "/config.toml", std::string(text, (size_t)n));
}

std::string default_out_dir(const RunConfig& config) {
  std::string env = config.run.env;
  const size_t slash = env.find_last_of('/');
  if (slash != std::string::npos) env = env.substr(slash + 1);
  char name[256];
  std::snprintf(name, sizeof(name), "runs/%s-%s-seed%" PRId64, env.c_str(), config.run.agent, config.run.seed);
  return name;
}

std::string parent_dir(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return path.substr(0, slash);
}

double read_wall_offset(const std::string& metrics_path, int64_t keep_rows, std::string* kept_text) {
  // Keeps the header and the first keep_rows rows (the episodes before the
  // snapshot); rows after it are regenerated identically by the resume.
  FILE* f = std::fopen(metrics_path.c_str(), "rb");
  if (f == nullptr) return 0.0;
  char line[2048];
  int64_t index = -1;
  double wall = 0.0;
  while (std::fgets(line, sizeof(line), f) != nullptr) {
    if (index < keep_rows) {
      *kept_text += line;
      if (index >= 0) {
        const char* last = std::strrchr(line, ',');
        if (last != nullptr) wall = std::atof(last + 1);
      }
    }
    ++index;
  }
  std::fclose(f);
  return wall;
}

}  // namespace

Status run_to_folder(const RunConfig& config, const std::string& out_dir, const RunControl& control, RunOutcome* outcome) {
  *outcome = RunOutcome();
  const std::string dir = !out_dir.empty() ? out_dir : default_out_dir(config);
  outcome->dir = dir;
  if (path_exists(dir + "/metrics.csv") || path_exists(dir + "/summary.json")) {
    return Status::error("run folder '%s' already holds a run; choose another --out, or continue it with 'maorl resume %s/snapshots/<latest>.snap'",
                         dir.c_str(), dir.c_str());
  }
  Engine* engine = new (std::nothrow) Engine();
  if (engine == nullptr) return Status::error("out of memory");
  ProfileRecorder recorder;
  RunPhaseHook run_hook;
  AlignPhaseHook align_hook;
  if (control.profile != nullptr) {
    *control.profile = RunProfile();
    recorder.out = control.profile;
    run_hook.mark = record_run_phase;
    run_hook.context = &recorder;
    align_hook.mark = record_align_phase;
    align_hook.context = &recorder;
    engine->phase_hook = &run_hook;
  }
  const Clock::time_point started = Clock::now();
  Status status = engine_init(config, true, engine);
  if (!status.is_ok()) {
    delete engine;
    return status;
  }
  if (control.profile != nullptr) {
    Aligner* aligner = maorl_aligner(*engine);
    if (aligner != nullptr) aligner->phase_hook = &align_hook;
  }
  status = make_dirs(dir + "/snapshots");
  if (status.is_ok()) status = write_config_file(dir, engine->config);
  FILE* metrics = nullptr;
  if (status.is_ok()) {
    metrics = std::fopen((dir + "/metrics.csv").c_str(), "wb");
    if (metrics == nullptr) status = Status::error("cannot create '%s/metrics.csv': %s", dir.c_str(), std::strerror(errno));
  }
  if (status.is_ok() && std::fputs(metrics_header().c_str(), metrics) < 0) status = Status::error("cannot write metrics.csv");
  if (control.progress) {
    std::fprintf(stderr, "maorl run: env %s, agent %s, seed %" PRId64 ", %d episodes -> %s\n", engine->config.run.env,
                 engine->config.run.agent, engine->config.run.seed, engine->config.run.episodes, dir.c_str());
  }
  if (status.is_ok()) status = drive(*engine, dir, metrics, started, 0.0, nullptr, nullptr, control, outcome);
  if (metrics != nullptr) std::fclose(metrics);
  const double wall = std::chrono::duration<double>(Clock::now() - started).count();
  if (status.is_ok() && !outcome->stopped) {
    RunPhaseScope phase(engine->phase_hook, RunPhase::kMetricsIo);
    status = write_summary(dir, *engine, wall);
  }
  outcome->wall_seconds = wall;
  outcome->state_hash = engine_state_hash(*engine);
  if (control.profile != nullptr) {
    RunProfile& p = *control.profile;
    p.wall_seconds = std::chrono::duration<double>(Clock::now() - started).count();
    p.steps = engine->run.global_step[0];
    p.episodes = engine->run.episode[0];
    if (const LearnedModel* model = maorl_learned_model(*engine)) {
      p.model_table_hits = model->table_hits;
      p.model_live_queries = model->live_queries;
    }
    Aligner* aligner = maorl_aligner(*engine);
    if (aligner != nullptr) aligner->phase_hook = nullptr;
    engine->phase_hook = nullptr;
  }
  delete engine;
  return status;
}

std::string format_run_profile(const RunProfile& p) {
  struct Row {
    const char* label;
    int phase;        // RunPhase, or -1
    int align_phase;  // AlignPhase, or -1
  };
  static const Row rows[] = {
      {"init: memory plan (dataset + K_YY sizing, scratch)", (int)RunPhase::kPlan, -1},
      {"init: dataset generation", (int)RunPhase::kDataset, -1},
      {"init: SNGP fit (one-step data, fit/load)", (int)RunPhase::kSngpFit, -1},
      {"init: model table (lattice inputs)", (int)RunPhase::kModelTable, -1},
      {"init: K_YY build (aligner plan + init)", (int)RunPhase::kAlignerInit, -1},
      {"init: OOD prefill", (int)RunPhase::kPrefill, -1},
      {"step: act (epsilon-greedy Q)", (int)RunPhase::kAct, -1},
      {"step: rollout model step (HALT incl.)", (int)RunPhase::kRolloutStep, -1},
      {"step: store (n-step rows, align push)", (int)RunPhase::kStore, -1},
      {"  align: evict_row", -1, (int)AlignPhase::kEvictRow},
      {"  align: new_kernel_row", -1, (int)AlignPhase::kNewKernelRow},
      {"  align: linear_term", -1, (int)AlignPhase::kLinearTerm},
      {"  align: self_term", -1, (int)AlignPhase::kSelfTerm},
      {"step: sample (align step + draws)", (int)RunPhase::kSample, -1},
      {"  align: gradient_adam", -1, (int)AlignPhase::kGradientAdam},
      {"  align: projection", -1, (int)AlignPhase::kProjection},
      {"  align: sampling_table", -1, (int)AlignPhase::kSamplingTable},
      {"  align: sampling (minibatch draws)", -1, (int)AlignPhase::kSampling},
      {"step: DQN update", (int)RunPhase::kDqnUpdate, -1},
      {"episode: evaluation rollouts", (int)RunPhase::kEvaluation, -1},
      {"episode: MMD probe + diagnostics", (int)RunPhase::kMmdProbe, -1},
      {"episode: finite checks", (int)RunPhase::kEpisodeChecks, -1},
      {"episode: heatmaps (maps + files)", (int)RunPhase::kHeatmaps, -1},
      {"episode: state hash (metrics row)", (int)RunPhase::kStateHash, -1},
      {"driver: snapshots", (int)RunPhase::kSnapshots, -1},
      {"driver: metrics I/O (rows + summary)", (int)RunPhase::kMetricsIo, -1},
  };
  std::string text;
  char line[256];
  std::snprintf(line, sizeof(line), "profile: %" PRId64 " steps, %" PRId64 " episodes, wall %.3f s\n", p.steps, p.episodes,
                p.wall_seconds);
  text += line;
  std::snprintf(line, sizeof(line), "%-52s %9s %10s %7s %12s\n", "phase", "calls", "total_s", "share", "per_call_us");
  text += line;
  const double wall = p.wall_seconds > 0.0 ? p.wall_seconds : 1.0;
  double accounted = 0.0;
  for (const Row& row : rows) {
    const double seconds = row.phase >= 0 ? p.seconds[row.phase] : p.align_seconds[row.align_phase];
    const int64_t calls = row.phase >= 0 ? p.calls[row.phase] : p.align_calls[row.align_phase];
    if (row.phase >= 0) accounted += seconds;
    std::snprintf(line, sizeof(line), "%-52s %9" PRId64 " %10.3f %6.1f%% %12.2f\n", row.label, calls, seconds,
                  100.0 * seconds / wall, calls > 0 ? 1e6 * seconds / (double)calls : 0.0);
    text += line;
  }
  std::snprintf(line, sizeof(line), "%-52s %9s %10.3f %6.1f%% %12s\n", "other (outside every phase)", "", p.wall_seconds - accounted,
                100.0 * (p.wall_seconds - accounted) / wall, "");
  text += line;
  const int64_t queries = p.model_table_hits + p.model_live_queries;
  if (queries > 0) {
    std::snprintf(line, sizeof(line), "model_table_hits=%" PRId64 " model_live_queries=%" PRId64 "\n", p.model_table_hits,
                  p.model_live_queries);
    text += line;
  }
  return text;
}

// What a reader should look at first (README "Quick start"): how often the
// learned policies reached the goal at the end of training, from the
// summary.json just written. stderr, so stdout stays machine-readable.
static void print_outcome_line(const std::string& dir) {
  Json summary;
  if (!json_read_object_file(dir + "/summary.json", &summary).is_ok()) return;
  auto number = [&](const char* key) {
    double value = -1.0;
    return json_get_number(summary, key, &value) ? value : -1.0;
  };
  const double greedy = number("greedy_success_rate_last50");
  const double explore = number("explore_success_rate_last50");
  const double train = number("train_success_rate_last50");
  const double first = number("first_greedy_success_episode");
  if (greedy < 0.0 || explore < 0.0 || train < 0.0) return;
  char first_text[64] = "never";
  if (first > 0.0) std::snprintf(first_text, sizeof(first_text), "first at episode %.0f", first);
  std::fprintf(stderr,
               "maorl run: goal reached in the last 50 evaluations: greedy %.0f%% (%s), epsilon-0.05 %.0f%%, "
               "training episodes %.0f%%\n",
               100.0 * greedy, first_text, 100.0 * explore, 100.0 * train);
}

int cmd_run(int argc, char** argv) {
  RunCommandLine cl;
  Status status = parse_run_command_line(argc, argv, "run", &cl);
  if (!status.is_ok()) {
    return cli_error(kExitUsage, status);
  }
  status = ensure_named_dataset(cl.config);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  RunOutcome outcome;
  RunControl control;
  RunProfile profile;
  if (cl.profile) control.profile = &profile;
  status = run_to_folder(cl.config, cl.out_dir, control, &outcome);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  print_outcome_line(outcome.dir);
  if (cl.profile) std::fputs(format_run_profile(profile).c_str(), stdout);
  std::printf("run_dir=%s\nwall_seconds=%.3f\nstate_hash=0x%016" PRIx64 "\n", outcome.dir.c_str(), outcome.wall_seconds,
              outcome.state_hash);
  return 0;
}

Status resume_from_snapshot(const char* snapshot, const std::string& out, const RunControl& control, RunOutcome* outcome) {
  *outcome = RunOutcome();
  RunConfig config;
  MAORL_TRY(snapshot_read_config(snapshot, &config));
  Engine* engine = new (std::nothrow) Engine();
  if (engine == nullptr) return Status::error("out of memory");
  const Clock::time_point started = Clock::now();
  Status status = engine_init(config, false, engine);
  if (status.is_ok()) status = engine_restore_snapshot(*engine, snapshot);
  if (!status.is_ok()) {
    delete engine;
    return status;
  }
  const std::string run_dir = parent_dir(parent_dir(snapshot));
  const bool in_place = out.empty() || out == run_dir;
  const std::string dir = in_place ? run_dir : out;
  outcome->dir = dir;
  if (!in_place && (path_exists(dir + "/metrics.csv") || path_exists(dir + "/summary.json"))) {
    delete engine;
    return Status::error("run folder '%s' already holds a run; choose another --out", dir.c_str());
  }
  std::string kept = metrics_header();
  double wall_offset = 0.0;
  if (in_place) {
    kept.clear();
    wall_offset = read_wall_offset(dir + "/metrics.csv", engine->run.episode[0], &kept);
    if (kept.empty()) kept = metrics_header();
  }
  status = make_dirs(dir + "/snapshots");
  if (status.is_ok()) status = write_config_file(dir, engine->config);
  if (status.is_ok()) status = write_file_atomic(dir + "/metrics.csv", kept);
  FILE* metrics = nullptr;
  if (status.is_ok()) {
    metrics = std::fopen((dir + "/metrics.csv").c_str(), "ab");
    if (metrics == nullptr) status = Status::error("cannot append to '%s/metrics.csv'", dir.c_str());
  }
  if (control.progress) {
    std::fprintf(stderr, "maorl resume: %s at step %" PRId64 " (episode %" PRId64 ") -> %s\n", snapshot,
                 engine->run.global_step[0], engine->run.episode[0], dir.c_str());
  }
  if (status.is_ok()) status = drive(*engine, dir, metrics, started, wall_offset, nullptr, nullptr, control, outcome);
  if (metrics != nullptr) std::fclose(metrics);
  const double wall = wall_offset + std::chrono::duration<double>(Clock::now() - started).count();
  if (status.is_ok() && !outcome->stopped) status = write_summary(dir, *engine, wall);
  outcome->wall_seconds = wall;
  outcome->state_hash = engine_state_hash(*engine);
  delete engine;
  return status;
}

int cmd_resume(int argc, char** argv) {
  const char* snapshot = nullptr;
  std::string out;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--out") == 0 && i + 1 < argc) {
      out = argv[++i];
    } else if (argv[i][0] == '-') {
      return cli_errorf(kExitUsage, "'maorl resume' does not know the option '%s'", argv[i]);
    } else if (snapshot == nullptr) {
      snapshot = argv[i];
    } else {
      return cli_errorf(kExitUsage, "'maorl resume' takes one snapshot, got also '%s'", argv[i]);
    }
  }
  if (snapshot == nullptr) {
    return cli_errorf(kExitUsage, "usage: maorl resume SNAPSHOT [--out DIR]");
  }
  RunOutcome outcome;
  const Status status = resume_from_snapshot(snapshot, out, RunControl(), &outcome);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  std::printf("run_dir=%s\nstate_hash=0x%016" PRIx64 "\n", outcome.dir.c_str(), outcome.state_hash);
  return 0;
}

namespace {

// The run's snapshot files, by step (zero-padded step numbers sort by step).
Status list_snapshot_names(const std::string& dir, std::vector<std::string>* names) {
  DIR* listing = ::opendir((dir + "/snapshots").c_str());
  if (listing == nullptr) return Status::error("'%s' has no snapshots folder: is it a run folder?", dir.c_str());
  while (dirent* entry = ::readdir(listing)) {
    const std::string name = entry->d_name;
    if (name.size() > 5 && name.compare(name.size() - 5, 5, ".snap") == 0) names->push_back(name);
  }
  ::closedir(listing);
  std::sort(names->begin(), names->end());
  if (names->empty()) return Status::error("'%s/snapshots' holds no snapshots", dir.c_str());
  return Status::ok();
}

// The configuration the run started from, DIR/config.toml.
Status read_run_folder_config(const std::string& dir, RunConfig* config) {
  FILE* f = std::fopen((dir + "/config.toml").c_str(), "rb");
  if (f == nullptr) return Status::error("cannot read '%s/config.toml'", dir.c_str());
  std::string text;
  char chunk[4096];
  size_t n;
  while ((n = std::fread(chunk, 1, sizeof(chunk), f)) > 0) text.append(chunk, n);
  std::fclose(f);
  return parse_run_config_toml(text.data(), text.size(), (dir + "/config.toml").c_str(), config);
}

// The engine at the start of segment i: from the seed (i = 0) or restored
// from snapshot i - 1, which `from` names; it must have the target's
// configuration.
Status start_segment(const RunConfig& config, const std::string& dir, const std::vector<std::string>& names, size_t i,
                     const SnapshotReader& target_reader, Engine* engine, std::string* from) {
  *from = "seed";
  Status status;
  if (i == 0) {
    status = engine_init(config, true, engine);
  } else {
    *from = dir + "/snapshots/" + names[i - 1];
    RunConfig snapshot_config;
    status = snapshot_read_config(from->c_str(), &snapshot_config);
    if (status.is_ok()) status = engine_init(snapshot_config, false, engine);
    if (status.is_ok()) status = engine_restore_snapshot(*engine, from->c_str());
  }
  if (status.is_ok() && engine->config_hash != target_reader.config_hash()) {
    status = Status::error("snapshot '%s' belongs to a different configuration than '%s/config.toml'",
                           (dir + "/snapshots/" + names[i]).c_str(), dir.c_str());
  }
  return status;
}

// Steps the engine to the target snapshot's step and compares: the step
// reached, the step in the file name and the state hash. Returns whether
// all three agree; `line` says so.
bool replay_segment(Engine& engine, const std::vector<std::string>& names, size_t i, const SnapshotReader& target_reader,
                    char* line, size_t line_size) {
  while (!engine_finished(engine) && (uint64_t)engine.run.global_step[0] < target_reader.step()) {
    engine_step(engine, nullptr);
  }
  const uint64_t replayed = engine_state_hash(engine);
  // The file name records the step too; a snapshot under another step's
  // name is as wrong as one with the wrong hash.
  const uint64_t named_step = std::strtoull(names[i].c_str() + 5, nullptr, 10);
  const bool ok = (uint64_t)engine.run.global_step[0] == target_reader.step() && named_step == target_reader.step() &&
                  replayed == target_reader.state_hash();
  std::snprintf(line, line_size, "%s %s -> %s (step %" PRIu64 "): replayed 0x%016" PRIx64 ", recorded 0x%016" PRIx64,
                ok ? "ok" : "MISMATCH", i == 0 ? "seed" : names[i - 1].c_str(), names[i].c_str(), target_reader.step(),
                replayed, target_reader.state_hash());
  return ok;
}

}  // namespace

Status verify_run_folder(const std::string& dir, FILE* echo, std::vector<std::string>* lines, int* verified, int* mismatches_out) {
  *verified = 0;
  *mismatches_out = 0;
  std::vector<std::string> names;
  MAORL_TRY(list_snapshot_names(dir, &names));
  // Segment 0 replays from the seed (config.toml) to the first snapshot;
  // each later segment from one snapshot to the next.
  RunConfig config;
  MAORL_TRY(read_run_folder_config(dir, &config));
  char line[1024];
  int mismatches = 0;
  for (size_t i = 0; i < names.size(); ++i) {
    const std::string target = dir + "/snapshots/" + names[i];
    SnapshotReader target_reader;
    MAORL_TRY(target_reader.open(target.c_str()));
    Engine* engine = new (std::nothrow) Engine();
    if (engine == nullptr) return Status::error("out of memory");
    std::string from;
    const Status status = start_segment(config, dir, names, i, target_reader, engine, &from);
    if (!status.is_ok()) {
      delete engine;
      // A restore that fails its hash check is a mismatch of this segment.
      if (std::strstr(status.message(), "hash differs") != nullptr) {
        std::snprintf(line, sizeof(line), "MISMATCH %s: %s", from.c_str(), status.message());
        lines->push_back(line);
        if (echo != nullptr) std::fprintf(echo, "%s\n", line);
        ++mismatches;
        continue;
      }
      *mismatches_out = mismatches;
      return status;
    }
    const bool ok = replay_segment(*engine, names, i, target_reader, line, sizeof(line));
    lines->push_back(line);
    if (echo != nullptr) std::fprintf(echo, "%s\n", line);
    mismatches += ok ? 0 : 1;
    delete engine;
  }
  *verified = (int)names.size();
  *mismatches_out = mismatches;
  return Status::ok();
}

int cmd_verify(int argc, char** argv) {
  if (argc != 2 || argv[1][0] == '-') {
    return cli_errorf(kExitUsage, "usage: maorl verify RUN_DIR");
  }
  std::vector<std::string> lines;
  int verified = 0, mismatches = 0;
  const Status status = verify_run_folder(argv[1], stdout, &lines, &verified, &mismatches);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  std::printf("verified=%d mismatches=%d\n", verified, mismatches);
  return mismatches == 0 ? 0 : 1;
}

int cmd_config(int argc, char** argv) {
  RunCommandLine cl;
  const bool reference = argc > 1 && std::strcmp(argv[1], "--reference") == 0;
  Status status = parse_run_command_line(reference ? argc - 1 : argc, reference ? argv + 1 : argv, "config", &cl);
  if (!status.is_ok()) {
    return cli_error(kExitUsage, status);
  }
  if (reference) {
    print_config_reference(cl.config, stdout);
    return 0;
  }
  static char text[1 << 16];
  const int64_t n = write_run_config_toml(cl.config, text, sizeof(text));
  if (n < 0) return cli_error(kExitRuntime, Status::error("configuration text too large"));
  std::fwrite(text, 1, (size_t)n, stdout);
  return 0;
}

int cmd_plan(int argc, char** argv) {
  RunCommandLine cl;
  Status status = parse_run_command_line(argc, argv, "plan", &cl);
  if (!status.is_ok()) {
    return cli_error(kExitUsage, status);
  }
  status = ensure_named_dataset(cl.config);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  MemoryPlan plan;
  status = engine_plan(cl.config, &plan);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  std::printf("memory plan: env %s, agent %s\n", cl.config.run.env, cl.config.run.agent);
  std::printf("%-12s %14s\n", "component", "bytes");
  for (int i = 0; i < plan.count(); ++i) {
    std::printf("%-12s %14" PRId64 "\n", plan.entry(i).component, plan.entry(i).bytes);
  }
  std::printf("%-12s %14" PRId64 "\n", "total", plan.total_bytes());
  std::printf("total_bytes=%" PRId64 "\n", plan.total_bytes());
  int64_t model_rows = -1;
  status = engine_model_data_rows(cl.config, &model_rows);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  if (model_rows >= 0) {
    // What the model arena is sized for (docs/decisions.md D73).
    std::printf("model_one_step_rows=%" PRId64 " (%s)\n", model_rows,
                cl.config.dataset.path[0] != '\0' ? "the one-step transitions of dataset.path, before lava rows and duplicates are dropped"
                                                   : "the generated one-step dataset's bound");
  }
  MemoryLimit limit;
  status = memory_limit(&limit);
  if (!status.is_ok()) return cli_error(kExitRuntime, status);
  std::printf("memory_limit_bytes=%" PRId64 " (%s)\n", limit.bytes, limit.source);
  const Status budget = check_memory_budget(plan);
  std::printf("within_limit=%s\n", budget.is_ok() ? "yes" : "no: a run of this configuration is refused");
  return 0;
}

}  // namespace maorl
