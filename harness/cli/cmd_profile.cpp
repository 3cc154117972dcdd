// maorl profile: the per-step cost of each phase of gradient alignment in a
// real gradalign run, with p50/p90/p99, against a dense Eigen
// implementation of the same step in the same process, how both scale when
// M and N are halved and doubled, and the warm-start effect (Figure 6.8).
// The phase clock lives here, in the harness: the aligner only calls a hook,
// so the engine state is the same with and without profiling.
#include "harness/cli/cmd_profile.h"
#include "harness/cli/dataset_suite.h"
#include "harness/io/cli.h"

#include <algorithm>
#include <chrono>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <sys/stat.h>
#include <vector>

#include "align/aligner.h"
#include "align/dense_reference.h"
#include "harness/agents/agents_maorl.h"
#include "harness/engine/engine.h"
#include "harness/io/files.h"
#include "harness/io/json_io.h"
#include "harness/io/progress.h"
#include "harness/engine/run_config.h"

namespace maorl {
namespace {

using Clock = std::chrono::steady_clock;

const char* const kPhaseNames[] = {"evict_row",  "new_kernel_row", "linear_term", "self_term",
                                   "gradient_adam", "projection",  "sampling_table", "sampling"};

struct TraceEvent {
  int32_t phase;
  double start_us;
  double duration_us;
};

struct PhaseRecorder {
  Clock::time_point origin;
  Clock::time_point open[(int)AlignPhase::kCount];
  double step_us[(int)AlignPhase::kCount] = {};
  bool step_ran[(int)AlignPhase::kCount] = {};
  std::vector<TraceEvent> events;
  bool tracing = false;
};

void record_phase(void* context, AlignPhase phase, bool begin) {
  PhaseRecorder& r = *static_cast<PhaseRecorder*>(context);
  const int p = (int)phase;
  const Clock::time_point now = Clock::now();
  if (begin) {
    r.open[p] = now;
    return;
  }
  const double us = std::chrono::duration<double, std::micro>(now - r.open[p]).count();
  r.step_us[p] += us;
  r.step_ran[p] = true;
  if (r.tracing && r.events.size() < r.events.capacity()) {
    r.events.push_back(TraceEvent{p, std::chrono::duration<double, std::micro>(r.open[p] - r.origin).count(), us});
  }
}

// The rollout MDP's step (the learned model's table read or SNGP query, the
// HALT check included), from the engine's RunPhaseHook.
struct RolloutRecorder {
  Clock::time_point open;
  double step_us = 0.0;
};

void record_rollout(void* context, RunPhase phase, bool begin) {
  if (phase != RunPhase::kRolloutStep) return;
  RolloutRecorder& r = *static_cast<RolloutRecorder*>(context);
  const Clock::time_point now = Clock::now();
  if (begin) {
    r.open = now;
  } else {
    r.step_us = std::chrono::duration<double, std::micro>(now - r.open).count();
  }
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const double index = q * (double)(v.size() - 1);
  const size_t lo = (size_t)std::floor(index);
  const size_t hi = std::min(v.size() - 1, lo + 1);
  return v[lo] + (index - (double)lo) * (v[hi] - v[lo]);
}

double median_us(const std::vector<double>& v) { return percentile(v, 0.5); }

// A standalone sparse aligner over `rows` (M x 7) with ring capacity n,
// its ring filled by cycling `rollout` rows; returns the median time of
// `steps` pushes + align steps in microseconds.
double time_sparse(const AlignConfig& base, const std::vector<float>& rows, int64_t n, const std::vector<float>& rollout,
                   int steps, double* arena_mb, int64_t* kyy_nnz = nullptr) {
  AlignConfig cfg = base;
  cfg.dataset_rows = (int64_t)rows.size() / 7;
  cfg.ring_capacity = n;
  AlignPlan plan;
  if (!aligner_plan(cfg, rows.data(), &plan).is_ok()) return std::nan("");
  Arena arena;
  if (!arena.init("profile", plan.total_bytes).is_ok()) return std::nan("");
  std::unique_ptr<Aligner> a(new Aligner());
  if (!aligner_init(cfg, plan, rows.data(), arena, a.get()).is_ok()) return std::nan("");
  MAORL_ASSERT(arena.peak_is_budget());
  *arena_mb = (double)plan.total_bytes / 1e6;
  if (kyy_nnz != nullptr) *kyy_nnz = plan.dataset_nnz;
  const int64_t rollout_rows = (int64_t)rollout.size() / 7;
  for (int64_t i = 0; i < n; ++i) aligner_push_rollout(*a, rollout.data() + 7 * (i % rollout_rows), 1.0);
  std::vector<double> times;
  for (int s = 0; s < steps; ++s) {
    const Clock::time_point t0 = Clock::now();
    aligner_push_rollout(*a, rollout.data() + 7 * ((n + s) % rollout_rows), 1.0);
    aligner_step(*a);
    times.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
  }
  return median_us(times);
}

double time_dense(const AlignConfig& base, const std::vector<float>& rows, int64_t n, const std::vector<float>& rollout,
                  int steps) {
  AlignConfig cfg = base;
  cfg.dataset_rows = (int64_t)rows.size() / 7;
  cfg.ring_capacity = n;
  std::unique_ptr<DenseAligner<float>> d(new DenseAligner<float>());
  d->init(cfg, rows.data());
  const int64_t rollout_rows = (int64_t)rollout.size() / 7;
  for (int64_t i = 0; i < n; ++i) d->push(rollout.data() + 7 * (i % rollout_rows), 1.0);
  std::vector<double> times;
  for (int s = 0; s < steps; ++s) {
    const Clock::time_point t0 = Clock::now();
    d->push(rollout.data() + 7 * ((n + s) % rollout_rows), 1.0);
    d->step();
    times.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
  }
  return median_us(times);
}

// M halved: every other row. M doubled, two ways. "2M": each dataset row
// again with its next state moved by half a cell, so every row also has its
// copy and its neighbours' copies within the kernel's reach: twice the rows
// and more entries per row (the data denser; v0: 3.4x the entries of K_YY).
// "2M_apart": the copies moved in x and x' by `apart_shift`, beyond the
// kernel's cutoff from every original row: twice the rows at the same
// density, so K_YY is two copies of the same block (docs/performance.md,
// "Scaling").
// Appends a copy of one row with x and x' moved by `shift` (a "2M_apart" copy).
void push_apart_copy(const float* row, float shift, std::vector<float>* out) {
  for (int d = 0; d < 7; ++d) out->push_back(row[d] + (d == 0 || d == 4 ? shift : 0.0f));
}

std::vector<float> scale_rows(const std::vector<float>& rows, double factor, float apart_shift = 0.0f) {
  std::vector<float> out;
  const size_t m = rows.size() / 7;
  if (factor < 1.0) {
    for (size_t i = 0; i < m; i += 2) out.insert(out.end(), rows.begin() + (long)(7 * i), rows.begin() + (long)(7 * i + 7));
  } else {
    out = rows;
    for (size_t i = 0; i < m; ++i) {
      if (apart_shift > 0.0f) {
        push_apart_copy(rows.data() + 7 * i, apart_shift, &out);
      } else {
        for (int d = 0; d < 7; ++d) out.push_back(rows[7 * i + d] + (d >= 4 ? 0.5f : 0.0f));
      }
    }
  }
  return out;
}

// The shift of the "2M_apart" copies: the extent of x and x' over the
// dataset and rollout rows plus twice the cutoff radius and one cell, so no
// copy is within the cutoff of an original row and the grid over (x, y)
// (at most 64 cells a side) keeps cells about as narrow as the cutoff for
// the GridWorld layouts. 0 (no such case) without truncation.
float apart_shift(const AlignConfig& base, const std::vector<float>& rows, const std::vector<float>& rollout) {
  const double radius = RbfKernel::make(base.lengthscale, base.truncation).cutoff_radius();
  if (!std::isfinite(radius)) return 0.0f;
  float lo = std::numeric_limits<float>::infinity(), hi = -lo;
  for (const std::vector<float>* v : {&rows, &rollout}) {
    for (size_t i = 0; i < v->size() / 7; ++i) {
      for (int d : {0, 4}) {
        lo = std::min(lo, (*v)[7 * i + d]);
        hi = std::max(hi, (*v)[7 * i + d]);
      }
    }
  }
  return (float)std::ceil((double)(hi - lo) + 2.0 * radius + 1.0);
}

// The rollout rows for "2M_apart": each row, then its copy shifted as the
// dataset's copies are, so both copies of the data receive rollout mass.
std::vector<float> apart_rollout(const std::vector<float>& rollout, float shift) {
  std::vector<float> out;
  for (size_t i = 0; i < rollout.size() / 7; ++i) {
    out.insert(out.end(), rollout.begin() + (long)(7 * i), rollout.begin() + (long)(7 * i + 7));
    push_apart_copy(rollout.data() + 7 * i, shift, &out);
  }
  return out;
}

// Figure 6.8: the time (and PGD iterations) of successive priority
// optimisations, each run to a tolerance, when starting from the previous
// optimum (warm, §4.3.5) versus from uniform priorities with fresh Adam
// moments (cold). Same rows, same arriving rollout rows, same process.
Status warm_start_table(const AlignConfig& base, const std::vector<float>& rows, const std::vector<float>& rollout,
                        int optimisations, const std::string& path, double* warm_median, double* cold_median,
                        double* warm_iterations, double* cold_iterations) {
  AlignConfig cfg = base;
  cfg.dataset_rows = (int64_t)rows.size() / 7;
  cfg.iterations = 2000;
  cfg.tolerance = 1e-3;
  const int64_t rollout_rows = (int64_t)rollout.size() / 7;
  cfg.ring_capacity = std::max<int64_t>(1, std::min<int64_t>(cfg.ring_capacity, rollout_rows));
  AlignPlan plan;
  MAORL_TRY(aligner_plan(cfg, rows.data(), &plan));
  Arena warm_arena, cold_arena;
  MAORL_TRY(warm_arena.init("warm", plan.total_bytes));
  MAORL_TRY(cold_arena.init("cold", plan.total_bytes));
  std::unique_ptr<Aligner> warm(new Aligner()), cold(new Aligner());
  MAORL_TRY(aligner_init(cfg, plan, rows.data(), warm_arena, warm.get()));
  MAORL_TRY(aligner_init(cfg, plan, rows.data(), cold_arena, cold.get()));
  MAORL_ASSERT(warm_arena.peak_is_budget() && cold_arena.peak_is_budget());
  const int64_t prefill = std::max<int64_t>(1, rollout_rows - optimisations);
  for (int64_t i = 0; i < prefill; ++i) {
    aligner_push_rollout(*warm, rollout.data() + 7 * i, 1.0);
    aligner_push_rollout(*cold, rollout.data() + 7 * i, 1.0);
  }
  std::string text = "optimisation,warm_us,cold_us,warm_iterations,cold_iterations\n";
  std::vector<double> warm_us, cold_us, warm_it, cold_it;
  const int64_t m = aligner_active_rows(*cold);
  for (int k = 0; k < optimisations; ++k) {
    const float* row = rollout.data() + 7 * ((prefill + k) % rollout_rows);
    aligner_push_rollout(*warm, row, 1.0);
    aligner_push_rollout(*cold, row, 1.0);
    AlignState& c = cold->state;
    const double uniform = aligner_capacity_sum(*cold) / (double)m;
    for (int64_t i = 0; i < m; ++i) {
      c.priorities[i] = uniform;
      c.adam_first_moment[i] = 0.0;
      c.adam_second_moment[i] = 0.0;
      c.support_rows[i] = (int32_t)i;
    }
    c.support_size[0] = m;
    c.adam_step[0] = 0;
    c.adam_beta_powers[0] = 1.0;
    c.adam_beta_powers[1] = 1.0;
    Clock::time_point t0 = Clock::now();
    const AlignStepStats ws = aligner_step(*warm);
    const double w_us = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
    t0 = Clock::now();
    const AlignStepStats cs = aligner_step(*cold);
    const double c_us = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
    char line[128];
    std::snprintf(line, sizeof(line), "%d,%.1f,%.1f,%d,%d\n", k + 1, w_us, c_us, ws.iterations_run, cs.iterations_run);
    text += line;
    if (k > 0) {  // the first optimisation starts cold in both
      warm_us.push_back(w_us);
      cold_us.push_back(c_us);
      warm_it.push_back(ws.iterations_run);
      cold_it.push_back(cs.iterations_run);
    }
  }
  *warm_median = median_us(warm_us);
  *cold_median = median_us(cold_us);
  *warm_iterations = median_us(warm_it);
  *cold_iterations = median_us(cold_it);
  FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return Status::error("cannot write '%s'", path.c_str());
  std::fwrite(text.data(), 1, text.size(), f);
  std::fclose(f);
  return Status::ok();
}

// The command line: gradalign unless --agent says otherwise, and no episode
// limit (the profile stops after --steps). Returns -1 to go on, otherwise
// the exit code (2 after a usage error, which it has printed).
int parse_profile_options(int argc, char** argv, RunCommandLine* cl) {
  bool has_agent = false;
  for (int i = 1; i < argc; ++i) has_agent = has_agent || std::strcmp(argv[i], "--agent") == 0;
  const Status status = parse_run_command_line(argc, argv, "profile", cl);
  if (!status.is_ok()) {
    return cli_error(kExitUsage, status);
  }
  if (!has_agent) std::snprintf(cl->config.run.agent, sizeof(cl->config.run.agent), "gradalign");
  const Status dataset = ensure_named_dataset(cl->config);
  if (!dataset.is_ok()) return cli_error(kExitRuntime, dataset);
  if (std::strcmp(cl->config.run.agent, "gradalign") != 0) {
    return cli_errorf(kExitUsage, "'maorl profile' measures gradient alignment: use --agent gradalign");
  }
  cl->config.run.episodes = 1000000;  // the profile stops after --steps, never at the episode limit
  return -1;
}

// The per-step samples of the profiled run, in microseconds.
struct ProfileSamples {
  std::vector<std::vector<double>> phase = std::vector<std::vector<double>>((int)AlignPhase::kCount);
  std::vector<double> whole;  // the align step: its phases summed, on steps that optimised
  std::vector<double> engine_step;
  std::vector<double> rollout;
};

void report_profile_progress(ProgressReporter& reporter, int64_t t, int64_t steps, double elapsed) {
  char text[160];
  std::snprintf(text, sizeof(text), "maorl profile: step %" PRId64 "/%" PRId64 "  elapsed %s  %s", t, steps,
                format_duration(elapsed).c_str(), eta_text(elapsed, (double)t, (double)(steps - t)).c_str());
  reporter.status(text);
}

// `steps` engine steps with the phase hooks recording, one sample per phase
// that ran in each step.
void run_profiled_steps(Engine& engine, PhaseRecorder& recorder, const RolloutRecorder& rollout_recorder, int64_t steps,
                        ProfileSamples* samples) {
  // Progress between steps, outside every timed region (the clock reads
  // below are the driver's own).
  ProgressReporter reporter(stderr, ProgressReporter::stream_is_terminal(stderr));
  const double progress_every = reporter.terminal() ? 0.5 : 2.0;
  const Clock::time_point progress_started = Clock::now();
  Clock::time_point last_progress = progress_started;
  for (int64_t t = 0; t < steps; ++t) {
    const Clock::time_point now = Clock::now();
    if (t > 0 && std::chrono::duration<double>(now - last_progress).count() >= progress_every) {
      report_profile_progress(reporter, t, steps, std::chrono::duration<double>(now - progress_started).count());
      last_progress = now;
    }
    std::memset(recorder.step_us, 0, sizeof(recorder.step_us));
    std::memset(recorder.step_ran, 0, sizeof(recorder.step_ran));
    const Clock::time_point t0 = Clock::now();
    engine_step(engine, nullptr);
    samples->engine_step.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
    samples->rollout.push_back(rollout_recorder.step_us);
    double total = 0.0;
    bool aligned = false;
    for (int p = 0; p < (int)AlignPhase::kCount; ++p) {
      if (!recorder.step_ran[p]) continue;
      samples->phase[p].push_back(recorder.step_us[p]);
      total += recorder.step_us[p];
      aligned = aligned || p == (int)AlignPhase::kGradientAdam;
    }
    if (aligned) samples->whole.push_back(total);
  }
  report_profile_progress(reporter, steps, steps, std::chrono::duration<double>(Clock::now() - progress_started).count());
  reporter.finish();
}

void print_percentile_row(const char* name, const std::vector<double>& v) {
  std::printf("%-15s %7zu %10.2f %10.2f %10.2f\n", name, v.size(), percentile(v, 0.5), percentile(v, 0.9), percentile(v, 0.99));
}

void print_phase_table(const ProfileSamples& samples, const Aligner& aligner) {
  std::printf("phase             steps     p50_us     p90_us     p99_us\n");
  for (int p = 0; p < (int)AlignPhase::kCount; ++p) print_percentile_row(kPhaseNames[p], samples.phase[p]);
  print_percentile_row("align_step", samples.whole);
  print_percentile_row("rollout_model", samples.rollout);
  print_percentile_row("engine_step", samples.engine_step);
  std::printf("support_size=%" PRId64 " ring_size=%" PRId64 " ood_rows=%" PRId64 "\n", aligner.state.support_size[0],
              aligner.state.ring_size[0], aligner.state.ood_count[0]);
}

// The ring's rollout rows, oldest first (one dataset row when the ring is
// empty, so the standalone aligners have something to push).
std::vector<float> ring_contents(const Aligner& aligner, const std::vector<float>& rows) {
  std::vector<float> rollout;
  for (int64_t i = 0; i < aligner.state.ring_size[0]; ++i) {
    const int64_t slot = (aligner.state.ring_head[0] + i) % aligner.plan.sizes.ring_capacity;
    rollout.insert(rollout.end(), aligner.state.ring_rows + 7 * slot, aligner.state.ring_rows + 7 * slot + 7);
  }
  if (rollout.empty()) rollout.assign(rows.begin(), rows.begin() + 7);
  return rollout;
}

// The dense baseline on the same M and N, fed the same ring contents.
void print_dense_comparison(const AlignConfig& base, const std::vector<float>& rows, const std::vector<float>& rollout,
                            const ProfileSamples& samples) {
  const int64_t n = base.ring_capacity;
  double arena_mb = 0.0;
  const double sparse_us = time_sparse(base, rows, n, rollout, 30, &arena_mb);
  const double dense_us = time_dense(base, rows, n, rollout, 5);
  const double align_p50 = percentile(samples.whole, 0.5);
  std::printf("align_step_us_p50=%.2f\n", align_p50);
  std::printf("dense_align_step_us_p50=%.2f\n", dense_us);
  std::printf("standalone_sparse_step_us_p50=%.2f\n", sparse_us);
  std::printf("speedup_vs_dense=%.1f\n", dense_us / align_p50);
}

// Scaling: M and N halved and doubled (dense only where it fits in memory:
// its K_YY alone is 4 M^2 bytes).
void print_scaling(const AlignConfig& base, const std::vector<float>& rows, const std::vector<float>& rollout) {
  const int64_t n = base.ring_capacity;
  std::printf("\nscaling (push + align step, median us; standalone aligners, same process)\n");
  std::printf("%-10s %10s %10s %12s %12s %10s %12s\n", "case", "M", "N", "sparse_us", "dense_us", "arena_MB",
              "K_YY_nnz");
  struct Case {
    const char* name;
    double m_factor;
    double n_factor;
    bool apart;
  };
  const Case cases[] = {{"base", 1, 1, false},     {"M/2", 0.5, 1, false}, {"2M", 2, 1, false},
                        {"2M_apart", 2, 1, true}, {"N/2", 1, 0.5, false}, {"2N", 1, 2, false}};
  const float shift = apart_shift(base, rows, rollout);
  const std::vector<float> apart = apart_rollout(rollout, shift);
  for (const Case& c : cases) {
    if (c.apart && shift == 0.0f) continue;
    const std::vector<float> scaled = c.m_factor == 1.0 ? rows : scale_rows(rows, c.m_factor, c.apart ? shift : 0.0f);
    const int64_t m = (int64_t)scaled.size() / 7;
    const int64_t n_case = (int64_t)((double)n * c.n_factor);
    double mb = 0.0;
    int64_t nnz = 0;
    const std::vector<float>& case_rollout = c.apart ? apart : rollout;
    const double s_us = time_sparse(base, scaled, n_case, case_rollout, 20, &mb, &nnz);
    const bool dense_fits = (double)m * (double)m * 4.0 + (double)n_case * (double)m * 4.0 < 2.5e9;
    const double d_us = dense_fits ? time_dense(base, scaled, n_case, case_rollout, 3) : std::nan("");
    std::printf("%-10s %10" PRId64 " %10" PRId64 " %12.1f %12.1f %10.1f %12" PRId64 "\n", c.name, m, n_case, s_us, d_us,
                mb, nnz);
  }
}

// Figure 6.8's table into OUT/warm_start.csv, and its medians printed.
Status write_warm_start(const char* out_dir, const AlignConfig& base, const std::vector<float>& rows,
                        const std::vector<float>& rollout) {
  double warm = 0, cold = 0, warm_it = 0, cold_it = 0;
  ::mkdir(out_dir, 0755);
  const std::string path = std::string(out_dir) + "/warm_start.csv";
  MAORL_TRY(warm_start_table(base, rows, rollout, 40, path, &warm, &cold, &warm_it, &cold_it));
  std::printf("\nwarm start (Figure 6.8, 40 optimisations to relative change 1e-3, medians after the first)\n");
  std::printf("warm_start_us_p50=%.1f warm_start_iterations_p50=%.0f\n", warm, warm_it);
  std::printf("uniform_start_us_p50=%.1f uniform_start_iterations_p50=%.0f\n", cold, cold_it);
  std::printf("warm_start_table=%s\n", path.c_str());
  return Status::ok();
}

// The recorded phases in Chrome Trace Event format: open in Perfetto or
// chrome://tracing.
Status write_trace(const char* trace_path, const PhaseRecorder& recorder) {
  Json trace = Json::object();
  Json& events = trace["traceEvents"];
  events = Json::array();
  for (const TraceEvent& ev : recorder.events) {
    Json event = Json::object();
    event["name"] = std::string(kPhaseNames[ev.phase]);
    event["cat"] = "align";
    event["ph"] = "X";
    event["ts"] = json_fixed(ev.start_us, 3);
    event["dur"] = json_fixed(ev.duration_us, 3);
    event["pid"] = 1;
    event["tid"] = 1;
    events.push_back(std::move(event));
  }
  trace["displayTimeUnit"] = "ns";
  const std::string text = json_line(trace) + "\n";
  MAORL_TRY(write_file_atomic(trace_path, text));
  std::printf("trace=%s events=%zu\n", trace_path, recorder.events.size());
  return Status::ok();
}

}  // namespace

int cmd_profile(int argc, char** argv) {
  RunCommandLine cl;
  const int parsed = parse_profile_options(argc, argv, &cl);
  if (parsed >= 0) return parsed;
  std::unique_ptr<Engine> engine(new Engine());
  RolloutRecorder rollout_recorder;
  RunPhaseHook rollout_hook;
  rollout_hook.mark = record_rollout;
  rollout_hook.context = &rollout_recorder;
  engine->phase_hook = &rollout_hook;
  Status status = engine_init(cl.config, true, engine.get());
  if (!status.is_ok()) {
    return cli_error(kExitRuntime, status);
  }
  Aligner* aligner = maorl_aligner(*engine);
  MAORL_ASSERT(aligner != nullptr);
  PhaseRecorder recorder;
  recorder.origin = Clock::now();
  recorder.tracing = cl.trace_path[0] != '\0';
  if (recorder.tracing) recorder.events.reserve((size_t)cl.profile_steps * 16);
  AlignPhaseHook hook;
  hook.mark = record_phase;
  hook.context = &recorder;
  aligner->phase_hook = &hook;

  const int64_t steps = cl.profile_steps;
  std::fprintf(stderr, "maorl profile: %s, %" PRId64 " steps of gradalign (M = %" PRId64 " dataset rows, N = %" PRId64 ")\n",
               cl.config.run.env, steps, engine->dataset.count, cl.config.align.ring_capacity);
  ProfileSamples samples;
  run_profiled_steps(*engine, recorder, rollout_recorder, steps, &samples);
  aligner->phase_hook = nullptr;
  engine->phase_hook = nullptr;

  print_phase_table(samples, *aligner);
  const AlignConfig base = aligner->config;
  const std::vector<float> rows(aligner->dataset_rows, aligner->dataset_rows + aligner->dataset_count * 7);
  const std::vector<float> rollout = ring_contents(*aligner, rows);
  print_dense_comparison(base, rows, rollout, samples);
  print_scaling(base, rows, rollout);
  if (cl.out_dir[0] != '\0') {
    status = write_warm_start(cl.out_dir, base, rows, rollout);
    if (!status.is_ok()) {
      return cli_error(kExitRuntime, status);
    }
  }
  if (recorder.tracing) {
    status = write_trace(cl.trace_path, recorder);
    if (!status.is_ok()) {
      return cli_error(kExitRuntime, status);
    }
  }
  return 0;
}

}  // namespace maorl
