// maorl align: gradient-based alignment (Eq. 4.2, Algorithm 4) of a dataset
// file's priorities to a rollout file, for use outside the step loop.
#include "harness/cli/cmd_align.h"
#include "harness/io/cli.h"

#include <algorithm>
#include <cerrno>
#include <climits>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <getopt.h>
#include <string>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

#include "align/aligner.h"
#include "core/determinism.h"
#include "env/dataset.h"

namespace maorl {
namespace {

bool parse_double(const char* text, double* out) {
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(text, &end);
  if (errno != 0 || end == text || *end != '\0') return false;
  *out = v;
  return true;
}

// Reads a transition file into 7-float rows. The rollout may hold
// off-lattice states (a learned model's rollouts); the dataset is a dataset
// file, whose states are grid poses.
Status load_rows(const char* path, bool require_grid_poses, Arena& arena, Dataset* d, float** rows) {
  int64_t count = 0;
  MAORL_TRY(count_dataset_csv_rows(path, &count));
  MAORL_TRY(arena.init(path, dataset_plan_bytes_for_rows(count) + align_up(count * 7 * 4, kArenaAlignment)));
  DatasetReadOptions options;
  options.require_grid_poses = require_grid_poses;
  MAORL_TRY(read_dataset_csv(path, arena, d, options));
  MAORL_TRY(arena.allocate(d->count * 7, rows));
  MAORL_ASSERT(arena.peak_is_budget());
  for (int64_t i = 0; i < d->count; ++i) {
    float* r = *rows + 7 * i;
    std::memcpy(r, d->state + 3 * i, 3 * sizeof(float));
    r[3] = (float)d->action[i];
    std::memcpy(r + 4, d->next_state + 3 * i, 3 * sizeof(float));
  }
  return Status::ok();
}

// A row side that is not all finite numbers: NaN and infinity would poison
// the kernel sums.
Status check_finite_rows(const char* side, const float* rows, int64_t count) {
  for (int64_t i = 0; i < 7 * count; ++i) {
    if (!std::isfinite(rows[i])) {
      return Status::error("%s row %lld, column %lld is not a finite number (NaN and infinity are refused)", side,
                           (long long)(i / 7), (long long)(i % 7));
    }
  }
  return Status::ok();
}

// The counts, the parameter ranges and the rows, in that order.
Status check_align_request(const AlignRowsRequest& request) {
  if (request.dataset_count <= 0 || request.rollout_count <= 0) {
    return Status::error("the dataset and the rollout must each hold at least one transition");
  }
  if (request.dataset_count > INT32_MAX || request.rollout_count > INT32_MAX) {
    return Status::error("align: at most %d rows per side", INT32_MAX);
  }
  if (!(request.lengthscale > 0.0) || !std::isfinite(request.lengthscale)) {
    return Status::error("lengthscale must be a positive number, got %g", request.lengthscale);
  }
  if (!(request.truncation >= 0.0 && request.truncation < 1.0)) {
    return Status::error("truncate must be a number in [0, 1), got %g", request.truncation);
  }
  if (request.iterations < 1 || request.iterations > 1000000) {
    return Status::error("iterations must be an integer in [1, 1000000], got %d", request.iterations);
  }
  // The bounds keep the priorities and p^T K p representable (a C of 1e-300
  // underflows the projection, one of 1e300 overflows the objective).
  if (request.capacity_sum != 0.0 && !(request.capacity_sum >= 1e-6 && request.capacity_sum <= 1e15)) {
    return Status::error("capacity_sum must be a number in [1e-06, 1e+15], got %g", request.capacity_sum);
  }
  MAORL_TRY(check_finite_rows("dataset", request.dataset_rows, request.dataset_count));
  return check_finite_rows("rollout", request.rollout_rows, request.rollout_count);
}

// The aligner's configuration for a checked request: sizes, kernel,
// optimiser, and the reward-boost bound from the largest weight.
Status align_config_for(const AlignRowsRequest& request, AlignConfig* cfg) {
  cfg->dataset_rows = request.dataset_count;
  cfg->ood_capacity = 0;
  cfg->ring_capacity = request.rollout_count;
  cfg->lengthscale = request.lengthscale;
  cfg->truncation = request.truncation;
  cfg->iterations = request.iterations;
  cfg->capacity_sum = request.capacity_sum;
  if (!(request.tolerance >= 0.0 && request.tolerance < 1.0)) {
    return Status::error("tolerance must be in [0, 1), got %g", request.tolerance);
  }
  cfg->tolerance = request.tolerance;
  if (std::strcmp(request.optimizer, "adam") == 0) {
    cfg->optimizer = AlignOptimizer::kAdam;
  } else if (std::strcmp(request.optimizer, "pgd") == 0) {
    cfg->optimizer = AlignOptimizer::kPgd;
  } else if (std::strcmp(request.optimizer, "solve") == 0) {
    // One aligner_step of solve runs up to `iterations` FISTA iterations.
    cfg->optimizer = AlignOptimizer::kSolve;
    cfg->solve_iterations_max = request.iterations;
  } else {
    return Status::error("optimizer must be adam, pgd or solve, got '%.32s'", request.optimizer);
  }
  if (request.rollout_weights != nullptr) {
    // The largest weight sets the range the exact accumulators must cover
    // (aligner_plan checks it); reward_boost is only that bound here.
    double largest = 1.0;
    for (int64_t i = 0; i < request.rollout_count; ++i) {
      const double w = request.rollout_weights[i];
      if (!(w > 0.0) || !std::isfinite(w)) {
        return Status::error("rollout weight %lld is %g; weights must be finite and > 0", (long long)i, w);
      }
      largest = std::max(largest, w);
    }
    cfg->reward_boost = largest;
  }
  return Status::ok();
}

}  // namespace

Status align_rows(const AlignRowsRequest& request, double* priorities, AlignRowsResult* result) {
  MAORL_TRY(check_align_request(request));
  AlignConfig cfg;
  MAORL_TRY(align_config_for(request, &cfg));
  pin_numeric_environment();
  AlignPlan plan;
  Aligner aligner;
  Arena align_arena;
  MAORL_TRY(aligner_plan(cfg, request.dataset_rows, &plan));
  MAORL_TRY(align_arena.init("align", plan.total_bytes));
  MAORL_TRY(aligner_init(cfg, plan, request.dataset_rows, align_arena, &aligner));
  MAORL_ASSERT(align_arena.peak_is_budget());
  // X: every rollout row with its weight p_pi (1 unless given).
  for (int64_t i = 0; i < request.rollout_count; ++i) {
    aligner_push_rollout(aligner, request.rollout_rows + 7 * i, request.rollout_weights != nullptr ? request.rollout_weights[i] : 1.0);
  }
  result->mmd_before = aligner_mmd(aligner, true);  // uniform priorities: C / M each
  const AlignStepStats stats = aligner_step(aligner);  // K iterations of PGD from uniform
  result->mmd_after = aligner_mmd(aligner, true);
  result->iterations_run = stats.iterations_run;
  result->nonzero_priorities = stats.support_size;
  result->capacity_sum = aligner_capacity_sum(aligner);
  std::memcpy(priorities, aligner.state.priorities, (size_t)request.dataset_count * sizeof(double));
  return Status::ok();
}

namespace {

struct AlignOptions {
  const char* optimizer = "pgd";  // the run's default (AlignConfig, D76)
  double tolerance = 0.0;
  const char* dataset_path = nullptr;
  const char* rollout_path = nullptr;
  const char* out_path = nullptr;
  // The kernel and the boost start at the run's defaults (AlignConfig, D72), so `maorl align` and
  // `maorl.align` in Python give the same priorities without flags. 100 iterations: a one-shot
  // alignment, where a run does 3 per step from a warm start.
  double lengthscale = AlignConfig{}.lengthscale, truncation = AlignConfig{}.truncation, capacity_sum = 0.0,
         boost = AlignConfig{}.reward_boost, iterations = 100;
};

// The command line; returns -1 to go on, otherwise the exit code (2 after a
// usage error, which it has printed).
int parse_align_options(int argc, char** argv, AlignOptions* o) {
  enum { kDataset = 1000, kRollout, kLengthscale, kTruncate, kIterations, kCapacity, kBoost, kOut, kOptimizer, kTolerance };
  static const option kOptions[] = {{"dataset", required_argument, nullptr, kDataset},
                                    {"rollout", required_argument, nullptr, kRollout},
                                    {"lengthscale", required_argument, nullptr, kLengthscale},
                                    {"truncate", required_argument, nullptr, kTruncate},
                                    {"iterations", required_argument, nullptr, kIterations},
                                    {"capacity-sum", required_argument, nullptr, kCapacity},
                                    {"reward-boost", required_argument, nullptr, kBoost},
                                    {"out", required_argument, nullptr, kOut},
                                    {"optimizer", required_argument, nullptr, kOptimizer},
                                    {"tolerance", required_argument, nullptr, kTolerance},
                                    {nullptr, 0, nullptr, 0}};
  opterr = 0;
  optind = 1;
  while (true) {
    const int c = getopt_long(argc, argv, "", kOptions, nullptr);
    if (c == -1) break;
    double value = 0;
    switch (c) {
      case kDataset: o->dataset_path = optarg; break;
      case kRollout: o->rollout_path = optarg; break;
      case kOut: o->out_path = optarg; break;
      case kLengthscale:
        if (!parse_double(optarg, &value) || !(value > 0)) return cli_errorf(kExitUsage, "--lengthscale expects a positive number, got '%s'", optarg);
        o->lengthscale = value;
        break;
      case kTruncate:
        if (!parse_double(optarg, &value) || value < 0 || value >= 1) return cli_errorf(kExitUsage, "--truncate expects a number in [0, 1), got '%s'", optarg);
        o->truncation = value;
        break;
      case kIterations:
        if (!parse_double(optarg, &value) || value < 1 || value > 1e6 || value != (double)(int64_t)value) {
          return cli_errorf(kExitUsage, "--iterations expects an integer in [1, 1000000], got '%s'", optarg);
        }
        o->iterations = value;
        break;
      case kCapacity:
        if (!parse_double(optarg, &value) || !(value > 0)) return cli_errorf(kExitUsage, "--capacity-sum expects a positive number, got '%s'", optarg);
        o->capacity_sum = value;
        break;
      case kOptimizer: o->optimizer = optarg; break;
      case kTolerance:
        if (!parse_double(optarg, &value) || value < 0 || value >= 1) return cli_errorf(kExitUsage, "--tolerance expects a number in [0, 1), got '%s'", optarg);
        o->tolerance = value;
        break;
      case kBoost:
        if (!parse_double(optarg, &value) || value < 0) return cli_errorf(kExitUsage, "--reward-boost expects a number >= 0, got '%s'", optarg);
        o->boost = value;
        break;
      default: return cli_errorf(kExitUsage, "'maorl align' does not know the option '%s'", argv[optind - 1]);
    }
  }
  if (optind < argc) return cli_errorf(kExitUsage, "'maorl align' takes no positional argument '%s'", argv[optind]);
  if (o->dataset_path == nullptr || o->rollout_path == nullptr || o->out_path == nullptr) {
    return cli_errorf(kExitUsage, "%s", "usage: maorl align --dataset FILE --rollout FILE [--lengthscale L] [--truncate T] "
                             "[--iterations K] [--capacity-sum C] [--reward-boost B] [--optimizer adam|pgd|solve] "
                             "[--tolerance T] --out PRIORITIES.csv");
  }
  return -1;
}

// What the command prints besides the alignment: the two files' row counts.
struct FileAlignment {
  int64_t dataset_rows = 0;
  int64_t rollout_rows = 0;
  AlignRowsResult rows;
};

// Loads both files and aligns: p_pi is weight 1 per rollout row, boosted
// when rewarding (§4.3.7).
Status align_files(const AlignOptions& o, std::vector<double>* priorities, FileAlignment* result) {
  Arena dataset_arena, rollout_arena;
  Dataset dataset, rollout;
  float* y = nullptr;
  float* x = nullptr;
  MAORL_TRY(load_rows(o.dataset_path, true, dataset_arena, &dataset, &y));
  MAORL_TRY(load_rows(o.rollout_path, false, rollout_arena, &rollout, &x));
  if (!(o.boost > 0.0)) return Status::error("align: reward_boost must be positive, got %g", o.boost);
  AlignConfig weight_cfg;
  weight_cfg.reward_boost = o.boost;
  std::vector<double> weights((size_t)rollout.count);
  for (size_t i = 0; i < weights.size(); ++i) weights[i] = aligner_rollout_weight(weight_cfg, (double)rollout.reward[i]);
  priorities->assign((size_t)dataset.count, 0.0);
  AlignRowsRequest request;
  request.dataset_rows = y;
  request.dataset_count = dataset.count;
  request.rollout_rows = x;
  request.rollout_count = rollout.count;
  request.rollout_weights = weights.data();
  request.lengthscale = o.lengthscale;
  request.truncation = o.truncation;
  request.iterations = (int32_t)o.iterations;
  request.capacity_sum = o.capacity_sum;
  request.optimizer = o.optimizer;
  request.tolerance = o.tolerance;
  result->dataset_rows = dataset.count;
  result->rollout_rows = rollout.count;
  return align_rows(request, priorities->data(), &result->rows);
}

// PRIORITIES.csv through a temporary file and a rename, so a failed write
// leaves nothing half-written under the asked name.
bool write_priorities(const char* out_path, const std::vector<double>& priorities) {
  std::string text = "priority\n";
  char line[64];
  for (double p : priorities) {
    std::snprintf(line, sizeof(line), "%.17g\n", p);
    text += line;
  }
  const std::string temp = std::string(out_path) + ".tmp";
  FILE* f = std::fopen(temp.c_str(), "wb");
  bool ok = f != nullptr && std::fwrite(text.data(), 1, text.size(), f) == text.size();
  if (f != nullptr) ok = (std::fflush(f) == 0) && ok && ::fsync(fileno(f)) == 0, std::fclose(f);
  if (!ok || std::rename(temp.c_str(), out_path) != 0) {
    ::unlink(temp.c_str());
    return false;
  }
  return true;
}

}  // namespace

int cmd_align(int argc, char** argv) {
  AlignOptions o;
  const int parsed = parse_align_options(argc, argv, &o);
  if (parsed >= 0) return parsed;
  struct stat info;
  if (::stat(o.out_path, &info) == 0) {
    return cli_errorf(kExitRuntime, "'%s' already exists; choose another --out", o.out_path);
  }
  std::vector<double> priorities;
  FileAlignment result;
  const Status status = align_files(o, &priorities, &result);
  if (!status.is_ok()) {
    return cli_error(kExitRuntime, status);
  }
  if (!write_priorities(o.out_path, priorities)) {
    return cli_errorf(kExitRuntime, "cannot write '%s': %s", o.out_path, std::strerror(errno));
  }
  std::printf("dataset_rows=%lld\nrollout_rows=%lld\niterations=%d\nnonzero_priorities=%lld\nmmd_before=%.10g\nmmd_after=%.10g\n",
              (long long)result.dataset_rows, (long long)result.rollout_rows, result.rows.iterations_run,
              (long long)result.rows.nonzero_priorities, result.rows.mmd_before, result.rows.mmd_after);
  return 0;
}

}  // namespace maorl
