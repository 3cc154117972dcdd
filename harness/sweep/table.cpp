// Aggregation: the report's §6.1.3 table with its spread over seeds, and the
// rliable statistics (harness/report/stats.h) of the per-run last-50 scores,
// as table.csv, table.md and improvement.csv of every (sub-)sweep.
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <limits>
#include <string>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

#include "harness/report/stats.h"
#include "harness/sweep/sweep_internal.h"

namespace maorl {
namespace sweep {

// Table and script files are rewritten whole on every sweep; temp + rename
// keeps a reader (or a crash) from ever seeing half a table.
Status write_text_file(const std::string& path, const std::string& text, mode_t mode) {
  const std::string temp = path + ".tmp";
  const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, mode);
  if (fd < 0) return Status::error("cannot write '%s': %s", temp.c_str(), std::strerror(errno));
  size_t written = 0;
  while (written < text.size()) {
    const ssize_t n = ::write(fd, text.data() + written, text.size() - written);
    if (n <= 0) break;
    written += (size_t)n;
  }
  const bool ok = written == text.size() && ::fsync(fd) == 0;
  ::close(fd);
  if (!ok || ::rename(temp.c_str(), path.c_str()) != 0) {
    ::unlink(temp.c_str());
    return Status::error("cannot write '%s' (disk full?)", path.c_str());
  }
  return Status::ok();
}

namespace {

// A statistic that is undefined (no seeds, or a spread of one seed).
constexpr double kUndefined = std::numeric_limits<double>::quiet_NaN();
// The report's §6.1.3 final greedy returns (mean over 7 seeds); docs/decisions.md D42.
struct ReportNumber {
  const char* env;
  const char* agent;
  double final_return_mean;
};
constexpr ReportNumber kReportNumbers[] = {
    {"v0", "offline", -2.949}, {"v0", "gradalign", -0.428}, {"v0", "online", -0.174},
    {"v1", "offline", 0.0},    {"v1", "gradalign", 0.42},   {"v1", "online", 0.39},
};

struct CellStatistics {
  size_t seeds = 0;
  size_t seeds_expected = 0;
  double final_return_mean = kUndefined;
  double final_return_std = kUndefined;  // sample standard deviation (n - 1)
  double success_rate = kUndefined;
  double explore_success_rate = kUndefined;
  double train_success_rate = kUndefined;
  size_t first_success_seeds = 0;
  double episodes_to_first_success_mean = kUndefined;
  double wall_seconds_mean = kUndefined;
  double final_explore_return_mean = kUndefined;
  double final_greedy_distance_mean = kUndefined;
  // The per-run scores of the runs present, in seed order, and their IQM
  // with its bootstrap interval.
  std::vector<double> last50_return;
  std::vector<double> last50_success;
  double iqm_last50_return = kUndefined;
  stats::Interval iqm_last50_return_ci{kUndefined, kUndefined};
  double iqm_last50_success = kUndefined;
  stats::Interval iqm_last50_success_ci{kUndefined, kUndefined};
};

// One row of a table: a cell of the grid, and the dataset and variant it
// belongs to (empty in a sweep without --datasets, --variants).
struct TableCell {
  std::string dataset;
  std::string variant;
  std::string env;  // the env label
  std::string agent;
  CellStatistics stats;
};

double mean_of(const std::vector<double>& values) {
  if (values.empty()) return kUndefined;
  double sum = 0.0;
  for (double v : values) sum += v;
  return sum / (double)values.size();
}

double sample_std_of(const std::vector<double>& values) {
  if (values.size() < 2) return kUndefined;
  const double mean = mean_of(values);
  double squares = 0.0;
  for (double v : values) squares += (v - mean) * (v - mean);
  return std::sqrt(squares / (double)(values.size() - 1));
}

CellStatistics cell_statistics(const std::vector<RunResult>& results) {
  CellStatistics cell;
  std::vector<double> final_return, success, explore, train, first_success, wall, explore_return, distance;
  for (const RunResult& r : results) {
    ++cell.seeds_expected;
    if (!r.present) continue;
    ++cell.seeds;
    final_return.push_back(r.final_greedy_return);
    success.push_back(r.greedy_success_rate);
    explore.push_back(r.explore_success_rate);
    train.push_back(r.train_success_rate);
    wall.push_back(r.wall_seconds);
    explore_return.push_back(r.final_explore_return);
    distance.push_back(r.final_greedy_distance);
    if (r.first_success_episode >= 1) first_success.push_back((double)r.first_success_episode);
    cell.last50_return.push_back(r.last50_return);
    cell.last50_success.push_back(r.last50_success);
  }
  cell.final_return_mean = mean_of(final_return);
  cell.final_return_std = sample_std_of(final_return);
  cell.success_rate = mean_of(success);
  cell.explore_success_rate = mean_of(explore);
  cell.train_success_rate = mean_of(train);
  cell.first_success_seeds = first_success.size();
  cell.episodes_to_first_success_mean = mean_of(first_success);
  cell.wall_seconds_mean = mean_of(wall);
  cell.final_explore_return_mean = mean_of(explore_return);
  cell.final_greedy_distance_mean = mean_of(distance);
  cell.iqm_last50_return = stats::iqm(cell.last50_return);
  cell.iqm_last50_return_ci =
      stats::bootstrap_iqm_interval(cell.last50_return, stats::kBootstrapResamples, stats::kBootstrapSeed, stats::kBootstrapStream);
  cell.iqm_last50_success = stats::iqm(cell.last50_success);
  cell.iqm_last50_success_ci =
      stats::bootstrap_iqm_interval(cell.last50_success, stats::kBootstrapResamples, stats::kBootstrapSeed, stats::kBootstrapStream);
  return cell;
}

// An undefined statistic (no seeds, or one seed for a spread) is an empty
// CSV cell, which spreadsheets and pandas read as missing.
std::string csv_number(double value, int decimals) {
  if (std::isnan(value)) return "";
  char text[64];
  std::snprintf(text, sizeof(text), "%.*f", decimals, value);
  return text;
}

std::string md_number(double value, int decimals) {
  if (std::isnan(value)) return "–";
  return csv_number(value, decimals);
}

// "IQM [low, high]" for table.md.
std::string md_estimate(double point, const stats::Interval& interval, int decimals) {
  if (std::isnan(point)) return "–";
  return md_number(point, decimals) + " [" + md_number(interval.low, decimals) + ", " + md_number(interval.high, decimals) + "]";
}

// The report's numbers are for its exhaustive dataset: none on another.
const ReportNumber* report_number(const std::string& env, const std::string& agent, const std::string& dataset) {
  if (!dataset.empty() && dataset != "exhaustive") return nullptr;
  for (const ReportNumber& r : kReportNumbers) {
    if (env == r.env && agent == r.agent) return &r;
  }
  return nullptr;
}

// Reads every run of a (sub-)sweep and computes its cells, in the order
// --envs x --agents. Runs without a usable summary are counted in *missing_runs.
std::vector<TableCell> aggregate_cells(const SweepOptions& options, const std::vector<RunSpec>& runs, size_t* missing_runs) {
  std::vector<TableCell> cells;
  size_t index = 0;
  for (const std::string& env : options.envs) {
    for (const std::string& agent : options.agents) {
      std::vector<RunResult> results;
      for (size_t s = 0; s < options.seeds.size(); ++s, ++index) {
        std::string problem;
        results.push_back(read_run_result(runs[index], &problem));
        if (!problem.empty()) std::fprintf(stderr, "maorl sweep: warning: %s; run left out of the table\n", problem.c_str());
        if (!results.back().present) ++*missing_runs;
      }
      cells.push_back({"", "", env_label(env), agent, cell_statistics(results)});
    }
  }
  return cells;
}

const char* kCsvColumns =
    "env,agent,seeds,final_return_mean,final_return_std,success_rate,episodes_to_first_success_mean,wall_seconds_mean,"
    "explore_success_rate,train_success_rate,first_success_seeds,seeds_expected,final_explore_return_mean,"
    "final_greedy_distance_mean,report_final_return_mean,iqm_last50_return,iqm_last50_return_ci_low,iqm_last50_return_ci_high,"
    "iqm_last50_success,iqm_last50_success_ci_low,iqm_last50_success_ci_high";

std::string csv_row(const TableCell& row) {
  const CellStatistics& cell = row.stats;
  const ReportNumber* report = report_number(row.env, row.agent, row.dataset);
  const double report_value = report != nullptr ? report->final_return_mean : kUndefined;
  return row.env + "," + row.agent + "," + std::to_string(cell.seeds) + "," + csv_number(cell.final_return_mean, 6) + "," +
         csv_number(cell.final_return_std, 6) + "," + csv_number(cell.success_rate, 4) + "," +
         csv_number(cell.episodes_to_first_success_mean, 2) + "," + csv_number(cell.wall_seconds_mean, 3) + "," +
         csv_number(cell.explore_success_rate, 4) + "," + csv_number(cell.train_success_rate, 4) + "," +
         std::to_string(cell.first_success_seeds) + "," + std::to_string(cell.seeds_expected) + "," +
         csv_number(cell.final_explore_return_mean, 6) + "," + csv_number(cell.final_greedy_distance_mean, 3) + "," +
         csv_number(report_value, 3) + "," + csv_number(cell.iqm_last50_return, 6) + "," +
         csv_number(cell.iqm_last50_return_ci.low, 6) + "," + csv_number(cell.iqm_last50_return_ci.high, 6) + "," +
         csv_number(cell.iqm_last50_success, 6) + "," + csv_number(cell.iqm_last50_success_ci.low, 6) + "," +
         csv_number(cell.iqm_last50_success_ci.high, 6) + "\n";
}

const char* kMdColumns =
    "env | agent | seeds | final greedy return (mean ± sd) | report §6.1.3 | greedy success | ε=0.05 success | "
    "training success | episodes to first greedy success | final ε=0.05 return | final greedy distance | wall s | "
    "last-50 greedy return, IQM [95% CI] | last-50 greedy success, IQM [95% CI] |\n";
const char* kMdRule = "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";

std::string md_row(const TableCell& row) {
  const CellStatistics& cell = row.stats;
  const ReportNumber* report = report_number(row.env, row.agent, row.dataset);
  const double report_value = report != nullptr ? report->final_return_mean : kUndefined;
  const std::string spread = std::isnan(cell.final_return_std) ? "" : " ± " + md_number(cell.final_return_std, 3);
  const std::string first = cell.first_success_seeds == 0
                                ? "none"
                                : md_number(cell.episodes_to_first_success_mean, 1) + " (" + std::to_string(cell.first_success_seeds) +
                                      " of " + std::to_string(cell.seeds) + " seeds)";
  return "| " + (row.dataset.empty() ? "" : row.dataset + " | ") + (row.variant.empty() ? "" : row.variant + " | ") + row.env + " | " + row.agent + " | " + std::to_string(cell.seeds) +
         "/" + std::to_string(cell.seeds_expected) + " | " + md_number(cell.final_return_mean, 3) + spread + " | " +
         md_number(report_value, 3) + " | " + md_number(cell.success_rate, 2) + " | " + md_number(cell.explore_success_rate, 2) +
         " | " + md_number(cell.train_success_rate, 2) + " | " + first + " | " + md_number(cell.final_explore_return_mean, 3) +
         " | " + md_number(cell.final_greedy_distance_mean, 1) + " | " + md_number(cell.wall_seconds_mean, 2) + " | " +
         md_estimate(cell.iqm_last50_return, cell.iqm_last50_return_ci, 3) + " | " +
         md_estimate(cell.iqm_last50_success, cell.iqm_last50_success_ci, 2) + " |\n";
}

const char* kMdFootnote =
    "\nFinal greedy return: the greedy evaluation after the last training episode (summary.json `final_greedy_return`), "
    "mean and sample standard deviation over seeds. Success rates: the share of the last 50 evaluations (or all, in shorter "
    "runs) whose rollout reached the goal — greedy, epsilon-0.05, and the training episode itself — averaged over seeds. "
    "Episodes to first greedy success: averaged over the seeds that had one. Final greedy distance: Manhattan cells from the "
    "greedy rollout's last state to the goal. The report column is its §6.1.3 mean over 7 seeds, with its own layouts and "
    "settings (docs/decisions.md D42).\n\n"
    "IQM: the interquartile mean over seeds (25% trimmed mean, scipy.stats.trim_mean(x, 0.25): floor(n/4) seeds cut at each "
    "end) of each run's mean greedy return, or greedy goal share, over its last 50 evaluations (all, in shorter runs). "
    "The interval is the 95% percentile bootstrap over the cell's seeds; P(X > Y) is rliable's probability of improvement "
    "with its stratified bootstrap interval (improvement.csv). Definitions, resamples and random stream: docs/results.md, "
    "\"Statistics\".\n";

// The score a comparison in improvement.csv uses, by its column name.
struct ImprovementScore {
  const char* name;
  const std::vector<double> CellStatistics::*values;
};
constexpr ImprovementScore kImprovementScores[] = {
    {"last50_success", &CellStatistics::last50_success},
    {"last50_return", &CellStatistics::last50_return},
};

// P(X > Y) with its interval for one ordered pair of rows and one score.
struct Comparison {
  const TableCell* x;
  const TableCell* y;
  const ImprovementScore* score;
  double p;
  stats::Interval ci;
};

// Every ordered pair of rows in the same env and dataset (scores on two
// datasets are two experiments), greedy success first, then return; group
// by group in the rows' order.
std::vector<Comparison> compare_rows(const std::vector<TableCell>& rows) {
  std::vector<Comparison> comparisons;
  std::vector<std::pair<std::string, std::string>> groups;
  for (const TableCell& row : rows) {
    const std::pair<std::string, std::string> group{row.env, row.dataset};
    if (std::find(groups.begin(), groups.end(), group) == groups.end()) groups.push_back(group);
  }
  for (const auto& [env, dataset] : groups) {
    for (const ImprovementScore& score : kImprovementScores) {
      for (const TableCell& x : rows) {
        for (const TableCell& y : rows) {
          if (&x == &y || x.env != env || y.env != env || x.dataset != dataset || y.dataset != dataset) continue;
          const std::vector<double>& xs = x.stats.*score.values;
          const std::vector<double>& ys = y.stats.*score.values;
          comparisons.push_back({&x, &y, &score, stats::probability_of_improvement(xs, ys),
                                 stats::bootstrap_improvement_interval(xs, ys, stats::kBootstrapResamples, stats::kBootstrapSeed,
                                                                       stats::kBootstrapStream)});
        }
      }
    }
  }
  return comparisons;
}

// improvement.csv; with datasets the rows carry theirs after the env, with
// variants theirs in variant_x and variant_y.
std::string improvement_csv(const std::vector<Comparison>& comparisons, bool with_dataset, bool with_variant) {
  std::string csv = std::string(with_dataset ? "env,dataset," : "env,") +
                    (with_variant ? "variant_x,agent_x,variant_y,agent_y" : "agent_x,agent_y") +
                    ",p_improve,ci_low,ci_high,score,seeds_x,seeds_y\n";
  for (const Comparison& c : comparisons) {
    const TableCell& x = *c.x;
    const TableCell& y = *c.y;
    csv += x.env + "," + (with_dataset ? x.dataset + "," : "") + (with_variant ? x.variant + "," + x.agent + "," + y.variant + "," + y.agent : x.agent + "," + y.agent) + "," +
           csv_number(c.p, 6) + "," + csv_number(c.ci.low, 6) + "," + csv_number(c.ci.high, 6) + "," + c.score->name + "," +
           std::to_string((x.stats.*c.score->values).size()) + "," + std::to_string((y.stats.*c.score->values).size()) + "\n";
  }
  return csv;
}

// table.md's list of P(X > Y) in greedy success for the pairs `admit` lets through.
template <typename Admit>
std::string improvement_md(const std::vector<Comparison>& comparisons, bool with_dataset, bool with_variant, Admit admit) {
  std::string md = std::string("\n## Probability of improvement, last-50 greedy success\n\n| env | ") +
                   (with_dataset ? "dataset | " : "") + "X | Y | P(X > Y) [95% CI] |\n|---|---|---|---|" +
                   (with_dataset ? "---|" : "") + "\n";
  for (const Comparison& c : comparisons) {
    if (c.score != &kImprovementScores[0] || !admit(*c.x, *c.y)) continue;
    const std::string x_name = with_variant ? c.x->agent + " (" + c.x->variant + ")" : c.x->agent;
    const std::string y_name = with_variant ? c.y->agent + " (" + c.y->variant + ")" : c.y->agent;
    md += "| " + c.x->env + " | " + (with_dataset ? c.x->dataset + " | " : "") + x_name + " | " + y_name + " | " +
          md_estimate(c.p, c.ci, 2) + " |\n";
  }
  return md;
}

// table.csv, table.md and improvement.csv of one sweep (or one variant's sub-sweep).
Status write_tables(const SweepOptions& options, const std::vector<TableCell>& cells) {
  std::string csv = std::string(kCsvColumns) + "\n";
  std::string md = "# Final performance (report §6.1.3)\n\nGenerated by `" + sweep_command_line(options, "maorl", false) + "`.\n\n";
  md += std::string("| ") + kMdColumns + kMdRule;
  for (const TableCell& cell : cells) {
    csv += csv_row(cell);
    md += md_row(cell);
  }
  md += kMdFootnote;
  const std::vector<Comparison> comparisons = compare_rows(cells);
  md += improvement_md(comparisons, false, false, [](const TableCell&, const TableCell&) { return true; });
  MAORL_TRY(write_text_file(options.out_dir + "/improvement.csv", improvement_csv(comparisons, false, false), 0644));
  MAORL_TRY(write_text_file(options.out_dir + "/table.csv", csv, 0644));
  return write_text_file(options.out_dir + "/table.md", md, 0644);
}

// The top-level tables of a --variants or --datasets sweep: every sub-sweep's
// rows with a dataset and/or variant column, and improvement.csv over every
// (agent, variant) pair of an env and dataset. table.md lists the ablation
// pairs (one agent, two variants) with variants, every pair without.
Status write_grid_tables(const SweepOptions& options, const std::vector<TableCell>& cells) {
  const bool with_dataset = !options.datasets.empty();
  const bool with_variant = !options.variants_path.empty();
  const std::string prefix_csv = std::string(with_dataset ? "dataset," : "") + (with_variant ? "variant," : "");
  const std::string prefix_md = std::string(with_dataset ? "dataset | " : "") + (with_variant ? "variant | " : "");
  const std::string rule = std::string(with_dataset ? "|---" : "") + (with_variant ? "|---" : "");
  std::string csv = prefix_csv + kCsvColumns + "\n";
  std::string md = std::string("# Final performance by ") + (with_dataset ? (with_variant ? "dataset and variant" : "dataset") : "variant") +
                   "\n\nGenerated by `" + sweep_command_line(options, "maorl", false) + "`; each " + (with_dataset ? "sub-sweep" : "variant") + "'s own table is in its folder.\n\n";
  md += "| " + prefix_md + kMdColumns + rule + kMdRule;
  for (const TableCell& cell : cells) {
    csv += (with_dataset ? cell.dataset + "," : "") + (with_variant ? cell.variant + "," : "") + csv_row(cell);
    md += md_row(cell);
  }
  md += kMdFootnote;
  const std::vector<Comparison> comparisons = compare_rows(cells);
  md += improvement_md(comparisons, with_dataset, with_variant,
                       [&](const TableCell& x, const TableCell& y) { return !with_variant || x.agent == y.agent; });
  MAORL_TRY(write_text_file(options.out_dir + "/improvement.csv", improvement_csv(comparisons, with_dataset, with_variant), 0644));
  MAORL_TRY(write_text_file(options.out_dir + "/table.csv", csv, 0644));
  return write_text_file(options.out_dir + "/table.md", md, 0644);
}

}  // namespace

Status write_sweep_tables(const SweepOptions& options, const std::vector<SubSweep>& subs, const std::vector<RunSpec>& runs,
                          size_t* missing_runs) {
  Status status = Status::ok();
  std::vector<TableCell> all_cells;
  for (size_t s = 0; s < subs.size() && status.is_ok(); ++s) {
    const SubSweep& sub = subs[s];
    const std::vector<RunSpec> sub_runs(runs.begin() + (long)sub.first_run, runs.begin() + (long)(sub.first_run + sub.run_count));
    std::vector<TableCell> cells = aggregate_cells(sub.options, sub_runs, missing_runs);
    status = write_tables(sub.options, cells);
    for (TableCell& cell : cells) {
      cell.dataset = sub.dataset;
      cell.variant = sub.variant;
    }
    all_cells.insert(all_cells.end(), cells.begin(), cells.end());
  }
  if (status.is_ok() && (!options.variants_path.empty() || !options.datasets.empty())) status = write_grid_tables(options, all_cells);
  return status;
}

}  // namespace sweep
}  // namespace maorl
