// maorl figures DIR: the report's figures from run folders (a sweep folder
// with runs/*, or one run folder), as SVG files in DIR/figures.
//   return_greedy_<env>.svg     Figure 6.1 (mean +- sd over seeds per agent)
//   return_explore_<env>.svg    the epsilon-0.05 evaluation return
//   distance_<env>.svg          Figure 3.3 (final distance to the goal)
//   mmd_<env>.svg               Figure 3.11 (weighted MMD, agents that log it)
//   goal_mass_<env>.svg         sampling mass on goal transitions
//   heatmap_<env>_<agent>_seed<S>_<episode>_{mass,visits}.svg
//                               Figures 3.4, 3.5, 4.3, 6.9
//   align_time_warm_start.svg   Figure 6.8 (from `maorl profile`'s warm_start.csv)
// and a PNG beside each SVG (--format svg,png, the default; harness/png.h).
#include "harness/cmd_figures.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <dirent.h>
#include <map>
#include <string>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

#include "harness/png.h"
#include "harness/run_config.h"
#include "harness/svg.h"
#include "harness/svg_chart.h"

namespace maorl {
namespace {

struct RunData {
  std::string env, agent, dir;
  int64_t seed = 0;
  std::map<std::string, std::vector<double>> columns;  // metrics.csv numeric columns
};

bool is_dir(const std::string& path) {
  struct stat info;
  return ::stat(path.c_str(), &info) == 0 && S_ISDIR(info.st_mode);
}

std::vector<std::string> list_dir(const std::string& path) {
  std::vector<std::string> names;
  DIR* d = ::opendir(path.c_str());
  if (d == nullptr) return names;
  while (dirent* e = ::readdir(d)) {
    if (e->d_name[0] != '.') names.push_back(e->d_name);
  }
  ::closedir(d);
  std::sort(names.begin(), names.end());
  return names;
}

std::string read_text(const std::string& path) {
  std::string text;
  FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return text;
  char buffer[8192];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof(buffer), f)) > 0) text.append(buffer, n);
  std::fclose(f);
  return text;
}

std::vector<std::vector<std::string>> read_csv(const std::string& path) {
  std::vector<std::vector<std::string>> rows;
  const std::string text = read_text(path);
  std::vector<std::string> row;
  std::string cell;
  for (char c : text) {
    if (c == ',') {
      row.push_back(cell);
      cell.clear();
    } else if (c == '\n') {
      row.push_back(cell);
      rows.push_back(row);
      row.clear();
      cell.clear();
    } else if (c != '\r') {
      cell.push_back(c);
    }
  }
  return rows;
}

Status load_run(const std::string& dir, RunData* out) {
  const std::string config_text = read_text(dir + "/config.toml");
  RunConfig config;
  MAORL_TRY(parse_run_config_toml(config_text.data(), config_text.size(), (dir + "/config.toml").c_str(), &config));
  out->dir = dir;
  out->env = config.run.env;
  const size_t slash = out->env.find_last_of('/');
  if (slash != std::string::npos) out->env = out->env.substr(slash + 1);
  out->agent = config.run.agent;
  if (std::strcmp(config.run.agent, "gradalign") == 0 && std::strcmp(config.align.rollout_mdp, "true") == 0) out->agent += "-true";
  if (std::strcmp(config.run.agent, "nsa") == 0 && std::strcmp(config.nsa.rollout_mdp, "learned") == 0) out->agent += "-learned";
  out->seed = config.run.seed;
  const auto rows = read_csv(dir + "/metrics.csv");
  if (rows.size() < 2) return Status::error("'%s/metrics.csv' has no rows", dir.c_str());
  const std::vector<std::string>& header = rows[0];
  for (size_t r = 1; r < rows.size(); ++r) {
    for (size_t c = 0; c < header.size() && c < rows[r].size(); ++c) {
      char* end = nullptr;
      const double v = std::strtod(rows[r][c].c_str(), &end);
      out->columns[header[c]].push_back(end != rows[r][c].c_str() && *end == '\0' ? v : std::nan(""));
    }
  }
  return Status::ok();
}

ChartSeries aggregate(const std::string& name, const std::vector<const RunData*>& runs, const std::string& column) {
  ChartSeries s;
  s.name = name + " (" + std::to_string(runs.size()) + " seeds)";
  size_t length = SIZE_MAX;
  for (const RunData* r : runs) {
    auto it = r->columns.find(column);
    length = std::min(length, it == r->columns.end() ? 0 : it->second.size());
  }
  if (length == SIZE_MAX) length = 0;
  for (size_t i = 0; i < length; ++i) {
    double sum = 0, sum_sq = 0;
    for (const RunData* r : runs) {
      const double v = r->columns.at(column)[i];
      sum += v;
      sum_sq += v * v;
    }
    const double n = (double)runs.size();
    const double mean = sum / n;
    const double var = n > 1 ? std::max(0.0, (sum_sq - n * mean * mean) / (n - 1)) : 0.0;
    s.x.push_back((double)(i + 1));
    s.y.push_back(mean);
    s.band.push_back(std::sqrt(var));
  }
  return s;
}

