// maorl figures DIR... [--out OUT]: the report's figures from run folders (a
// sweep folder with runs/*, or one run folder; several folders are merged,
// e.g. the online/NSA sweep, the offline baseline and the gradalign sweep),
// as SVG files in OUT (default DIR/figures for one DIR). Named after the
// report figure each one redraws (docs/figures/README.md):
//   fig6_1_rollout_return_<env>.svg   Figure 6.1: greedy rollout return
//   return_explore_<env>.svg          the epsilon-0.05 evaluation return
//   fig6_3_final_distance_<env>.svg   Figures 3.3/6.3: final distance to the goal
//   fig3_11_weighted_mmd_<env>.svg    Figure 3.11: weighted MMD^2 (agents that log it)
//   goal_mass_<env>.svg               sampling mass on goal transitions
//   fig<N>_priority_visits_<env>_<agent>_seed<S>_ep<E>.svg
//       buffer sampling mass beside state visitation, one run: Figure 3.4
//       (online), 3.5 (offline), 4.3 (nsa), 6.9 (gradalign)
//   policy_<env>_<agent>_seed<S>.svg  the final network's greedy moves and loops
//   fig6_8_warm_start.svg             Figure 6.8 (from `maorl profile`'s warm_start.csv)
//   profile_{success,return}_<env>.svg  rliable's performance profiles of the
//                                     sweep's per-run last-50 scores (data: .csv beside)
//   interval_iqm_<env>.svg            rliable's interval plot: IQM [95% CI] per agent,
//                                     the table's numbers (data: .csv beside)
// Curves are a trailing rolling mean per run (--smooth N episodes, default
// 10), the IQM over seeds, and a band: the IQM's 95% percentile bootstrap
// interval (--band ci, default; harness/report/stats.h) or the inter-quartile range
// (--band iqr). A PNG is rendered beside each SVG (--format svg,png, the
// default; harness/report/png.h).
#include "harness/report/cmd_figures.h"
#include "harness/io/cli.h"
#include "harness/io/files.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <dirent.h>
#include <iterator>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

#include "env/gridworld.h"
#include "env/layout.h"
#include "harness/engine/engine.h"
#include "harness/io/files.h"
#include "harness/io/json_io.h"
#include "harness/report/png.h"
#include "harness/engine/run_config.h"
#include "harness/report/run_scores.h"
#include "harness/report/stats.h"
#include "harness/report/svg.h"
#include "harness/report/svg_chart.h"
#include "harness/report/svg_interval.h"
#include "models/dqn.h"

