// The offline dataset (docs/decisions.md D5-D7, Appendix D): exact row counts pinned and
// re-derived by an independent brute-force enumerator, rows checked by hand,
// and the CSV file format (round trip, malformed and truncated files).
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "env/dataset.h"

namespace maorl {
namespace {

GridWorldConfig make_env(const char* layout_name) {
  GridWorldConfig env;
  EXPECT_TRUE(builtin_layout(layout_name, &env.layout).is_ok());
  env.reward = default_reward_config(layout_name);
  return env;
}

struct Generated {
  Arena arena;
  Dataset data;
  Generated(const GridWorldConfig& env, const DatasetConfig& cfg) {
    EXPECT_TRUE(arena.init("dataset test", dataset_plan_bytes(env.layout, cfg)).is_ok());
    const Status status = generate_dataset(env, cfg, arena, &data);
    EXPECT_TRUE(status.is_ok()) << status.message();
  }
};

// ---- an independent enumerator --------------------------------------------
// Written from docs/decisions.md D1-D7 directly: the map as characters, the moves as a
// switch, sequences by recursion, de-duplication by a std::set. It shares no
// code with env/ except the map text.

using FullRow = std::tuple<int, int, int, int, float, int, int, int, int, int, int>;

struct BruteCounts {
  int64_t transitions = 0, terminal = 0, lava = 0, goal = 0;
};

struct Brute {
  char map[kGridSize][kGridSize + 1];
  double step_penalty;
  double gamma = 0.98;
  int n_step;
  bool include_lava, exclude_neighbours, dedupe;
  using Row = std::tuple<int, int, int, int, float, int, int, int, int>;
  std::set<Row> seen;
  BruteCounts counts;
  // Every row kept, in the order emitted: (x, y, dir, first action, reward,
  // nx, ny, ndir, done, steps, end: 0 none, 1 goal, 2 lava).
  std::vector<FullRow> rows;

  void emit(int x, int y, int d, int a, double r, int nx, int ny, int nd, bool done, char end, int steps) {
    if (end == 'L' && !include_lava) return;
    if (dedupe && !seen.insert(Row{x, y, d, a, (float)r, nx, ny, nd, done}).second) return;
    ++counts.transitions;
    counts.terminal += done;
    counts.lava += end == 'L';
    counts.goal += end == 'G';
    rows.push_back(FullRow{x, y, d, a, (float)r, nx, ny, nd, done, steps, end == 'G' ? 1 : end == 'L' ? 2 : 0});
  }

  // One action from a floor pose, as docs/decisions.md D1-D3 describe it:
  // turns change only the direction, forward into a wall stays, arriving on
  // lava or the goal ends the episode; returns the cell arrived on.
  char step(int x, int y, int d, int a, int* nx, int* ny, int* nd, double* reward) const {
    *nx = x;
    *ny = y;
    *nd = d;
    char arrived = '.';
    if (a == 0) *nd = d == 0 ? 3 : d - 1;
    if (a == 1) *nd = d == 3 ? 0 : d + 1;
    if (a == 2) {
      switch (d) {
        case 0: ++*nx; break;
        case 1: ++*ny; break;
        case 2: --*nx; break;
        default: --*ny; break;
      }
      arrived = map[*ny][*nx];
      if (arrived == '#') {
        *nx = x;
        *ny = y;
      }
    }
    *reward = step_penalty;
    if (arrived == 'L') *reward += -1.764;
    if (arrived == 'G') *reward += 3.528;
    return arrived;
  }

  void extend(int x0, int y0, int d0, int a0, int depth, int x, int y, int d, double r, double discount) {
    if (depth == n_step) {
      emit(x0, y0, d0, a0, r, x, y, d, false, '.', n_step);
      return;
    }
    for (int a = 0; a < 3; ++a) {
      int nx = 0, ny = 0, nd = 0;
      double reward = 0.0;
      const char arrived = step(x, y, d, a, &nx, &ny, &nd, &reward);
      const double total = r + discount * reward;
      const int first = depth == 0 ? a : a0;
      if (arrived == 'L' || arrived == 'G') {
        // Every sequence with this prefix ends here: one row each.
        for (int copy = 0; copy < std::pow(3, n_step - 1 - depth); ++copy) {
          emit(x0, y0, d0, first, total, nx, ny, nd, true, arrived, depth + 1);
        }
      } else {
        extend(x0, y0, d0, first, depth + 1, nx, ny, nd, total, discount * gamma);
      }
    }
  }

  BruteCounts run(const char* layout_name) {
    Layout layout;
    EXPECT_TRUE(builtin_layout(layout_name, &layout).is_ok());
    return run(layout, std::strcmp(layout_name, "v0") == 0 ? -0.005 : 0.0);
  }

  // The map as the characters a map file holds.
  void read_map(const Layout& layout) {
    char text[kLayoutTextCapacity];
    format_layout(layout, text, sizeof(text));
    for (int y = 0; y < kGridSize; ++y) std::memcpy(map[y], text + y * (kGridSize + 1), kGridSize + 1);
  }