Status heatmaps_for(const RunData& run, const std::string& figures, std::vector<std::string>* written) {
  const std::string dir = run.dir + "/heatmaps";
  for (const std::string& name : list_dir(dir)) {
    if (name.rfind("episode_", 0) != 0) continue;
    const auto rows = read_csv(dir + "/" + name);
    std::vector<double> mass(441, std::nan("")), visits(441, std::nan(""));
    double mass_max = 0, visits_max = 0;
    for (size_t r = 1; r < rows.size(); ++r) {
      if (rows[r].size() < 4) continue;
      const int x = std::atoi(rows[r][0].c_str()), y = std::atoi(rows[r][1].c_str());
      if (x < 0 || x >= 21 || y < 0 || y >= 21) continue;
      mass[y * 21 + x] = std::atof(rows[r][2].c_str());
      visits[y * 21 + x] = std::atof(rows[r][3].c_str());
      mass_max = std::max(mass_max, mass[y * 21 + x]);
      visits_max = std::max(visits_max, visits[y * 21 + x]);
    }
    const std::string episode = name.substr(8, name.size() - 8 - 4);
    const std::string stem = figures + "/heatmap_" + run.env + "_" + run.agent + "_seed" + std::to_string(run.seed) + "_" + episode;
    const std::string title_mass = run.env + " " + run.agent + ": sampling mass per start cell, episode " + std::to_string(std::atoi(episode.c_str()));
    const std::string title_visits = run.env + " " + run.agent + ": rollout visits per cell since the previous map, episode " + std::to_string(std::atoi(episode.c_str()));
    MAORL_TRY(write_grid_heatmap_svg((stem + "_mass.svg").c_str(), title_mass.c_str(), mass.data(), 21, 21, 0.0,
                                     mass_max > 0 ? mass_max : 1.0, nullptr));
    written->push_back(stem + "_mass.svg");
    MAORL_TRY(write_grid_heatmap_svg((stem + "_visits.svg").c_str(), title_visits.c_str(), visits.data(), 21, 21, 0.0,
                                     visits_max > 0 ? visits_max : 1.0, nullptr));
    written->push_back(stem + "_visits.svg");
  }
  return Status::ok();
}

const char* kFiguresUsage = "usage: maorl figures DIR [--format svg,png|svg|png] (DIR: a sweep folder or a run folder)";

// --format: which files to keep. PNGs are rendered from the SVGs, so with
// `png` alone the SVGs are written, converted and removed.
struct FigureFormats {
  bool svg = true;
  bool png = true;
  bool explicit_png = false;  // asked for on the command line: a missing converter is an error
};

bool parse_formats(const char* text, FigureFormats* out) {
  *out = FigureFormats();
  out->svg = out->png = false;
  std::string item;
  const std::string list = std::string(text) + ",";
  for (char c : list) {
    if (c != ',') {
      item.push_back(c);
      continue;
    }
    if (item == "svg") {
      out->svg = true;
    } else if (item == "png") {
      out->png = true;
    } else {
      return false;
    }
    item.clear();
  }
  out->explicit_png = out->png;
  return out->svg || out->png;
}

}  // namespace

