// maorl model train: trains the SNGP dynamics model of the learned MDP
// (report Chapter 5, docs/decisions.md D28-D34) on the one-step dataset without lava
// transitions, saves it for `maorl run --set sngp.model_path=...`, and
// measures the HALT detector U and the dynamics T against the true
// GridWorld over every (floor cell, direction, action):
//
//   maorl model train --env v0|v1|FILE [--seed N] [--agent mborl] [--config FILE]
//                     [--set table.key=value ...] --out DIR
//
// Writes DIR/model.snap (never overwritten: the command refuses if it
// exists), DIR/halt_metrics.json, DIR/halt_map.svg, DIR/variance_map.svg and
// DIR/halt_figure.svg (the two maps side by side: report Figures 5.4, 5.5).
// With --agent mborl the file also holds the
// reward model mborl needs. Exit status 0, 1 runtime error, 2 usage error;
// every error is one line "maorl: error: ..." on stderr.
#pragma once

#include <cstdint>

#include "env/gridworld.h"
#include "harness/agents/learned_model.h"

namespace maorl {

int cmd_model(int argc, char** argv);

// HALT as a classifier of "forward move into lava" over every (floor cell,
// direction, action) of the layout. Positives: moves whose true outcome is
// lava. Negatives ("in-distribution moves"): all other moves. A fraction
// whose denominator is zero is reported as 1 (nothing to find, nothing
// claimed wrongly).
struct HaltMetrics {
  double threshold = 0.0;
  int64_t moves = 0;
  int64_t lava_moves = 0;
  int64_t in_distribution_moves = 0;
  int64_t halts = 0;
  int64_t true_halts = 0;   // HALT on a lava move
  int64_t false_halts = 0;  // HALT on an in-distribution move
  double halt_precision = 0.0;
  double halt_recall = 0.0;
  double halt_accuracy = 0.0;
  double false_halt_rate = 0.0;
  // T's snapped next state equals the true one: over all in-distribution
  // moves, and over the in-distribution moves U lets through.
  int64_t next_state_correct = 0;
  int64_t not_halted_in_distribution_moves = 0;
  int64_t next_state_correct_not_halted = 0;
  double next_state_accuracy = 0.0;
  double next_state_accuracy_not_halted = 0.0;
};

// One (floor cell, direction, action) with the model's verdicts.
struct MoveEvaluation {
  int32_t x, y, dir, action;
  bool into_lava;           // the true outcome is lava
  bool next_state_correct;  // snapped T(s, a) equals the true next state
  bool halts_in_run;        // what a run's learned MDP does: variance or the unknown-state rule
  bool on_shortest_path;    // the move lies on a shortest start -> goal path for some start direction
  double normalised_variance;
};

// The detector as the agent meets it (learned_model_step): false HALTs on the
// moves of the data, and on the moves of the shortest start -> goal paths,
// whose loss closes the route (docs/sngp.md "HALT quality").
struct RunHaltMetrics {
  int64_t path_moves = 0;
  int64_t false_halts_data = 0;      // in-distribution moves the run HALTs
  int64_t false_halts_path = 0;      // of them, on a shortest path
  int64_t variance_false_halts_path = 0;  // Eq. 5.3 alone, on a shortest path
  int64_t true_halts = 0;            // lava moves the run HALTs
  double false_halt_rate_data = 0.0;
  double recall = 0.0;
};
RunHaltMetrics run_halt_metrics(const MoveEvaluation* moves, int64_t count, double threshold);
// Marks on_shortest_path for every move (breadth-first search over poses of
// the true dynamics from each start direction and back from the goal).
void mark_shortest_path_moves(const GridWorldConfig& env, MoveEvaluation* moves, int64_t count);

// Evaluates the model on every (floor cell, direction, action) of `env`
// into `moves` (capacity at least floor cells x 4 x 3); returns the count.
int64_t evaluate_model_moves(LearnedModel& model, const GridWorldConfig& env, MoveEvaluation* moves);
// U(s, a) = variance > threshold (Eq. 5.3) scored against the true outcomes.
HaltMetrics halt_metrics_at(const MoveEvaluation* moves, int64_t count, double threshold);

}  // namespace maorl