namespace maorl {
namespace {

struct RunData {
  std::string env, env_source, agent, dir;
  int64_t seed = 0;
  std::map<std::string, std::vector<double>> columns;  // metrics.csv numeric columns
  // A finished run (summary.json with its state hash) has the sweep's
  // per-run scores; an unfinished one is left out of the profiles and
  // interval plots, as it is out of the sweep's table.
  bool scored = false;
  RunScores scores;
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

// Every newline-terminated line of the file, split into cells.
std::vector<std::vector<std::string>> read_csv(const std::string& path) {
  std::vector<std::vector<std::string>> rows;
  const std::string text = read_text(path);
  size_t start = 0;
  for (size_t end = text.find('\n'); end != std::string::npos; end = text.find('\n', start)) {
    rows.push_back(split_csv_line(text.substr(start, end - start)));
    start = end + 1;
  }
  return rows;
}

Status load_run(const std::string& dir, RunData* out) {
  const std::string config_text = read_text(dir + "/config.toml");
  RunConfig config;
  MAORL_TRY(parse_run_config_toml(config_text.data(), config_text.size(), (dir + "/config.toml").c_str(), &config));
  out->dir = dir;
  out->env_source = config.run.env;
  out->env = config.run.env;
  const size_t slash = out->env.find_last_of('/');
  if (slash != std::string::npos) out->env = out->env.substr(slash + 1);
  out->agent = config.run.agent;
  if (std::strcmp(config.run.agent, "gradalign") == 0 && std::strcmp(config.align.rollout_mdp, "true") == 0) out->agent += "-true";
  if (std::strcmp(config.run.agent, "nsa") == 0 && std::strcmp(config.nsa.rollout_mdp, "learned") == 0) out->agent += "-learned";
  out->seed = config.run.seed;
  const std::string metrics = read_text(dir + "/metrics.csv");
  const auto rows = read_csv(dir + "/metrics.csv");
  if (rows.size() < 2) return Status::error("'%s/metrics.csv' has no rows", dir.c_str());
  // As `maorl sweep` does, a run whose summary.json or metrics.csv cannot be
  // read is left out of the scores with a warning; its curves still draw.
  Json summary;
  std::string state_hash;
  if (::access((dir + "/summary.json").c_str(), F_OK) == 0) {
    const Status read = json_read_object_file(dir + "/summary.json", &summary);
    std::string problem;
    if (!read.is_ok()) {
      problem = read.message();
    } else if (json_get_string(summary, "state_hash", &state_hash) && !state_hash.empty()) {
      out->scored = run_scores_from_metrics(metrics, dir + "/metrics.csv", &out->scores, &problem);
    }
    if (!problem.empty()) {
      std::fprintf(stderr, "maorl figures: warning: %s; run left out of the profiles and interval plots\n", problem.c_str());
    }
  }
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

enum class BandKind { kBootstrap, kInterquartile };

// The interval of the IQM over seeds uses its own fixed stream, restarted at
// every episode, so a band is a pure function of that episode's values.
constexpr const char* kBandStream = "figures.band";

// One agent's series: seed_curve of the column over its runs.
ChartSeries aggregate(const std::string& agent, const std::vector<const RunData*>& runs, const std::string& column,
                      int window, BandKind band) {
  ChartSeries s;
  agent_style(agent, &s.colour, &s.dashed);
  s.name = agent + " (" + std::to_string(runs.size()) + (runs.size() == 1 ? " seed)" : " seeds)");
  std::vector<std::vector<double>> values;
  for (const RunData* r : runs) {
    auto it = r->columns.find(column);
    values.push_back(it == r->columns.end() ? std::vector<double>() : it->second);
  }
  SeedCurve curve = seed_curve(values, window, band == BandKind::kInterquartile);
  for (size_t i = 0; i < curve.centre.size(); ++i) s.x.push_back((double)(i + 1));
  s.y = std::move(curve.centre);
  if (runs.size() > 1) {
    s.band_low = std::move(curve.low);
    s.band_high = std::move(curve.high);
  }
  return s;
}

// The legend position of an agent's series (its name starts with the agent).
int agent_order(const std::string& series_name) {
  static const char* const kOrder[] = {"online", "offline", "mborl", "gradalign", "nsa"};
  const std::string family = series_name.substr(0, series_name.find_first_of("- "));
  for (int k = 0; k < 5; ++k) {
    if (family == kOrder[k]) return 2 * k + (series_name[family.size()] == '-' ? 1 : 0);
  }
  return 100;
}

// A figure's file name and the report figure it redraws, for one agent.
const char* heatmap_figure_prefix(const std::string& agent) {
  const std::string family = agent.substr(0, agent.find('-'));
  if (family == "online") return "fig3_4";
  if (family == "offline") return "fig3_5";
  if (family == "nsa") return "fig4_3";
  if (family == "gradalign") return "fig6_9";
  return "buffer";
}

bool wanted_episode(const std::vector<int64_t>& episodes, int64_t episode) {
  return episodes.empty() || std::find(episodes.begin(), episodes.end(), episode) != episodes.end();
}

// Report Figures 3.4, 3.5, 4.3 and 6.9: per start cell, the probability that
// a minibatch draw starts there, beside the share of rollout steps spent in
// each cell since the previous map; one figure per heatmap episode.
Status heatmaps_for(const RunData& run, const Layout& layout, const std::vector<int64_t>& episodes,
                    const std::string& figures, std::vector<std::string>* written) {
  const std::string dir = run.dir + "/heatmaps";
  for (const std::string& name : list_dir(dir)) {
    if (name.rfind("episode_", 0) != 0 || name.size() < 13) continue;
    const int64_t episode = std::atoll(name.c_str() + 8);
    if (!wanted_episode(episodes, episode)) continue;
    const auto rows = read_csv(dir + "/" + name);
    std::vector<double> mass(kGridCells, std::nan("")), visits(kGridCells, std::nan(""));
    double mass_max = 0, visits_max = 0;
    for (size_t r = 1; r < rows.size(); ++r) {
      if (rows[r].size() < 4) continue;
      const int x = std::atoi(rows[r][0].c_str()), y = std::atoi(rows[r][1].c_str());
      if (x < 0 || x >= kGridSize || y < 0 || y >= kGridSize) continue;
      mass[cell_index(x, y)] = std::atof(rows[r][2].c_str());
      visits[cell_index(x, y)] = std::atof(rows[r][3].c_str());
      if (std::isfinite(mass[cell_index(x, y)])) mass_max = std::max(mass_max, mass[cell_index(x, y)]);
      if (std::isfinite(visits[cell_index(x, y)])) visits_max = std::max(visits_max, visits[cell_index(x, y)]);
    }
    GridHeatmap maps[2];
    maps[0].title = "buffer: probability that a minibatch draw starts in the cell";
    maps[0].values = mass.data();
    maps[0].value_max = mass_max > 0 ? mass_max : 1.0;
    maps[0].value_legend = "sampling mass per start cell (probability per draw)";
    maps[1].title = "rollouts: share of steps spent in the cell since the previous map";
    maps[1].values = visits.data();
    maps[1].value_max = visits_max > 0 ? visits_max : 1.0;
    maps[1].value_legend = "state visitation (share of rollout steps)";
    for (GridHeatmap& m : maps) {
      m.width = kGridSize;
      m.height = kGridSize;
      m.value_min = 0.0;
      m.value_kind = AxisKind::kProbability;
      m.layout = &layout;
    }
    char stem[512];
    std::snprintf(stem, sizeof(stem), "%s_priority_visits_%s_%s_seed%lld_ep%lld.svg", heatmap_figure_prefix(run.agent),
                  run.env.c_str(), run.agent.c_str(), (long long)run.seed, (long long)episode);
    char title[512];
    std::snprintf(title, sizeof(title), "%s, %s, seed %lld, episode %lld: buffer sampling mass beside state visitation",
                  run.env.c_str(), run.agent.c_str(), (long long)run.seed, (long long)episode);
    const std::string path = figures + "/" + stem;
    MAORL_TRY(write_grid_heatmaps_svg(path.c_str(), title, maps, 2));
    written->push_back(path);
  }
  return Status::ok();
}

// The snapshot with the largest step in DIR/snapshots ("" when none).
std::string last_snapshot(const std::string& run_dir) {
  std::string best;
  for (const std::string& name : list_dir(run_dir + "/snapshots")) {
    if (name.rfind("step_", 0) == 0 && name.size() > 5 && name.compare(name.size() - 5, 5, ".snap") == 0) best = name;
  }
  return best.empty() ? best : run_dir + "/snapshots/" + best;  // zero-padded names sort by step
}

// The policy map: for every floor cell and heading, the greedy action of the
// snapshot's online network. A cell shows the directions its four headings
// end up moving in (following greedy turns until a forward; "↻" when a
// heading only turns), is coloured by max_a Q averaged over the headings,
// and is outlined when one of its poses lies on a cycle of the greedy
// dynamics (gridworld_transition is deterministic, so the greedy policy maps
// each pose to one next pose; a cycle is a loop the agent never leaves).
// The greedy policy of a network as a graph over the floor poses (cell and
// heading): the action, the pose it leads to (-1 when it ends the episode),
// and per cell the greedy value max_a Q averaged over the headings.
struct GreedyGraph {
  static constexpr int kPoses = kGridCells * kNumDirections;
  std::vector<int32_t> action = std::vector<int32_t>(kPoses, -1);
  std::vector<int32_t> next = std::vector<int32_t>(kPoses, -1);
  std::vector<double> value = std::vector<double>(kGridCells, std::nan(""));
  std::vector<uint8_t> on_cycle = std::vector<uint8_t>(kPoses, 0);
};

void build_greedy_graph(SnapshotPolicy& policy, GreedyGraph* g) {
  const GridWorldConfig& env = policy.env_cfg;
  for (int32_t y = 0; y < kGridSize; ++y) {
    for (int32_t x = 0; x < kGridSize; ++x) {
      if (env.layout.at(x, y) != Cell::Floor) continue;
      double sum = 0.0;
      for (int32_t d = 0; d < kNumDirections; ++d) {
        float state[kStateDim];
        float q[kNumActions];
        state_vector(x, y, d, state);
        dqn_q_values(policy.dqn_cfg, policy.dqn.online, policy.workspace, state, q);
        const int32_t a = argmax_action(q, kNumActions);
        const int pose = cell_index(x, y) * kNumDirections + d;
        g->action[pose] = a;
        sum += (double)q[a];
        const CellTransition t = gridworld_transition(env, x, y, d, a);
        g->next[pose] = t.terminal ? -1 : cell_index(t.x, t.y) * kNumDirections + t.dir;
      }
      g->value[cell_index(x, y)] = sum / kNumDirections;
    }
  }
}

// Poses on a cycle: walk from every pose, colouring the walk; meeting the
// current walk again closes a cycle.
void mark_greedy_cycles(GreedyGraph* g) {
  std::vector<uint8_t> colour(GreedyGraph::kPoses, 0);  // 0 unseen, 1 on the current walk, 2 done
  std::vector<int> walk;
  for (int start = 0; start < GreedyGraph::kPoses; ++start) {
    if (g->action[start] < 0 || colour[start] != 0) continue;
    walk.clear();
    int p = start;
    while (p >= 0 && colour[p] == 0) {
      colour[p] = 1;
      walk.push_back(p);
      p = g->next[p];
    }
    if (p >= 0 && colour[p] == 1) {
      for (size_t k = walk.size(); k-- > 0;) {
        g->on_cycle[walk[k]] = 1;
        if (walk[k] == p) break;
      }
    }
    for (int w : walk) colour[w] = 2;
  }
}

// What each floor pose reaches: goal, lava, or a loop.
struct PoseOutcomes {
  int goal = 0, lava = 0, loop = 0, floor = 0;
};

PoseOutcomes count_pose_outcomes(const GridWorldConfig& env, const GreedyGraph& g) {
  PoseOutcomes o;
  for (int pose = 0; pose < GreedyGraph::kPoses; ++pose) {
    if (g.action[pose] < 0) continue;
    ++o.floor;
    int p = pose;
    for (int guard = 0; guard <= GreedyGraph::kPoses && p >= 0 && !g.on_cycle[p]; ++guard) {
      const int32_t c = p / kNumDirections;
      const CellTransition t = gridworld_transition(env, c % kGridSize, c / kGridSize, p % kNumDirections, g.action[p]);
      if (t.terminal) {
        (t.reason == TerminalReason::Goal ? o.goal : o.lava) += 1;
        p = -2;
        break;
      }
      p = g.next[p];
    }
    if (p >= 0) ++o.loop;
  }
  return o;
}

const char* const kPolicyArrows[kNumDirections] = {"\xe2\x86\x92", "\xe2\x86\x93", "\xe2\x86\x90", "\xe2\x86\x91"};
const char* const kPolicySpin = "\xe2\x86\xbb";

// Per cell: the arrows of the headings its greedy turns lead to (the spin
// sign for a heading that only turns), whether a pose of it is on a loop,
// and the range of the values.
struct PolicyLabels {
  struct Label {
    char text[20];
  };
  std::vector<Label> labels = std::vector<Label>(kGridCells, Label{});
  std::vector<const char*> pointers = std::vector<const char*>(kGridCells, nullptr);
  std::vector<uint8_t> marks = std::vector<uint8_t>(kGridCells, 0);
  double v_min = 0.0, v_max = 0.0;
};

void label_policy_cells(const Layout& layout, const GreedyGraph& g, PolicyLabels* out) {
  bool any_value = false;
  for (int32_t c = 0; c < kGridCells; ++c) {
    out->pointers[c] = out->labels[c].text;
    if (layout.cells[c] != Cell::Floor) continue;
    bool moves[kNumDirections] = {false, false, false, false};
    bool spins = false;
    for (int32_t d = 0; d < kNumDirections; ++d) {
      // Follow greedy turns (at most three) to the heading that moves.
      int32_t heading = d;
      int turns = 0;
      while (g.action[c * kNumDirections + heading] != kActionForward && turns < kNumDirections) {
        heading = g.action[c * kNumDirections + heading] == kActionRotateLeft ? (heading + 3) % 4 : (heading + 1) % 4;
        ++turns;
      }
      if (turns == kNumDirections) {
        spins = true;
      } else {
        moves[heading] = true;
      }
      out->marks[c] = out->marks[c] || g.on_cycle[c * kNumDirections + d];
    }
    char* text = out->labels[c].text;
    const size_t capacity = sizeof(PolicyLabels::Label::text);
    size_t used = 0;
    for (int32_t d = 0; d < kNumDirections; ++d) {
      if (moves[d]) used += (size_t)std::snprintf(text + used, capacity - used, "%s", kPolicyArrows[d]);
    }
    if (spins) std::snprintf(text + used, capacity - used, "%s", kPolicySpin);
    if (std::isfinite(g.value[c])) {
      out->v_min = any_value ? std::min(out->v_min, g.value[c]) : g.value[c];
      out->v_max = any_value ? std::max(out->v_max, g.value[c]) : g.value[c];
      any_value = true;
    }
  }
  if (!(out->v_max > out->v_min)) out->v_max = out->v_min + 1.0;
}

Status policy_map_for(const RunData& run, const std::string& figures, std::vector<std::string>* written) {
  const std::string snapshot = last_snapshot(run.dir);
  if (snapshot.empty()) return Status::ok();
  std::unique_ptr<SnapshotPolicy> policy(new SnapshotPolicy());
  MAORL_TRY(snapshot_load_policy(snapshot.c_str(), policy.get()));
  const Layout& layout = policy->env_cfg.layout;
  GreedyGraph graph;
  build_greedy_graph(*policy, &graph);
  mark_greedy_cycles(&graph);
  const PoseOutcomes outcomes = count_pose_outcomes(policy->env_cfg, graph);
  PolicyLabels labels;
  label_policy_cells(layout, graph, &labels);
  char title[512], footnote[512];
  std::snprintf(title, sizeof(title), "%s, %s, seed %lld: greedy policy of the final network (%s)", run.env.c_str(),
                run.agent.c_str(), (long long)run.seed, snapshot.substr(snapshot.find_last_of('/') + 1).c_str());
  std::snprintf(footnote, sizeof(footnote),
                "arrows: where the 4 headings of a cell move after greedy turns (%s: a heading that only turns)\n"
                "of %d floor poses (cell and heading), %d reach the goal, %d step into lava, %d end in a loop",
                kPolicySpin, outcomes.floor, outcomes.goal, outcomes.lava, outcomes.loop);
  GridHeatmap map;
  map.title = title;
  map.width = kGridSize;
  map.height = kGridSize;
  map.values = graph.value.data();
  map.value_min = labels.v_min;
  map.value_max = labels.v_max;
  map.value_legend = "greedy value max_a Q(s, a), mean over the 4 headings";
  map.layout = &layout;
  map.cell_labels = labels.pointers.data();
  map.cell_marks = labels.marks.data();
  map.mark_legend = "a pose on a greedy loop";
  map.footnote = footnote;
  char name[512];
  std::snprintf(name, sizeof(name), "policy_%s_%s_seed%lld.svg", run.env.c_str(), run.agent.c_str(), (long long)run.seed);
  const std::string path = figures + "/" + name;
  MAORL_TRY(write_grid_heatmap_svg(path.c_str(), map));
  written->push_back(path);
  return Status::ok();
}

// The two per-run scores of the sweep's rliable statistics (harness/report/run_scores.h).
struct Score {
  const char* key;  // file names and the data CSVs
  double RunScores::*member;
  const char* what;  // the score of one run, for axis labels and notes
  AxisKind kind;
  int decimals;  // as table.md prints the score
};
const Score kScores[] = {
    {"success", &RunScores::last50_success, "greedy success rate of the last 50 evaluations", AxisKind::kProbability, 2},
    {"return", &RunScores::last50_return, "mean greedy return of the last 50 evaluations", AxisKind::kLinear, 3},
};

// The profiles' bootstrap stream: restarted for every (env, agent, score), so
// a band is a pure function of that agent's scores.
constexpr const char* kProfileStream = "figures.profile";

// One agent's finished runs in seed order: the order `maorl sweep` lists
// them in for an ascending --seeds list, so the bootstrap draws, and with them
// the interval, equal the table's.
std::vector<const RunData*> scored_in_seed_order(const std::vector<const RunData*>& runs) {
  std::vector<const RunData*> out;
  for (const RunData* r : runs) {
    if (r->scored) out.push_back(r);
  }
  std::stable_sort(out.begin(), out.end(), [](const RunData* a, const RunData* b) { return a->seed < b->seed; });
  return out;
}

std::vector<double> scores_of(const std::vector<const RunData*>& runs, const Score& score) {
  std::vector<double> out;
  for (const RunData* r : runs) out.push_back(r->scores.*score.member);
  return out;
}

// Agents in legend order (baselines, then the MAORL agents).
std::vector<std::string> ordered_agents(const std::map<std::string, std::vector<const RunData*>>& agents) {
  std::vector<std::string> names;
  for (const auto& [agent, runs] : agents) names.push_back(agent);
  std::stable_sort(names.begin(), names.end(), [](const std::string& a, const std::string& b) { return agent_order(a) < agent_order(b); });
  return names;
}

std::string csv_value(double v) {
  char text[64];
  std::snprintf(text, sizeof(text), "%.6f", v);
  return std::isfinite(v) ? text : "";
}

// rliable's performance profiles, one figure per env and score: for each
// agent the fraction of its runs whose score exceeds tau, a step curve over
// tau, with the 95% percentile bootstrap band (stats::performance_profile).
// The steps are drawn exactly (vertical drops at the runs' scores), and the
// data of every step goes to profile_<score>_<env>.csv beside the figure.
Status profiles_for(const std::string& env, const std::map<std::string, std::vector<const RunData*>>& agents,
                    const std::string& figures, std::vector<std::string>* written) {
  for (const Score& score : kScores) {
    std::vector<std::pair<std::string, std::vector<double>>> samples;
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (const std::string& agent : ordered_agents(agents)) {
      std::vector<double> x = scores_of(scored_in_seed_order(agents.at(agent)), score);
      if (x.empty()) continue;
      for (double v : x) {
        lo = std::min(lo, v);
        hi = std::max(hi, v);
      }
      samples.push_back({agent, std::move(x)});
    }
    if (samples.empty()) continue;
    // The curves span the whole axis: 1 left of every score, 0 right of them.
    const Axis axis = nice_axis(lo, hi, 8, score.kind);
    LineChart chart;
    chart.title = env + ": performance profile of the " + score.what;
    chart.x_label = std::string("\xcf\x84: ") + score.what;
    chart.x_kind = score.kind;
    chart.y_label = "fraction of runs with score > \xcf\x84";
    chart.y_kind = AxisKind::kProbability;
    chart.notes = {"one score per finished run", "step: fraction of the agent's runs",
                   "  whose score is > \xcf\x84 (rliable's profile)",
                   "band: 95% bootstrap interval", "  (" + std::to_string(stats::kBootstrapResamples) + " resamples of the runs)"};
    std::string csv = "agent,runs,tau,fraction_above,band_low,band_high\n";
    for (const auto& [agent, x] : samples) {
      const stats::ScoreProfile profile =
          stats::performance_profile(x, stats::kBootstrapResamples, stats::kBootstrapSeed, kProfileStream);
      ChartSeries s;
      agent_style(agent, &s.colour, &s.dashed);
      s.name = agent + " (" + std::to_string(x.size()) + (x.size() == 1 ? " run)" : " runs)");
      auto point = [&](double tau, double f, double low, double high) {
        s.x.push_back(tau);
        s.y.push_back(f);
        s.band_low.push_back(low);
        s.band_high.push_back(high);
      };
      point(axis.low, 1.0, 1.0, 1.0);
      double f = 1.0, low = 1.0, high = 1.0;
      for (size_t k = 0; k < profile.tau.size(); ++k) {
        point(profile.tau[k], f, low, high);
        f = profile.fraction[k];
        low = profile.low[k];
        high = profile.high[k];
        point(profile.tau[k], f, low, high);
        csv += agent + "," + std::to_string(x.size()) + "," + csv_value(profile.tau[k]) + "," + csv_value(f) + "," +
               csv_value(low) + "," + csv_value(high) + "\n";
      }
      point(axis.high, f, low, high);
      if (x.size() < 2) {  // one run: no interval to draw
        s.band_low.clear();
        s.band_high.clear();
      }
      chart.series.push_back(std::move(s));
    }
    const std::string stem = figures + "/profile_" + score.key + "_" + env;
    MAORL_TRY(write_line_chart_svg((stem + ".svg").c_str(), chart));
    written->push_back(stem + ".svg");
    MAORL_TRY(write_file_atomic(stem + ".csv", csv));
  }
  return Status::ok();
}

// rliable's aggregate-metrics figure for one env: per agent the IQM of each
// score over its finished runs with the 95% percentile bootstrap interval,
// computed exactly as `maorl sweep`'s table.csv (same estimator, stream and
// resamples), so the bar ends are the table's ci_low and ci_high.
Status interval_plot_for(const std::string& env, const std::map<std::string, std::vector<const RunData*>>& agents,
                         const std::string& figures, std::vector<std::string>* written) {
  IntervalPlot plot;
  plot.title = env + ": IQM over runs with its 95% bootstrap interval";
  for (const Score& score : kScores) {
    IntervalPanel panel;
    panel.title = std::string("IQM of the ") + (score.kind == AxisKind::kProbability ? "last-50 greedy success" : "last-50 greedy return");
    panel.x_label = score.what;
    panel.x_kind = score.kind;
    panel.decimals = score.decimals;
    plot.panels.push_back(panel);
  }
  std::string csv = "env,agent,score,runs,iqm,ci_low,ci_high\n";
  for (const std::string& agent : ordered_agents(agents)) {
    const std::vector<const RunData*> runs = scored_in_seed_order(agents.at(agent));
    if (runs.empty()) continue;
    std::string colour;
    bool dashed = false;
    agent_style(agent, &colour, &dashed);
    plot.row_names.push_back(agent + " (" + std::to_string(runs.size()) + (runs.size() == 1 ? " run)" : " runs)"));
    plot.row_colours.push_back(colour);
    plot.row_dashed.push_back(dashed);
    for (size_t k = 0; k < std::size(kScores); ++k) {
      const std::vector<double> x = scores_of(runs, kScores[k]);
      IntervalRow row;
      row.point = stats::iqm(x);
      const stats::Interval ci =
          stats::bootstrap_iqm_interval(x, stats::kBootstrapResamples, stats::kBootstrapSeed, stats::kBootstrapStream);
      row.low = ci.low;
      row.high = ci.high;
      plot.panels[k].rows.push_back(row);
      csv += env + "," + agent + "," + kScores[k].key + "," + std::to_string(runs.size()) + "," + csv_value(row.point) + "," +
             csv_value(row.low) + "," + csv_value(row.high) + "\n";
    }
  }
  if (plot.row_names.empty()) return Status::ok();
  plot.notes = {"score of one run: its mean greedy return, or its greedy success rate, over its last 50 evaluations (all, in shorter runs)",
                "IQM: the 25% trimmed mean over runs (black tick); bar: 95% percentile bootstrap interval, " +
                    std::to_string(stats::kBootstrapResamples) + " resamples, the interval of maorl sweep's table.csv"};
  const std::string stem = figures + "/interval_iqm_" + env;
  MAORL_TRY(write_interval_plot_svg((stem + ".svg").c_str(), plot));
  written->push_back(stem + ".svg");
  return write_file_atomic(stem + ".csv", csv);
}

const char* kFiguresUsage =
    "usage: maorl figures DIR... [--out OUT] [--smooth N] [--band ci|iqr] [--heatmap-episodes E,E,...] "
    "[--format svg,png|svg|png] (DIR: a sweep folder or a run folder; OUT defaults to DIR/figures for one DIR)";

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

// A whole number in [low, high], all of the text.
bool parse_int(const char* text, long long low, long long high, long long* out) {
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(text, &end, 10);
  if (end == text || *end != '\0' || errno != 0 || v < low || v > high) return false;
  *out = v;
  return true;
}

}  // namespace

SeedCurve seed_curve(const std::vector<std::vector<double>>& runs, int window, bool interquartile) {
  SeedCurve curve;
  size_t length = runs.empty() ? 0 : SIZE_MAX;
  std::vector<std::vector<double>> smoothed;
  for (const std::vector<double>& run : runs) {
    length = std::min(length, run.size());
    smoothed.push_back(rolling_mean(run, window));
  }
  std::vector<double> values;
  for (size_t i = 0; i < length; ++i) {
    values.clear();
    for (const std::vector<double>& run : smoothed) {
      if (std::isfinite(run[i])) values.push_back(run[i]);
    }
    // rliable's IQM: robust to one diverged seed, unlike the mean.
    curve.centre.push_back(values.empty() ? std::nan("") : stats::iqm(values));
    stats::Interval interval{std::nan(""), std::nan("")};
    if (values.size() > 1 && !interquartile) {
      interval = stats::bootstrap_iqm_interval(values, stats::kBootstrapResamples, stats::kBootstrapSeed, kBandStream);
    } else if (values.size() > 1) {
      std::sort(values.begin(), values.end());
      interval = {stats::quantile_linear(values, 0.25), stats::quantile_linear(values, 0.75)};
    }
    curve.low.push_back(interval.low);
    curve.high.push_back(interval.high);
  }
  return curve;
}

namespace {

struct FiguresOptions {
  std::vector<std::string> roots;
  std::string out_dir;
  FigureFormats formats;
  int window = 10;
  BandKind band = BandKind::kBootstrap;
  std::vector<int64_t> heatmap_episodes;
};

// --heatmap-episodes E1,E2,...
bool parse_episode_list(const char* value, std::vector<int64_t>* out) {
  std::string item;
  for (const char* p = value;; ++p) {
    if (*p != ',' && *p != '\0') {
      item.push_back(*p);
      continue;
    }
    long long e = 0;
    if (!parse_int(item.c_str(), 1, (long long)1 << 40, &e)) return false;
    out->push_back(e);
    item.clear();
    if (*p == '\0') return true;
  }
}

// The command line; returns -1 to go on, otherwise the exit code (0 after
// --help, 2 after a usage error, which it has printed).
int parse_figures_options(int argc, char** argv, FiguresOptions* o) {
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    // --name VALUE or --name=VALUE
    auto option = [&](const char* name, const char** value) {
      const size_t n = std::strlen(name);
      if (arg == name && i + 1 < argc) {
        *value = argv[++i];
        return true;
      }
      if (arg.size() > n && arg.compare(0, n, name) == 0 && arg[n] == '=') {
        *value = argv[i] + n + 1;
        return true;
      }
      return false;
    };
    const char* value = nullptr;
    if (arg == "--help" || arg == "-h") {
      std::puts(kFiguresUsage);
      return 0;
    } else if (option("--format", &value)) {
      if (!parse_formats(value, &o->formats)) {
        return cli_errorf(kExitUsage, "--format takes svg, png or svg,png (got '%s')", value);
      }
    } else if (option("--out", &value)) {
      o->out_dir = value;
    } else if (option("--smooth", &value)) {
      long long n = 0;
      if (!parse_int(value, 1, 100000, &n)) {
        return cli_errorf(kExitUsage, "--smooth takes a window of 1 or more episodes (1 = raw; got '%s')", value);
      }
      o->window = (int)n;
    } else if (option("--band", &value)) {
      if (std::strcmp(value, "ci") == 0) {
        o->band = BandKind::kBootstrap;
      } else if (std::strcmp(value, "iqr") == 0) {
        o->band = BandKind::kInterquartile;
      } else {
        return cli_errorf(kExitUsage, "--band takes ci (95%% bootstrap interval of the IQM) or iqr (got '%s')", value);
      }
    } else if (option("--heatmap-episodes", &value)) {
      if (!parse_episode_list(value, &o->heatmap_episodes)) {
        return cli_errorf(kExitUsage, "--heatmap-episodes takes episode numbers separated by commas (got '%s')", value);
      }
    } else if (!arg.empty() && arg[0] != '-') {
      o->roots.push_back(arg);
    } else {
      return cli_errorf(kExitUsage, "unexpected argument '%s'; %s", arg.c_str(), kFiguresUsage);
    }
  }
  if (o->roots.empty()) {
    return cli_errorf(kExitUsage, "%s", kFiguresUsage);
  }
  if (o->out_dir.empty()) {
    if (o->roots.size() > 1) {
      return cli_errorf(kExitUsage, "figures from several folders need --out OUT (where to write them)");
    }
    o->out_dir = o->roots[0] + "/figures";
  }
  return -1;
}

// Every run folder under the roots (a sweep's runs/ or a run folder itself).
Status load_figure_runs(const std::vector<std::string>& roots, std::vector<RunData>* runs) {
  for (const std::string& root : roots) {
    if (!is_dir(root)) return Status::error("'%s' is not a folder", root.c_str());
    std::vector<std::string> run_dirs;
    if (is_dir(root + "/runs")) {
      for (const std::string& name : list_dir(root + "/runs")) {
        if (name.find(".partial") == std::string::npos && is_dir(root + "/runs/" + name)) run_dirs.push_back(root + "/runs/" + name);
      }
    } else {
      run_dirs.push_back(root);
    }
    size_t found = 0;
    for (const std::string& dir : run_dirs) {
      struct stat info;
      if (::stat((dir + "/metrics.csv").c_str(), &info) != 0) continue;
      RunData data;
      MAORL_TRY(load_run(dir, &data));
      // Two folders with the same agent and seed would average one run twice.
      for (const RunData& other : *runs) {
        if (other.env == data.env && other.agent == data.agent && other.seed == data.seed) {
          return Status::error("the run %s %s seed %lld is in both '%s' and '%s'; pass one of them", data.env.c_str(),
                               data.agent.c_str(), (long long)data.seed, other.dir.c_str(), data.dir.c_str());
        }
      }
      runs->push_back(std::move(data));
      ++found;
    }
    const bool has_warm_start = ::access((root + "/warm_start.csv").c_str(), R_OK) == 0;
    if (found == 0 && !has_warm_start) {
      return Status::error("'%s' holds no run folders with metrics.csv (and no warm_start.csv)", root.c_str());
    }
  }
  return Status::ok();
}

using AgentRuns = std::map<std::string, std::vector<const RunData*>>;

// The learning curves of one env: one figure per column, one series per agent.
Status write_curves_for(const std::string& env, const AgentRuns& agents, const FiguresOptions& o,
                        const std::string& figures, std::vector<std::string>* written) {
  struct Figure {
    const char* stem;
    const char* column;
    const char* title;
    const char* y_label;
    AxisKind y_kind;
    bool only_when_nonzero;
  };
  const Figure kFigures[] = {
      {"fig6_1_rollout_return", "greedy_return", "greedy rollout return in the true MDP (report Figure 6.1)",
       "undiscounted return of the greedy rollout", AxisKind::kLinear, false},
      {"return_explore", "explore_return", "epsilon-0.05 rollout return in the true MDP",
       "undiscounted return of the epsilon-0.05 rollout", AxisKind::kLinear, false},
      {"fig6_3_final_distance", "greedy_distance", "final distance to the goal of the greedy rollout (report Figures 3.3, 6.3)",
       "final distance to the goal (cells, Manhattan)", AxisKind::kLinear, false},
      {"fig3_11_weighted_mmd", "mmd", "weighted MMD\xc2\xb2 between the greedy rollout and the buffer sampling (report Figure 3.11)",
       "weighted MMD\xc2\xb2 (RBF kernel, dimensionless)", AxisKind::kLinear, true},
      {"goal_mass", "goal_mass", "sampling mass on goal transitions", "probability that a draw is a goal transition",
       AxisKind::kProbability, true},
  };
  char smoothing[160];
  if (o.window > 1) {
    std::snprintf(smoothing, sizeof(smoothing), "each run: trailing mean of %d episodes", o.window);
  } else {
    std::snprintf(smoothing, sizeof(smoothing), "each run: raw episodes (no smoothing)");
  }
  const std::vector<std::string> notes = {
      smoothing, "line: IQM over seeds",
      o.band == BandKind::kBootstrap ? "band: 95% bootstrap interval of the IQM" : "band: inter-quartile range over seeds"};
  for (const Figure& f : kFigures) {
    LineChart chart;
    chart.title = env + ": " + f.title;
    chart.x_label = "training episode";
    chart.x_kind = AxisKind::kCount;
    chart.y_label = f.y_label;
    chart.y_kind = f.y_kind;
    chart.notes = notes;
    for (const auto& [agent, agent_runs] : agents) {
      ChartSeries s = aggregate(agent, agent_runs, f.column, o.window, o.band);
      bool any = false;
      for (double v : s.y) any = any || (std::isfinite(v) && v != 0.0);
      if (f.only_when_nonzero && !any) continue;
      chart.series.push_back(std::move(s));
    }
    if (chart.series.empty()) continue;
    // The legend in the same order in every figure: baselines, then the MAORL agents.
    std::stable_sort(chart.series.begin(), chart.series.end(),
                     [](const ChartSeries& a, const ChartSeries& b) { return agent_order(a.name) < agent_order(b.name); });
    const std::string path = figures + "/" + f.stem + "_" + env + ".svg";
    MAORL_TRY(write_line_chart_svg(path.c_str(), chart));
    written->push_back(path);
  }
  return Status::ok();
}

// Maps of the lowest seed of every agent: one run's distribution is the figure.
Status write_maps_for(const AgentRuns& agents, const FiguresOptions& o, const std::string& figures,
                      std::vector<std::string>* written) {
  for (const auto& [agent, agent_runs] : agents) {
    const RunData* first = *std::min_element(agent_runs.begin(), agent_runs.end(),
                                             [](const RunData* a, const RunData* b) { return a->seed < b->seed; });
    Layout layout;
    MAORL_TRY(load_layout(first->env_source.c_str(), &layout).with_context("run '%s'", first->dir.c_str()));
    MAORL_TRY(heatmaps_for(*first, layout, o.heatmap_episodes, figures, written));
    MAORL_TRY(policy_map_for(*first, figures, written));
  }
  return Status::ok();
}

// Figure 6.8 from a profile's warm-start table (the first folder that has one).
Status write_warm_start_figure(const std::vector<std::string>& roots, const std::string& figures,
                               std::vector<std::string>* written) {
  for (const std::string& root : roots) {
    const auto warm = read_csv(root + "/warm_start.csv");
    if (warm.size() <= 2) continue;
    LineChart chart;
    chart.title = "time per priority optimisation: warm start vs uniform start (report Figure 6.8)";
    chart.x_label = "priority optimisation (index)";
    chart.x_kind = AxisKind::kCount;
    chart.y_label = "time to converge (ms)";
    chart.notes = {"wall time of one `maorl profile` run", "each optimisation run to a relative", "change of 1e-3 (report Section 4.3.5)"};
    ChartSeries warm_series, cold_series;
    warm_series.name = "warm start (previous optimum)";
    warm_series.colour = "#009E73";
    cold_series.name = "uniform start";
    cold_series.colour = "#D55E00";
    cold_series.dashed = true;
    for (size_t r = 1; r < warm.size(); ++r) {
      if (warm[r].size() < 3) continue;
      const double x = std::atof(warm[r][0].c_str());
      warm_series.x.push_back(x);
      warm_series.y.push_back(std::atof(warm[r][1].c_str()) / 1000.0);
      cold_series.x.push_back(x);
      cold_series.y.push_back(std::atof(warm[r][2].c_str()) / 1000.0);
    }
    chart.series = {warm_series, cold_series};
    const std::string path = figures + "/fig6_8_warm_start.svg";
    MAORL_TRY(write_line_chart_svg(path.c_str(), chart));
    written->push_back(path);
    return Status::ok();
  }
  return Status::ok();
}

}  // namespace

int cmd_figures(int argc, char** argv) {
  FiguresOptions o;
  const int parsed = parse_figures_options(argc, argv, &o);
  if (parsed >= 0) return parsed;
  std::vector<RunData> runs;
  Status loaded = load_figure_runs(o.roots, &runs);
  if (!loaded.is_ok()) return cli_error(1, loaded);
  const std::string figures = o.out_dir;
  ::mkdir(figures.c_str(), 0755);
  if (!is_dir(figures)) return cli_error(1, Status::error("cannot create '%s'", figures.c_str()));
  // env -> agent -> runs
  std::map<std::string, AgentRuns> groups;
  for (const RunData& r : runs) groups[r.env][r.agent].push_back(&r);
  std::vector<std::string> written;  // the SVG files, in the order written
  for (const auto& [env, agents] : groups) {
    Status status = write_curves_for(env, agents, o, figures, &written);
    if (!status.is_ok()) return cli_error(1, status);
    Status rliable = profiles_for(env, agents, figures, &written);
    if (rliable.is_ok()) rliable = interval_plot_for(env, agents, figures, &written);
    if (!rliable.is_ok()) return cli_error(kExitRuntime, rliable);
    status = write_maps_for(agents, o, figures, &written);
    if (!status.is_ok()) return cli_error(1, status);
  }
  const Status warm = write_warm_start_figure(o.roots, figures, &written);
  if (!warm.is_ok()) return cli_error(1, warm);
  int pngs = 0;
  int exit_code = 0;
  if (o.formats.png) {
    const std::string converter = png_converter();
    if (converter.empty()) {
      std::fprintf(stderr, "maorl figures: %s: rsvg-convert not found on PATH (apt-get install librsvg2-bin); wrote the SVGs only\n",
                   o.formats.explicit_png ? "error" : "note");
      if (o.formats.explicit_png) exit_code = 1;
    } else {
      for (const std::string& svg : written) {
        std::string png;
        const Status status = svg_to_png(converter, svg, &png);
        if (!status.is_ok()) return cli_error(1, status);
        ++pngs;
        if (!o.formats.svg) ::unlink(svg.c_str());
      }
    }
  }
  std::printf("figures=%zu\npng=%d\nfigures_dir=%s\n", written.size(), pngs, figures.c_str());
  return exit_code;
}

}  // namespace maorl
