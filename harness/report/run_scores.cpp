#include "harness/report/run_scores.h"

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "harness/io/files.h"

namespace maorl {
bool run_scores_from_metrics(std::string metrics, const std::string& name, RunScores* out, std::string* problem) {
  while (!metrics.empty() && metrics.back() == '\n') metrics.pop_back();
  const size_t header_end = metrics.find('\n');
  const size_t line_start = metrics.find_last_of('\n');
  if (header_end == std::string::npos || line_start == std::string::npos) {
    *problem = name + " has no episode rows";
    return false;
  }
  const std::vector<std::string> header = split_csv_line(metrics.substr(0, header_end));
  int greedy_distance_column = -1;
  int explore_return_column = -1;
  int greedy_return_column = -1;
  int greedy_reason_column = -1;
  for (int i = 0; i < (int)header.size(); ++i) {
    if (header[(size_t)i] == "greedy_distance") greedy_distance_column = i;
    if (header[(size_t)i] == "explore_return") explore_return_column = i;
    if (header[(size_t)i] == "greedy_return") greedy_return_column = i;
    if (header[(size_t)i] == "greedy_reason") greedy_reason_column = i;
  }
  if (greedy_distance_column < 0 || explore_return_column < 0 || greedy_return_column < 0 || greedy_reason_column < 0) {
    *problem = name + " does not have the columns greedy_return, greedy_reason, greedy_distance and explore_return";
    return false;
  }
  // The last kLastEvaluations rows, found from the end so a long run's file
  // is scanned only once.
  std::vector<std::vector<std::string>> rows;
  size_t end = metrics.size();
  while (rows.size() < kLastEvaluations && end > header_end + 1) {
    const size_t newline = metrics.find_last_of('\n', end - 1);
    const size_t begin = newline == std::string::npos || newline < header_end ? header_end + 1 : newline + 1;
    rows.push_back(split_csv_line(metrics.substr(begin, end - begin)));
    if (rows.back().size() != header.size()) {
      *problem = name + " has a row whose column count differs from its header";
      return false;
    }
    end = begin - 1;
  }
  if (rows.empty()) {  // unreachable after the checks above; says so to the compiler too
    *problem = name + " has no episode rows";
    return false;
  }
  const std::vector<std::string>& last = rows.front();
  out->final_greedy_distance = std::atof(last[(size_t)greedy_distance_column].c_str());
  out->final_explore_return = std::atof(last[(size_t)explore_return_column].c_str());
  // metrics.csv holds returns with 6 decimals; summing them as whole
  // millionths is exact, so the mean is the correctly rounded value of the
  // true mean and two runs with equal means tie exactly in P(X > Y), however
  // many episodes each averaged (a floating-point sum would let 30 and 50
  // evaluations of -8.82 differ in the last bit).
  int64_t micro_sum = 0;
  size_t goals = 0;
  for (const std::vector<std::string>& row : rows) {
    micro_sum += std::llround(std::atof(row[(size_t)greedy_return_column].c_str()) * 1e6);
    goals += row[(size_t)greedy_reason_column] == "goal" ? 1 : 0;
  }
  out->last50_return = (double)micro_sum / (double)rows.size() / 1e6;
  out->last50_success = (double)goals / (double)rows.size();
  return true;
}

}  // namespace maorl