  BruteCounts run(const Layout& layout, double penalty) {
    read_map(layout);
    step_penalty = penalty;
    for (int y = 0; y < kGridSize; ++y) {
      for (int x = 0; x < kGridSize; ++x) {
        if (map[y][x] != '.' && map[y][x] != 'S') continue;
        if (exclude_neighbours && (map[y][x + 1] == 'L' || map[y][x - 1] == 'L' || map[y + 1][x] == 'L' ||
                                   map[y - 1][x] == 'L')) {
          continue;
        }
        for (int d = 0; d < 4; ++d) extend(x, y, d, -1, 0, x, y, d, 0.0, 1.0);
      }
    }
    return counts;
  }
};

BruteCounts brute_counts(const char* layout_name, const DatasetConfig& cfg) {
  Brute brute;
  brute.n_step = cfg.n_step;
  brute.include_lava = cfg.include_lava_actions;
  brute.exclude_neighbours = cfg.exclude_lava_neighbours;
  brute.dedupe = cfg.deduplicate;
  return brute.run(layout_name);
}

struct PinnedCase {
  const char* layout;
  int n_step;
  bool include_lava;
  int64_t transitions, terminal, lava, goal;
};

// The literal counts (default de-duplication on). The v0 numbers are also
// derived by hand (333 floor cells; 21 poses face lava, 4 face the goal):
//   n=1 with lava:    333*4*3 = 3996 rows; 21 lava + 4 goal terminals.
//   n=1 without lava: 3996 - 21 = 3975; 4 goal terminals.
//   n=2 with lava:    333*4*9 = 11988 rows, minus 2 duplicates for each of the
//                     25 poses that terminate on the first action = 11938.
//                     Lava ends: 21 at step 1, and at step 2 21 after a left
//                     turn, 21 after a right turn, 21 after a step forward
//                     (cells two before lava) = 84. Goal: 4 + 3 * 4 = 16.
//   n=2 without lava: 11988 - 3*21 - 63 (lava ends) - 2*4 (goal duplicates)
//                     = 11854; 16 goal terminals.
// v1 the same way (323 floor cells; 68 poses face lava, 4 face the goal;
// 64 poses have floor ahead and lava two cells ahead):
//   n=1: 323*12 = 3876 rows with 68 + 4 terminals; 3876 - 68 = 3808 without.
//   n=2: 323*36 - 2*72 = 11484 with lava; lava ends 68 + 2*68 + 64 = 268.
//        Without: 11628 - 3*68 - 2*68 - 64 - 2*4 = 11216.
const PinnedCase kPinned[] = {
    {"v0", 1, true, 3996, 25, 21, 4},    {"v0", 1, false, 3975, 4, 0, 4},
    {"v0", 2, true, 11938, 100, 84, 16}, {"v0", 2, false, 11854, 16, 0, 16},
    {"v1", 1, true, 3876, 72, 68, 4},    {"v1", 1, false, 3808, 4, 0, 4},
    {"v1", 2, true, 11484, 284, 268, 16}, {"v1", 2, false, 11216, 16, 0, 16},
};

TEST(Dataset, PinnedCountsMatchTheBruteForceEnumerator) {
  for (const PinnedCase& c : kPinned) {
    DatasetConfig cfg;
    cfg.n_step = c.n_step;
    cfg.include_lava_actions = c.include_lava;
    Generated g(make_env(c.layout), cfg);
    const DatasetCounts counts = dataset_counts(g.data);
    const BruteCounts brute = brute_counts(c.layout, cfg);
    SCOPED_TRACE(testing::Message() << c.layout << " n_step=" << c.n_step << " lava=" << c.include_lava);
    EXPECT_EQ(counts.transitions, c.transitions);
    EXPECT_EQ(counts.terminal, c.terminal);
    EXPECT_EQ(counts.lava, c.lava);
    EXPECT_EQ(counts.goal, c.goal);
    EXPECT_EQ(brute.transitions, c.transitions);
    EXPECT_EQ(brute.terminal, c.terminal);
    EXPECT_EQ(brute.lava, c.lava);
    EXPECT_EQ(brute.goal, c.goal);
    EXPECT_LE(counts.transitions, dataset_capacity_bound(make_env(c.layout).layout, cfg));
  }
}

TEST(Dataset, OptionsMatchTheBruteForceEnumerator) {
  // Every combination of the options for n_step 1..3 on both layouts.
  for (const char* layout : {"v0", "v1"}) {
    for (int n_step = 1; n_step <= 3; ++n_step) {
      for (int bits = 0; bits < 8; ++bits) {
        DatasetConfig cfg;
        cfg.n_step = n_step;
        cfg.include_lava_actions = bits & 1;
        cfg.exclude_lava_neighbours = bits & 2;
        cfg.deduplicate = bits & 4;
        Generated g(make_env(layout), cfg);
        const DatasetCounts counts = dataset_counts(g.data);
        const BruteCounts brute = brute_counts(layout, cfg);
        SCOPED_TRACE(testing::Message() << layout << " n_step=" << n_step << " options=" << bits);
        EXPECT_EQ(counts.transitions, brute.transitions);
        EXPECT_EQ(counts.terminal, brute.terminal);
        EXPECT_EQ(counts.lava, brute.lava);
        EXPECT_EQ(counts.goal, brute.goal);
      }
    }
  }
}

// ---- the whole table, row by row ---------------------------------------------

// A layout with its reward settings: v0, v1 and a map file (the room of
// docs/figures, with a step penalty so that its rewards are not all zero).
struct TableCase {
  std::string name;
  GridWorldConfig env;
};

std::vector<TableCase> table_cases() {
  std::vector<TableCase> cases;
  for (const char* name : {"v0", "v1"}) cases.push_back(TableCase{name, make_env(name)});
  TableCase file{std::string(MAORL_SOURCE_DIR) + "/docs/figures/room.txt", GridWorldConfig{}};
  EXPECT_TRUE(load_layout(file.name.c_str(), &file.env.layout).is_ok()) << file.name;
  file.env.reward = default_reward_config(file.name.c_str());
  file.env.reward.step_penalty = -0.01;
  cases.push_back(file);
  return cases;
}

Brute brute_for(const TableCase& c, const DatasetConfig& cfg) {
  Brute brute;
  brute.n_step = cfg.n_step;
  brute.gamma = cfg.gamma;
  brute.include_lava = cfg.include_lava_actions;
  brute.exclude_neighbours = cfg.exclude_lava_neighbours;
  brute.dedupe = cfg.deduplicate;
  brute.run(c.env.layout, c.env.reward.step_penalty);
  return brute;
}

std::vector<FullRow> rows_of(const Dataset& d) {
  std::vector<FullRow> rows;
  for (int64_t i = 0; i < d.count; ++i) {
    const float* s = d.state + 3 * i;
    const float* n = d.next_state + 3 * i;
    rows.push_back(FullRow{(int)s[0] + 10, (int)s[1] + 10, (int)s[2] + 1, d.action[i], d.reward[i], (int)n[0] + 10,
                           (int)n[1] + 10, (int)n[2] + 1, d.done[i], d.steps[i], (int)d.end_reason[i]});
  }
  return rows;
}

std::string describe(const FullRow& r) {
  char text[160];
  std::snprintf(text, sizeof(text), "(%d,%d,%d) a%d -> (%d,%d,%d) r=%.9g done=%d steps=%d end=%d", std::get<0>(r),
                std::get<1>(r), std::get<2>(r), std::get<3>(r), std::get<5>(r), std::get<6>(r), std::get<7>(r),
                (double)std::get<4>(r), std::get<8>(r), std::get<9>(r), std::get<10>(r));
  return text;
}

// Every floor pose and action of each map: gridworld_transition against the
// enumerator's own step, field by field.
TEST(Dataset, TransitionTableMatchesTheEnumeratorRowByRow) {
  for (const TableCase& c : table_cases()) {
    Brute brute;
    brute.read_map(c.env.layout);
    brute.step_penalty = c.env.reward.step_penalty;
    int64_t compared = 0, floor_cells = 0;
    for (int y = 0; y < kGridSize; ++y) {
      for (int x = 0; x < kGridSize; ++x) {
        if (brute.map[y][x] != '.' && brute.map[y][x] != 'S') continue;
        ++floor_cells;
        for (int d = 0; d < 4; ++d) {
          for (int a = 0; a < 3; ++a) {
            int nx = 0, ny = 0, nd = 0;
            double reward = 0.0;
            const char arrived = brute.step(x, y, d, a, &nx, &ny, &nd, &reward);
            const CellTransition t = gridworld_transition(c.env, x, y, d, a);
            SCOPED_TRACE(testing::Message() << c.name << " (" << x << "," << y << "," << d << ") a" << a);
            ASSERT_EQ(t.x, nx);
            ASSERT_EQ(t.y, ny);
            ASSERT_EQ(t.dir, nd);
            ASSERT_EQ((float)t.reward, (float)reward);
            ASSERT_EQ(t.terminal, arrived == 'L' || arrived == 'G');
            ASSERT_EQ(t.reason, arrived == 'G' ? TerminalReason::Goal : arrived == 'L' ? TerminalReason::Lava : TerminalReason::None);
            ++compared;
          }
        }
      }
    }
    EXPECT_EQ(compared, floor_cells * 12) << c.name;
    EXPECT_GT(floor_cells, 30) << c.name;
  }
}

// The generated datasets of each map, every n_step 1..3 and every option,
// against the enumerator row by row, in order: state, action, reward (as the
// float the dataset stores), next state, done, steps and end reason.
TEST(Dataset, EveryRowMatchesTheEnumerator) {
  for (const TableCase& c : table_cases()) {
    for (int n_step = 1; n_step <= 3; ++n_step) {
      for (int bits = 0; bits < 8; ++bits) {
        DatasetConfig cfg;
        cfg.n_step = n_step;
        cfg.include_lava_actions = bits & 1;
        cfg.exclude_lava_neighbours = bits & 2;
        cfg.deduplicate = bits & 4;
        Generated g(c.env, cfg);
        const std::vector<FullRow> got = rows_of(g.data);
        const std::vector<FullRow> want = brute_for(c, cfg).rows;
        SCOPED_TRACE(testing::Message() << c.name << " n_step=" << n_step << " options=" << bits);
        ASSERT_EQ(got.size(), want.size());
        for (size_t i = 0; i < got.size(); ++i) {
          ASSERT_EQ(got[i], want[i]) << "row " << i << ": generated " << describe(got[i]) << ", enumerated " << describe(want[i]);
        }
      }
    }
  }
}

TEST(Dataset, WithoutDeduplicationEverySequenceIsARow) {
  DatasetConfig cfg;
  cfg.deduplicate = false;
  cfg.include_lava_actions = true;
  Generated g(make_env("v0"), cfg);
  EXPECT_EQ(g.data.count, 333 * 4 * 9);
  EXPECT_EQ(g.data.count, dataset_capacity_bound(make_env("v0").layout, cfg));
}

// Finds the rows starting from pose (x, y, dir) with first action a.
std::vector<int64_t> rows_from(const Dataset& d, int x, int y, int dir, int a) {
  std::vector<int64_t> rows;
  for (int64_t i = 0; i < d.count; ++i) {
    if (d.state[3 * i] == (float)(x - 10) && d.state[3 * i + 1] == (float)(y - 10) &&
        d.state[3 * i + 2] == (float)(dir - 1) && d.action[i] == a) {
      rows.push_back(i);
    }
  }
  return rows;
}

bool has_row(const Dataset& d, const std::vector<int64_t>& rows, int nx, int ny, int ndir, double reward, bool done,
             int steps) {
  for (int64_t i : rows) {
    if (d.next_state[3 * i] == (float)(nx - 10) && d.next_state[3 * i + 1] == (float)(ny - 10) &&
        d.next_state[3 * i + 2] == (float)(ndir - 1) && d.reward[i] == (float)reward && d.done[i] == done &&
        d.steps[i] == steps) {
      return true;
    }
  }
  return false;
}

TEST(Dataset, RowsCheckedByHand) {
  DatasetConfig cfg;  // n_step 2, gamma 0.98, lava excluded, de-duplicated
  Generated g(make_env("v0"), cfg);
  const Dataset& d = g.data;
  const double p = -0.005;
  // From the start facing east: two left turns face west, a full-length
  // sequence, not done, discounted step penalties p + 0.98 p.
  std::vector<int64_t> rows = rows_from(d, 7, 2, 0, 0);
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_TRUE(has_row(d, rows, 7, 2, 2, p + 0.98 * p, false, 2));    // left, left
  EXPECT_TRUE(has_row(d, rows, 7, 2, 0, p + 0.98 * p, false, 2));    // left, right
  EXPECT_TRUE(has_row(d, rows, 7, 1, 3, p + 0.98 * p, false, 2));    // left, forward
  // Two cells above the goal facing south: forward, forward reaches it.
  rows = rows_from(d, 3, 15, 1, 2);
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_TRUE(has_row(d, rows, 3, 17, 1, p + 0.98 * (3.528 + p), true, 2));
  EXPECT_EQ(d.end_reason[rows[2]], (uint8_t)TerminalReason::Goal);
  // Next to the goal, forward terminates at once: the three sequences that
  // start with it are one row after de-duplication, with steps 1.
  rows = rows_from(d, 3, 16, 1, 2);
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_TRUE(has_row(d, rows, 3, 17, 1, 3.528 + p, true, 1));
  // Facing lava: sequences that step in are gone (docs/decisions.md D6, MAORL data).
  EXPECT_EQ(rows_from(d, 5, 8, 1, 2).size(), 0u);
  rows = rows_from(d, 5, 8, 0, 1);  // turn right to face lava, then...
  ASSERT_EQ(rows.size(), 2u);       // ...left or right survive, forward does not
  EXPECT_TRUE(has_row(d, rows, 5, 8, 0, p + 0.98 * p, false, 2));
  EXPECT_TRUE(has_row(d, rows, 5, 8, 2, p + 0.98 * p, false, 2));
  // A wall bump stays put and is not terminal.
  rows = rows_from(d, 1, 1, 2, 2);
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_TRUE(has_row(d, rows, 1, 1, 2, p + 0.98 * p, false, 2));

  DatasetConfig naive = cfg;
  naive.include_lava_actions = true;
  Generated with_lava(make_env("v0"), naive);
  rows = rows_from(with_lava.data, 5, 8, 1, 2);
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_TRUE(has_row(with_lava.data, rows, 5, 9, 1, -1.764 + p, true, 1));
  EXPECT_EQ(with_lava.data.end_reason[rows[0]], (uint8_t)TerminalReason::Lava);
}

TEST(Dataset, RowsFollowTheDocumentedOrder) {
  DatasetConfig cfg;
  cfg.include_lava_actions = true;
  Generated g(make_env("v1"), cfg);
  const Dataset& d = g.data;
  for (int64_t i = 1; i < d.count; ++i) {
    const auto key = [&](int64_t r) {
      return std::make_tuple(d.state[3 * r + 1], d.state[3 * r], d.state[3 * r + 2], d.action[r]);
    };
    ASSERT_LE(key(i - 1), key(i)) << "row " << i;
  }
}

TEST(Dataset, ExcludeLavaNeighboursDropsThoseStartCells) {
  DatasetConfig cfg;
  cfg.exclude_lava_neighbours = true;
  const GridWorldConfig env = make_env("v0");
  Generated g(env, cfg);
  ASSERT_GT(g.data.count, 0);
  for (int64_t i = 0; i < g.data.count; ++i) {
    const int x = (int)g.data.state[3 * i] + 10;
    const int y = (int)g.data.state[3 * i + 1] + 10;
    ASSERT_NE(env.layout.at(x + 1, y), Cell::Lava);
    ASSERT_NE(env.layout.at(x - 1, y), Cell::Lava);
    ASSERT_NE(env.layout.at(x, y + 1), Cell::Lava);
    ASSERT_NE(env.layout.at(x, y - 1), Cell::Lava);
  }
  // v0 has 21 floor cells next to lava (9 above, 9 below, 3 to the right).
  DatasetConfig all = cfg;
  all.exclude_lava_neighbours = false;
  all.deduplicate = false;
  cfg.deduplicate = false;
  Generated every(env, all);
  Generated some(env, cfg);
  // The other 312 cells cannot reach lava in one action; in two only by
  // stepping forward twice from two cells away (9 above, 9 below, 3 right).
  EXPECT_EQ(dataset_counts(some.data).transitions, 312 * 4 * 9 - 21);
  EXPECT_LT(some.data.count, every.data.count);
}

TEST(Dataset, GoalStartRowsAddTheGoalCellAsAStart) {
  const GridWorldConfig env = make_env("v0");
  DatasetConfig cfg;
  Generated plain(env, cfg);
  cfg.goal_start_rows = true;
  Generated with_goal(env, cfg);
  float goal_state[3];
  state_vector(env.layout.goal_x, env.layout.goal_y, 0, goal_state);
  int64_t goal_rows = 0;
  for (int64_t i = 0; i < with_goal.data.count; ++i) {
    const float* s = with_goal.data.state + 3 * i;
    if (s[0] != goal_state[0] || s[1] != goal_state[1]) continue;
    ++goal_rows;
    const float* ns = with_goal.data.next_state + 3 * i;
    // A rotation then a rotation stays on the goal with no reward and no end
    // (MiniGrid rewards only the arrival); a forward move leaves it.
    if (with_goal.data.action[i] != kActionForward && ns[0] == s[0] && ns[1] == s[1] && with_goal.data.steps[i] == 2) {
      EXPECT_EQ(with_goal.data.done[i], 0);
      EXPECT_NEAR(with_goal.data.reward[i], (float)(env.reward.step_penalty * (1.0 + 0.98)), 1e-6);
    }
  }
  EXPECT_GT(goal_rows, 0);
  EXPECT_EQ(with_goal.data.count, plain.data.count + goal_rows);  // nothing else changes
  EXPECT_EQ(dataset_capacity_bound(env.layout, cfg), (floor_cell_count(env.layout) + 1) * 4 * 9);
}

TEST(Dataset, BootstrapLastStepClearsDoneOnlyOnTheLastAction) {
  const GridWorldConfig env = make_env("v0");
  DatasetConfig cfg;
  cfg.include_lava_actions = true;
  Generated plain(env, cfg);
  cfg.bootstrap_last_step = true;
  Generated quirk(env, cfg);
  ASSERT_EQ(plain.data.count, quirk.data.count);
  int64_t cleared = 0, kept = 0;
  for (int64_t i = 0; i < plain.data.count; ++i) {
    const bool last = plain.data.steps[i] == cfg.n_step;
    if (plain.data.done[i] != 0 && last) {
      EXPECT_EQ(quirk.data.done[i], 0) << i;
      ++cleared;
    } else {
      EXPECT_EQ(quirk.data.done[i], plain.data.done[i]) << i;  // first-action endings stay terminal
      kept += plain.data.done[i];
    }
    EXPECT_EQ(quirk.data.reward[i], plain.data.reward[i]);
    EXPECT_EQ(quirk.data.end_reason[i], plain.data.end_reason[i]);
  }
  EXPECT_GT(cleared, 0);
  EXPECT_GT(kept, 0);
  // One-step datasets have no last step to clear (the fork: n_step > 1).
  cfg.n_step = 1;
  Generated one(env, cfg);
  int64_t terminal = 0;
  for (int64_t i = 0; i < one.data.count; ++i) terminal += one.data.done[i];
  EXPECT_GT(terminal, 0);
}

TEST(Dataset, RefusesBadConfigurationAndTooSmallArena) {
  const GridWorldConfig env = make_env("v0");
  Arena arena;
  ASSERT_TRUE(arena.init("small", 4096).is_ok());
  Dataset d;
  DatasetConfig cfg;
  cfg.n_step = 0;
  EXPECT_FALSE(generate_dataset(env, cfg, arena, &d).is_ok());
  cfg.n_step = kDatasetStepsMax + 1;
  EXPECT_FALSE(generate_dataset(env, cfg, arena, &d).is_ok());
  cfg.n_step = 2;
  cfg.gamma = 1.5;
  EXPECT_FALSE(generate_dataset(env, cfg, arena, &d).is_ok());
  cfg.gamma = 0.98;
  const Status status = generate_dataset(env, cfg, arena, &d);
  ASSERT_FALSE(status.is_ok());
  EXPECT_NE(std::strstr(status.message(), "out of budget"), nullptr) << status.message();
}

// ---- CSV ----------------------------------------------------------------------

// CTest runs each test as its own process, several at once, so every test gets
// its own directory (named after it); a shared one let two tests race on the
// same file name.
std::string temp_dir() {
  const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const std::string root = std::string(MAORL_BINARY_DIR) + "/test_env_dataset_tmp";
  ::mkdir(root.c_str(), 0755);
  const std::string directory = root + "/" + info->test_suite_name() + "." + info->name();
  ::mkdir(directory.c_str(), 0755);
  return directory;
}

void write_text(const std::string& path, const std::string& text) {
  std::FILE* file = std::fopen(path.c_str(), "wb");
  ASSERT_NE(file, nullptr);
  std::fwrite(text.data(), 1, text.size(), file);
  std::fclose(file);
}

std::string read_text(const std::string& path) {
  std::string text;
  std::FILE* file = std::fopen(path.c_str(), "rb");
  if (!file) return text;
  char buffer[4096];
  size_t got;
  while ((got = std::fread(buffer, 1, sizeof(buffer), file)) > 0) text.append(buffer, got);
  std::fclose(file);
  return text;
}

uint32_t bits(float value) {
  uint32_t b;
  std::memcpy(&b, &value, sizeof(b));
  return b;
}

TEST(DatasetCsv, RoundTripIsExact) {
  for (int n_step : {1, 2, 3}) {
    DatasetConfig cfg;
    cfg.n_step = n_step;
    cfg.include_lava_actions = true;
    Generated g(make_env("v0"), cfg);
    const std::string path = temp_dir() + "/round_trip.csv";
    ASSERT_TRUE(write_dataset_csv(g.data, path.c_str()).is_ok());
    const std::string text = read_text(path);
    ASSERT_EQ(text.rfind("s0,s1,s2,a,r,ns0,ns1,ns2,done\n", 0), 0u);

    int64_t rows = 0;
    ASSERT_TRUE(count_dataset_csv_rows(path.c_str(), &rows).is_ok());
    EXPECT_EQ(rows, g.data.count);
    Arena arena;
    ASSERT_TRUE(arena.init("import", dataset_plan_bytes_for_rows(rows)).is_ok());
    Dataset back;
    const Status status = read_dataset_csv(path.c_str(), arena, &back);
    ASSERT_TRUE(status.is_ok()) << status.message();
    ASSERT_EQ(back.count, g.data.count);
    for (int64_t i = 0; i < back.count; ++i) {
      for (int k = 0; k < 3; ++k) {
        ASSERT_EQ(bits(back.state[3 * i + k]), bits(g.data.state[3 * i + k]));
        ASSERT_EQ(bits(back.next_state[3 * i + k]), bits(g.data.next_state[3 * i + k]));
      }
      ASSERT_EQ(back.action[i], g.data.action[i]);
      ASSERT_EQ(bits(back.reward[i]), bits(g.data.reward[i])) << "row " << i;
      ASSERT_EQ(back.done[i], g.data.done[i]);
      ASSERT_EQ(back.end_reason[i], g.data.end_reason[i]) << "row " << i;
      // Non-terminal rows executed all n_step actions, which the importer
      // recovers; a terminal row's count is recovered as a lower bound.
      if (!back.done[i]) {
        ASSERT_EQ(back.steps[i], n_step) << "row " << i;
      } else {
        ASSERT_LE(back.steps[i], g.data.steps[i]) << "row " << i;
      }
      ASSERT_GE(back.steps[i], 1);
    }
    const DatasetCounts a = dataset_counts(g.data);
    const DatasetCounts b = dataset_counts(back);
    EXPECT_EQ(a.terminal, b.terminal);
    EXPECT_EQ(a.lava, b.lava);
    EXPECT_EQ(a.goal, b.goal);
    std::remove(path.c_str());
  }
}

TEST(DatasetCsv, FloatsArePrintedShortAndExact) {
  char text[32];
  format_float_exact(-0.005f, text, sizeof(text));
  EXPECT_STREQ(text, "-0.005");
  format_float_exact(-3.0f, text, sizeof(text));
  EXPECT_STREQ(text, "-3");
  // The float after 0.1f needs eight significant digits; seven would read
  // back as 0.1f itself.
  const float awkward = std::nextafter(0.1f, 1.0f);
  format_float_exact(awkward, text, sizeof(text));
  EXPECT_STREQ(text, "0.10000001");
  EXPECT_EQ(std::strtof(text, nullptr), awkward);
  // 16777217 is not a float; 16777216 and its successor 16777218 need
  // eight digits.
  format_float_exact(16777218.0f, text, sizeof(text));
  EXPECT_STREQ(text, "16777218");

  DatasetConfig cfg;
  Generated g(make_env("v0"), cfg);
  const std::string path = temp_dir() + "/readable.csv";
  ASSERT_TRUE(write_dataset_csv(g.data, path.c_str()).is_ok());
  // From the start facing east, left then left: (p + 0.98 p) as a float.
  EXPECT_NE(read_text(path).find("\n-3,-8,-1,0,-0.0099,-3,-8,1,0\n"), std::string::npos);
  std::remove(path.c_str());
}

// Writes a small valid file with the given lines after the header, reads it
// and expects an error naming `line_fragment` (e.g. "line 3").
void expect_import_refused(const std::string& body, const char* line_fragment, const char* reason_fragment,
                           const char* header = "s0,s1,s2,a,r,ns0,ns1,ns2,done\n") {
  const std::string path = temp_dir() + "/malformed.csv";
  write_text(path, std::string(header) + body);
  Arena arena;
  ASSERT_TRUE(arena.init("import", 1 << 16).is_ok());
  Dataset d;
  const Status status = read_dataset_csv(path.c_str(), arena, &d);
  ASSERT_FALSE(status.is_ok()) << "accepted: " << body;
  EXPECT_NE(std::strstr(status.message(), line_fragment), nullptr) << status.message();
  EXPECT_NE(std::strstr(status.message(), reason_fragment), nullptr) << status.message();
  EXPECT_NE(std::strstr(status.message(), "malformed.csv"), nullptr) << status.message();
}

TEST(DatasetCsv, RefusesMalformedFilesNamingTheLine) {
  const std::string good = "-3,-8,-1,2,-0.005,-2,-8,-1,0\n";
  expect_import_refused(good, "line 1", "header", "s0,s1,s2,a,r,ns0,ns1,ns2\n");
  expect_import_refused(good + "-3,-8,-1,2,-0.005,-2,-8,-1\n", "line 3, column 9", "expected a number");
  expect_import_refused(good + good + "-3,-8,-1,2,-0.005,-2,-8,-1,0,7\n", "line 4", "more than 9 columns");
  expect_import_refused(good + "-3,-8,-1,2,abc,-2,-8,-1,0\n", "line 3, column 5", "expected a number");
  expect_import_refused(good + "-3,-8,-1,2,,-2,-8,-1,0\n", "line 3, column 5", "expected a number");
  expect_import_refused(good + "-3,-8,-1,2,nan,-2,-8,-1,0\n", "line 3, column 5", "expected a number");
  expect_import_refused("-3.5,-8,-1,2,0,-2,-8,-1,0\n", "line 2", "grid pose");
  expect_import_refused("-3,-8,3,2,0,-2,-8,-1,0\n", "line 2", "grid pose");
  expect_import_refused("-3,11,-1,2,0,-2,-8,-1,0\n", "line 2", "grid pose");
  expect_import_refused(good + "-3,-8,-1,3,0,-2,-8,-1,0\n", "line 3", "action 3");
  expect_import_refused(good + "-3,-8,-1,2,0,-2,-8,-1,2\n", "line 3", "done is 2");
  expect_import_refused(good + "\n", "line 3", "column 1");
}

// `maorl align --rollout` reads with require_grid_poses = false: states may
// be off the lattice (a learned model's rollouts); NaN/inf, bad actions and
// bad done flags stay refused.
TEST(DatasetCsv, LenientReaderAcceptsOffLatticeStatesOnly) {
  const std::string path = temp_dir() + "/rollout.csv";
  write_text(path, "s0,s1,s2,a,r,ns0,ns1,ns2,done\n-3.5,-8.25,0.1,2,0,-2.75,12.5,-1,0\n-3,-8,-1,2,-0.005,-2,-8,-1,0\n");
  DatasetReadOptions lenient;
  lenient.require_grid_poses = false;
  Arena arena;
  ASSERT_TRUE(arena.init("import", 1 << 16).is_ok());
  Dataset d;
  const Status status = read_dataset_csv(path.c_str(), arena, &d, lenient);
  ASSERT_TRUE(status.is_ok()) << status.message();
  ASSERT_EQ(d.count, 2);
  EXPECT_EQ(d.state[0], -3.5f);
  EXPECT_EQ(d.state[1], -8.25f);
  EXPECT_EQ(d.state[2], 0.1f);
  EXPECT_EQ(d.next_state[1], 12.5f);
  EXPECT_EQ(d.action[0], 2);
  Arena strict_arena;
  ASSERT_TRUE(strict_arena.init("import", 1 << 16).is_ok());
  const Status strict = read_dataset_csv(path.c_str(), strict_arena, &d);
  EXPECT_NE(std::strstr(strict.message(), "grid pose"), nullptr) << strict.message();
  for (const char* bad : {"-3.5,-8,nan,2,0,-2,-8,-1,0\n", "-3.5,-8,inf,2,0,-2,-8,-1,0\n", "-3.5,-8,1,2,0,-2,-1e999,-1,0\n",
                          "-3.5,-8,1,3,0,-2,-8,-1,0\n", "-3.5,-8,1,1,0,-2,-8,-1,2\n"}) {
    write_text(path, std::string("s0,s1,s2,a,r,ns0,ns1,ns2,done\n") + bad);
    Arena a;
    ASSERT_TRUE(a.init("import", 1 << 16).is_ok());
    const Status refused = read_dataset_csv(path.c_str(), a, &d, lenient);
    EXPECT_FALSE(refused.is_ok()) << bad;
    EXPECT_NE(std::strstr(refused.message(), "line 2"), nullptr) << refused.message();
  }
  write_text(path, "s0,s1,s2,a,r,ns0,ns1,ns2,done\n-3.5,-8,nan,2,0,-2,-8,-1,0\n");
  Arena a;
  ASSERT_TRUE(a.init("import", 1 << 16).is_ok());
  const Status nan = read_dataset_csv(path.c_str(), a, &d, lenient);
  EXPECT_NE(std::strstr(nan.message(), "column 3: expected a number, got a non-finite value"), nullptr) << nan.message();
}

TEST(DatasetCsv, RefusesTruncatedFiles) {
  const std::string good = "-3,-8,-1,2,-0.005,-2,-8,-1,0\n";
  // Cut in the middle of the third row.
  expect_import_refused(good + good + "-3,-8,-1,2,-0.0", "line 4", "truncated");
  // Cut right before the last newline.
  expect_import_refused(good + "-3,-8,-1,2,-0.005,-2,-8,-1,0", "line 3", "truncated");
  expect_import_refused("", "line 1", "truncated", "s0,s1,s2,a,r,ns0,ns1,ns2,do");
  expect_import_refused("", "line 1", "empty", "");
}

TEST(DatasetCsv, InfersStepsAndEndReason) {
  const std::string path = temp_dir() + "/infer.csv";
  write_text(path,
             "s0,s1,s2,a,r,ns0,ns1,ns2,done\n"
             "-3,-8,-1,0,-0.0099,-3,-8,1,0\n"       // two left turns: needs 2 actions
             "-3,-8,-1,2,-0.0099,-1,-8,-1,0\n"      // two steps east: 2 actions
             "-7,6,0,2,3.523,-7,7,0,1\n"            // onto the goal: 1 action, Goal
             "-5,-2,0,2,-1.769,-5,-1,0,1\n"         // onto lava: Lava
             "-9,-9,1,2,-0.0099,-9,-9,1,0\n");      // a wall bump: no pose change
  Arena arena;
  ASSERT_TRUE(arena.init("import", 1 << 16).is_ok());
  Dataset d;
  ASSERT_TRUE(read_dataset_csv(path.c_str(), arena, &d).is_ok());
  ASSERT_EQ(d.count, 5);
  EXPECT_EQ(d.steps[0], 2);
  EXPECT_EQ(d.steps[1], 2);
  EXPECT_EQ(d.steps[2], 1);
  EXPECT_EQ(d.steps[3], 1);
  EXPECT_EQ(d.steps[4], 2);  // every non-terminal row of a 2-step file bootstraps with gamma^2
  EXPECT_EQ(d.end_reason[0], (uint8_t)TerminalReason::None);
  EXPECT_EQ(d.end_reason[2], (uint8_t)TerminalReason::Goal);
  EXPECT_EQ(d.end_reason[3], (uint8_t)TerminalReason::Lava);
  const DatasetCounts counts = dataset_counts(d);
  EXPECT_EQ(counts.transitions, 5);
  EXPECT_EQ(counts.terminal, 2);
  EXPECT_EQ(counts.goal, 1);
  EXPECT_EQ(counts.lava, 1);
  std::remove(path.c_str());
}

TEST(DatasetCsv, FailedWriteLeavesTheExistingFileAlone) {
  DatasetConfig cfg;
  cfg.n_step = 1;
  Generated g(make_env("v1"), cfg);
  const std::string path = temp_dir() + "/keep.csv";
  write_text(path, "precious\n");
  // A directory where the temporary file must go makes the write fail.
  const std::string blocker = path + ".tmp";
  ::mkdir(blocker.c_str(), 0755);
  const Status status = write_dataset_csv(g.data, path.c_str());
  EXPECT_FALSE(status.is_ok());
  EXPECT_EQ(read_text(path), "precious\n");
  ::rmdir(blocker.c_str());
  // Without the obstacle the file is replaced whole.
  ASSERT_TRUE(write_dataset_csv(g.data, path.c_str()).is_ok());
  int64_t rows = 0;
  ASSERT_TRUE(count_dataset_csv_rows(path.c_str(), &rows).is_ok());
  EXPECT_EQ(rows, g.data.count);
  struct stat info;
  EXPECT_NE(::stat(blocker.c_str(), &info), 0);  // no temporary left behind
  std::remove(path.c_str());
  // A directory that does not exist is an error, not a crash.
  EXPECT_FALSE(write_dataset_csv(g.data, (temp_dir() + "/no/such/dir.csv").c_str()).is_ok());
}

}  // namespace
}  // namespace maorl
