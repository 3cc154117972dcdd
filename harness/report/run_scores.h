// The per-run scores of the rliable statistics (issue 13), read from the tail
// of a run's metrics.csv: one definition shared by `maorl sweep`'s tables and
// `maorl figures`' performance profiles and interval plots, so a figure's
// interval is the table's interval to the last bit.
#pragma once

#include <cstddef>
#include <string>

namespace maorl {

// The window of the per-run scores, as summary.json's *_last50 rates.
inline constexpr size_t kLastEvaluations = 50;

struct RunScores {
  // The mean of the greedy returns of the last kLastEvaluations rows (or of
  // all rows, when there are fewer), and their share that reached the goal.
  double last50_return = 0.0;
  double last50_success = 0.0;
  // The last row's greedy distance to the goal and epsilon-0.05 return.
  double final_greedy_distance = 0.0;
  double final_explore_return = 0.0;
};

// Reads the scores from the text of a metrics.csv (header line, then one
// row per episode; columns greedy_return, greedy_reason, greedy_distance,
// explore_return are required). On failure returns false and sets *problem
// to a sentence that starts with `name` (the file's path).
bool run_scores_from_metrics(std::string metrics, const std::string& name, RunScores* out, std::string* problem);

}  // namespace maorl