int cmd_figures(int argc, char** argv) {
  std::string root;
  FigureFormats formats;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const char* value = nullptr;
    if (arg == "--format" && i + 1 < argc) {
      value = argv[++i];
    } else if (arg.rfind("--format=", 0) == 0) {
      value = argv[i] + 9;
    } else if (arg == "--help" || arg == "-h") {
      std::puts(kFiguresUsage);
      return 0;
    } else if (!arg.empty() && arg[0] != '-' && root.empty()) {
      root = arg;
      continue;
    } else {
      std::fprintf(stderr, "maorl: error: unexpected argument '%s'; %s\n", arg.c_str(), kFiguresUsage);
      return 2;
    }
    if (!parse_formats(value, &formats)) {
      std::fprintf(stderr, "maorl: error: --format takes svg, png or svg,png (got '%s')\n", value);
      return 2;
    }
  }
  if (root.empty()) {
    std::fprintf(stderr, "maorl: error: %s\n", kFiguresUsage);
    return 2;
  }
  std::vector<std::string> run_dirs;
  if (is_dir(root + "/runs")) {
    for (const std::string& name : list_dir(root + "/runs")) {
      if (name.find(".partial") == std::string::npos && is_dir(root + "/runs/" + name)) run_dirs.push_back(root + "/runs/" + name);
    }
  } else {
    run_dirs.push_back(root);
  }
  std::vector<RunData> runs;
  for (const std::string& dir : run_dirs) {
    struct stat info;
    if (::stat((dir + "/metrics.csv").c_str(), &info) != 0) continue;
    RunData data;
    const Status status = load_run(dir, &data);
    if (!status.is_ok()) {
      std::fprintf(stderr, "maorl: error: %s\n", status.message());
      return 1;
    }
    runs.push_back(std::move(data));
  }
  if (runs.empty()) {
    std::fprintf(stderr, "maorl: error: '%s' holds no run folders with metrics.csv\n", root.c_str());
    return 1;
  }
  const std::string figures = root + "/figures";
  ::mkdir(figures.c_str(), 0755);
  if (!is_dir(figures)) {
    std::fprintf(stderr, "maorl: error: cannot create '%s'\n", figures.c_str());
    return 1;
  }
  // env -> agent -> runs
  std::map<std::string, std::map<std::string, std::vector<const RunData*>>> groups;
  for (const RunData& r : runs) groups[r.env][r.agent].push_back(&r);
  std::vector<std::string> written;  // the SVG files, in the order written
  struct Figure {
    const char* stem;
    const char* column;
    const char* title;
    const char* y_label;
    bool only_when_nonzero;
  };
  const Figure kFigures[] = {
      {"return_greedy", "greedy_return", "greedy (argmax) rollout return", "undiscounted return", false},
      {"return_explore", "explore_return", "epsilon-0.05 rollout return", "undiscounted return", false},
      {"distance", "greedy_distance", "final distance to goal of the greedy rollout (Fig 3.3)", "Manhattan distance", false},
      {"mmd", "mmd", "weighted MMD^2 between rollout window and sampling (Fig 3.11)", "MMD^2 (normalised weights)", true},
      {"goal_mass", "goal_mass", "sampling mass on goal transitions", "probability per draw", true},
  };
  for (const auto& [env, agents] : groups) {
    for (const Figure& f : kFigures) {
      LineChart chart;
      chart.title = env + ": " + f.title;
      chart.x_label = "episode";
      chart.y_label = f.y_label;
      for (const auto& [agent, agent_runs] : agents) {
        ChartSeries s = aggregate(agent, agent_runs, f.column);
        bool any = false;
        for (double v : s.y) any = any || (std::isfinite(v) && v != 0.0);
        if (f.only_when_nonzero && !any) continue;
        chart.series.push_back(std::move(s));
      }
      if (chart.series.empty()) continue;
      const std::string path = figures + "/" + f.stem + "_" + env + ".svg";
      const Status status = write_line_chart_svg(path.c_str(), chart);
      if (!status.is_ok()) {
        std::fprintf(stderr, "maorl: error: %s\n", status.message());
        return 1;
      }
      written.push_back(path);
    }
    for (const auto& [agent, agent_runs] : agents) {
      // Heatmaps of the lowest seed only: one run's distribution is the figure.
      const RunData* first = *std::min_element(agent_runs.begin(), agent_runs.end(),
                                               [](const RunData* a, const RunData* b) { return a->seed < b->seed; });
      const Status status = heatmaps_for(*first, figures, &written);
      if (!status.is_ok()) {
        std::fprintf(stderr, "maorl: error: %s\n", status.message());
        return 1;
      }
    }
  }
  // Figure 6.8 from a profile's warm-start table, if present.
  const auto warm = read_csv(root + "/warm_start.csv");
  if (warm.size() > 2) {
    LineChart chart;
    chart.title = "align time per optimisation: warm start vs fixed uniform start (Fig 6.8)";
    chart.x_label = "priority optimisation";
    chart.y_label = "microseconds";
    ChartSeries warm_series{"warm start", {}, {}, {}}, cold_series{"uniform start", {}, {}, {}};
    for (size_t r = 1; r < warm.size(); ++r) {
      if (warm[r].size() < 3) continue;
      const double x = std::atof(warm[r][0].c_str());
      warm_series.x.push_back(x);
      warm_series.y.push_back(std::atof(warm[r][1].c_str()));
      cold_series.x.push_back(x);
      cold_series.y.push_back(std::atof(warm[r][2].c_str()));
    }
    chart.series = {warm_series, cold_series};
    if (write_line_chart_svg((figures + "/align_time_warm_start.svg").c_str(), chart).is_ok()) {
      written.push_back(figures + "/align_time_warm_start.svg");
    }
  }
  int pngs = 0;
  int exit_code = 0;
  if (formats.png) {
    const std::string converter = png_converter();
    if (converter.empty()) {
      std::fprintf(stderr, "maorl figures: %s: rsvg-convert not found on PATH (apt-get install librsvg2-bin); wrote the SVGs only\n",
                   formats.explicit_png ? "error" : "note");
      if (formats.explicit_png) exit_code = 1;
    } else {
      for (const std::string& svg : written) {
        std::string png;
        const Status status = svg_to_png(converter, svg, &png);
        if (!status.is_ok()) {
          std::fprintf(stderr, "maorl: error: %s\n", status.message());
          return 1;
        }
        ++pngs;
        if (!formats.svg) ::unlink(svg.c_str());
      }
    }
  }
  std::printf("figures=%zu\npng=%d\nfigures_dir=%s\n", written.size(), pngs, figures.c_str());
  return exit_code;
}

}  // namespace maorl
