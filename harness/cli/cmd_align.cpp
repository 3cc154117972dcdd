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
  MAORL_TRY(arena.init(path, dataset_plan_bytes_for_rows(count) + align_up(count * 7 * 4, kArenaAlignment) + 8 * kArenaAlignment));
  DatasetReadOptions options;
  options.require_grid_poses = require_grid_poses;
  MAORL_TRY(read_dataset_csv(path, arena, d, options));
  MAORL_TRY(arena.allocate(d->count * 7, rows));
  for (int64_t i = 0; i < d->count; ++i) {
    float* r = *rows + 7 * i;
    std::memcpy(r, d->state + 3 * i, 3 * sizeof(float));
    r[3] = (float)d->action[i];
    std::memcpy(r + 4, d->next_state + 3 * i, 3 * sizeof(float));
  }
  return Status::ok();
}

}  // namespace

Status align_rows(const AlignRowsRequest& request, double* priorities, AlignRowsResult* result) {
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
  for (int64_t i = 0; i < 7 * request.dataset_count; ++i) {
    if (!std::isfinite(request.dataset_rows[i])) {
      return Status::error("dataset row %lld, column %lld is not a finite number (NaN and infinity are refused)",
                           (long long)(i / 7), (long long)(i % 7));
    }
  }
  for (int64_t i = 0; i < 7 * request.rollout_count; ++i) {
    if (!std::isfinite(request.rollout_rows[i])) {
      return Status::error("rollout row %lld, column %lld is not a finite number (NaN and infinity are refused)",
                           (long long)(i / 7), (long long)(i % 7));
    }
  }
  AlignConfig cfg;
  cfg.dataset_rows = request.dataset_count;
  cfg.ood_capacity = 0;
  cfg.ring_capacity = request.rollout_count;
  cfg.lengthscale = request.lengthscale;
  cfg.truncation = request.truncation;
  cfg.iterations = request.iterations;
  cfg.capacity_sum = request.capacity_sum;
  if (!(request.tolerance >= 0.0 && request.tolerance < 1.0)) {
    return Status::error("tolerance must be in [0, 1), got %g", request.tolerance);
  }
  cfg.tolerance = request.tolerance;
  if (std::strcmp(request.optimizer, "adam") == 0) {
    cfg.optimizer = AlignOptimizer::kAdam;
  } else if (std::strcmp(request.optimizer, "pgd") == 0) {
    cfg.optimizer = AlignOptimizer::kPgd;
  } else if (std::strcmp(request.optimizer, "solve") == 0) {
    // One aligner_step of solve runs up to `iterations` FISTA iterations.
    cfg.optimizer = AlignOptimizer::kSolve;
    cfg.solve_iterations_max = request.iterations;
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
    cfg.reward_boost = largest;
  }
  pin_numeric_environment();
  AlignPlan plan;
  Aligner aligner;
  Arena align_arena;
  MAORL_TRY(aligner_plan(cfg, request.dataset_rows, &plan));
  MAORL_TRY(align_arena.init("align", plan.total_bytes + 8 * kArenaAlignment));
  MAORL_TRY(aligner_init(cfg, plan, request.dataset_rows, align_arena, &aligner));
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

int cmd_align(int argc, char** argv) {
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
  const char* optimizer = "adam";
  double tolerance = 0.0;
  const char* dataset_path = nullptr;
  const char* rollout_path = nullptr;
  const char* out_path = nullptr;
  double lengthscale = 1.0, truncation = 1e-3, capacity_sum = 0.0, boost = 1.0, iterations = 100;
  opterr = 0;
  optind = 1;
  while (true) {
    const int c = getopt_long(argc, argv, "", kOptions, nullptr);
    if (c == -1) break;
    double value = 0;
    switch (c) {
      case kDataset: dataset_path = optarg; break;
      case kRollout: rollout_path = optarg; break;
      case kOut: out_path = optarg; break;
      case kLengthscale:
        if (!parse_double(optarg, &value) || !(value > 0)) return cli_errorf(kExitUsage, "--lengthscale expects a positive number, got '%s'", optarg);
        lengthscale = value;
        break;
      case kTruncate:
        if (!parse_double(optarg, &value) || value < 0 || value >= 1) return cli_errorf(kExitUsage, "--truncate expects a number in [0, 1), got '%s'", optarg);
        truncation = value;
        break;
      case kIterations:
        if (!parse_double(optarg, &value) || value < 1 || value > 1e6 || value != (double)(int64_t)value) {
          return cli_errorf(kExitUsage, "--iterations expects an integer in [1, 1000000], got '%s'", optarg);
        }
        iterations = value;
        break;
      case kCapacity:
        if (!parse_double(optarg, &value) || !(value > 0)) return cli_errorf(kExitUsage, "--capacity-sum expects a positive number, got '%s'", optarg);
        capacity_sum = value;
        break;
      case kOptimizer: optimizer = optarg; break;
      case kTolerance:
        if (!parse_double(optarg, &value) || value < 0 || value >= 1) return cli_errorf(kExitUsage, "--tolerance expects a number in [0, 1), got '%s'", optarg);
        tolerance = value;
        break;
      case kBoost:
        if (!parse_double(optarg, &value) || value < 0) return cli_errorf(kExitUsage, "--reward-boost expects a number >= 0, got '%s'", optarg);
        boost = value;
        break;
      default: return cli_errorf(kExitUsage, "'maorl align' does not know the option '%s'", argv[optind - 1]);
    }
  }
  if (optind < argc) return cli_errorf(kExitUsage, "'maorl align' takes no positional argument '%s'", argv[optind]);
  if (dataset_path == nullptr || rollout_path == nullptr || out_path == nullptr) {
    return cli_errorf(kExitUsage, "%s", "usage: maorl align --dataset FILE --rollout FILE [--lengthscale L] [--truncate T] "
                             "[--iterations K] [--capacity-sum C] [--reward-boost B] [--optimizer adam|pgd|solve] "
                             "[--tolerance T] --out PRIORITIES.csv");
  }
  struct stat info;
  if (::stat(out_path, &info) == 0) {
    std::fprintf(stderr, "maorl: error: '%s' already exists; choose another --out\n", out_path);
    return 1;
  }
  Arena dataset_arena, rollout_arena;
  Dataset dataset, rollout;
  float* y = nullptr;
  float* x = nullptr;
  Status status = load_rows(dataset_path, true, dataset_arena, &dataset, &y);
  if (status.is_ok()) status = load_rows(rollout_path, false, rollout_arena, &rollout, &x);
  if (status.is_ok() && !(boost > 0.0)) status = Status::error("align: reward_boost must be positive, got %g", boost);
  // p_pi: weight 1 per rollout row, boosted when rewarding (§4.3.7).
  AlignConfig weight_cfg;
  weight_cfg.reward_boost = boost;
  std::vector<double> weights(status.is_ok() ? (size_t)rollout.count : 0);
  for (size_t i = 0; i < weights.size(); ++i) weights[i] = aligner_rollout_weight(weight_cfg, (double)rollout.reward[i]);
  std::vector<double> priorities(status.is_ok() ? (size_t)dataset.count : 0);
  AlignRowsRequest request;
  request.dataset_rows = y;
  request.dataset_count = dataset.count;
  request.rollout_rows = x;
  request.rollout_count = rollout.count;
  request.rollout_weights = weights.data();
  request.lengthscale = lengthscale;
  request.truncation = truncation;
  request.iterations = (int32_t)iterations;
  request.capacity_sum = capacity_sum;
  request.optimizer = optimizer;
  request.tolerance = tolerance;
  AlignRowsResult result;
  if (status.is_ok()) status = align_rows(request, priorities.data(), &result);
  if (!status.is_ok()) {
    std::fprintf(stderr, "maorl: error: %s\n", status.message());
    return 1;
  }
  const double mmd_before = result.mmd_before;
  const double mmd_after = result.mmd_after;

  std::string text = "priority\n";
  char line[64];
  for (int64_t i = 0; i < dataset.count; ++i) {
    std::snprintf(line, sizeof(line), "%.17g\n", priorities[(size_t)i]);
    text += line;
  }
  const std::string temp = std::string(out_path) + ".tmp";
  FILE* f = std::fopen(temp.c_str(), "wb");
  bool ok = f != nullptr && std::fwrite(text.data(), 1, text.size(), f) == text.size();
  if (f != nullptr) ok = (std::fflush(f) == 0) && ok && ::fsync(fileno(f)) == 0, std::fclose(f);
  if (!ok || std::rename(temp.c_str(), out_path) != 0) {
    ::unlink(temp.c_str());
    std::fprintf(stderr, "maorl: error: cannot write '%s': %s\n", out_path, std::strerror(errno));
    return 1;
  }
  std::printf("dataset_rows=%lld\nrollout_rows=%lld\niterations=%d\nnonzero_priorities=%lld\nmmd_before=%.10g\nmmd_after=%.10g\n",
              (long long)dataset.count, (long long)rollout.count, result.iterations_run, (long long)result.nonzero_priorities,
              mmd_before, mmd_after);
  return 0;
}

}  // namespace maorl
