// Prints harness/report/stats.h results for the numpy cross-check
// (tests/test_harness_stats.py), which cannot link the C++ code. Numbers are
// printed with 17 significant digits so they read back as the same doubles.
//
//   stats_probe stream-seed [STREAM]            the bootstrap stream's (or STREAM's) seed (hex)
//   stats_probe iqm X...                        IQM of the values
//   stats_probe quantile Q X...                 numpy-linear quantile of the (ascending) values
//   stats_probe improve X,... Y,...             P(X > Y)
//   stats_probe indices N COUNT                 COUNT resamples of N indices from the bootstrap stream
//   stats_probe boot-iqm R X...                 R resampled IQMs, then "interval LOW HIGH"
//   stats_probe boot-improve R X,... Y,...      R resampled P(X > Y), then "interval LOW HIGH"
//   stats_probe profile R X...                  the performance profile from the bootstrap stream:
//                                               one "TAU FRACTION LOW HIGH" line per step
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "core/rng.h"
#include "harness/report/stats.h"

namespace {

std::vector<double> numbers(int argc, char** argv, int first) {
  std::vector<double> out;
  for (int i = first; i < argc; ++i) out.push_back(std::strtod(argv[i], nullptr));
  return out;
}

std::vector<double> comma_list(const char* text) {
  std::vector<double> out;
  std::string item;
  for (const char* c = text;; ++c) {
    if (*c == ',' || *c == '\0') {
      if (!item.empty()) out.push_back(std::strtod(item.c_str(), nullptr));
      item.clear();
      if (*c == '\0') break;
    } else {
      item.push_back(*c);
    }
  }
  return out;
}

void print_estimates(const std::vector<double>& estimates) {
  for (double e : estimates) std::printf("%.17g\n", e);
  const maorl::stats::Interval interval = maorl::stats::percentile_interval(estimates);
  std::printf("interval %.17g %.17g\n", interval.low, interval.high);
}

}  // namespace

int main(int argc, char** argv) {
  namespace stats = maorl::stats;
  if (argc < 2) return 2;
  const std::string command = argv[1];
  if (command == "stream-seed") {
    std::printf("0x%016" PRIx64 "\n", maorl::stream_seed(stats::kBootstrapSeed, argc >= 3 ? argv[2] : stats::kBootstrapStream));
  } else if (command == "iqm") {
    std::printf("%.17g\n", stats::iqm(numbers(argc, argv, 2)));
  } else if (command == "quantile" && argc >= 4) {
    std::printf("%.17g\n", stats::quantile_linear(numbers(argc, argv, 3), std::strtod(argv[2], nullptr)));
  } else if (command == "improve" && argc == 4) {
    std::printf("%.17g\n", stats::probability_of_improvement(comma_list(argv[2]), comma_list(argv[3])));
  } else if (command == "indices" && argc == 4) {
    maorl::Rng rng = maorl::Rng::from_stream(stats::kBootstrapSeed, stats::kBootstrapStream);
    std::vector<size_t> indices;
    for (long r = 0; r < std::atol(argv[3]); ++r) {
      stats::resample_indices(&rng, (size_t)std::atol(argv[2]), &indices);
      for (size_t i = 0; i < indices.size(); ++i) std::printf("%zu%c", indices[i], i + 1 == indices.size() ? '\n' : ' ');
    }
  } else if (command == "boot-iqm" && argc >= 3) {
    print_estimates(stats::bootstrap_iqm_estimates(numbers(argc, argv, 3), std::atoi(argv[2]), stats::kBootstrapSeed,
                                                   stats::kBootstrapStream));
  } else if (command == "boot-improve" && argc == 5) {
    print_estimates(stats::bootstrap_improvement_estimates(comma_list(argv[3]), comma_list(argv[4]), std::atoi(argv[2]),
                                                           stats::kBootstrapSeed, stats::kBootstrapStream));
  } else if (command == "profile" && argc >= 3) {
    const stats::ScoreProfile p =
        stats::performance_profile(numbers(argc, argv, 3), std::atoi(argv[2]), stats::kBootstrapSeed, stats::kBootstrapStream);
    for (size_t k = 0; k < p.tau.size(); ++k) std::printf("%.17g %.17g %.17g %.17g\n", p.tau[k], p.fraction[k], p.low[k], p.high[k]);
  } else if (command == "constants") {
    std::printf("seed %" PRIu64 "\nstream %s\nresamples %d\n", stats::kBootstrapSeed, stats::kBootstrapStream,
                stats::kBootstrapResamples);
  } else {
    std::fprintf(stderr, "stats_probe: unknown command '%s'\n", argv[1]);
    return 2;
  }
  return 0;
}
