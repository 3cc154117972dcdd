// The learned, uncertainty-penalised MDP M = {T, U, k} of Chapter 5, as the
// step loop uses it: the SNGP dynamics model (T and U), the HALT penalty k,
// and a termination rule taken from the dataset. mborl adds a learned reward
// model (a second SNGP regressing the one-step reward, §6.1.4).
#pragma once

#include <cstdint>
#include <string>

#include "env/dataset.h"
#include "env/gridworld.h"
#include "harness/engine/run_config.h"
#include "models/learned_mdp.h"
#include "models/sngp.h"

namespace maorl {

inline constexpr int kLatticeStates = kGridSize * kGridSize * kNumDirections;

// The frozen model as a table (docs/performance.md, "The learned model as a
// table"). With sngp.snap_to_lattice every rollout state is a lattice pose,
// so everything learned_model_step returns there is computed once, by the
// live path itself, after the model is trained, loaded or restored: a step
// at a lattice state is then a table read with the same bits. Entries are
// keyed by the exact float bits of the state: x and y take 22 values each
// (-10..-1, -0.0, +0.0, 1..10: snapping -0.4 gives -0.0, and a HALT returns
// the state's own bits, so the two zeros are different inputs), the
// direction -1..2 (never -0.0: snapping converts from an integer), and the
// action 0..2. The 21 x 21 x 4 x 3 = 5292 lattice inputs are the entries
// without a -0.0. Derived, constant data: not state, so neither in the
// snapshot nor in the state hash.
inline constexpr int kModelTableCoordinates = kGridSize + 1;
inline constexpr int kModelTableEntries = kModelTableCoordinates * kModelTableCoordinates * kNumDirections * kNumActions;

struct ModelStep {
  float next_state[3];
  float reward;  // k on HALT; otherwise 0, or the reward model's prediction (mborl)
  bool halt;
  bool terminal;
  TerminalReason reason;
  double normalised_variance;
};

// How a run got its SNGP state: fitted at init, read from the model cache,
// loaded from sngp.model_path, or restored from a snapshot.
enum class ModelSource : uint8_t { None, Fit, Cache, File, Snapshot };
const char* model_source_name(ModelSource source);

struct LearnedModel {
  SngpConfig dynamics_cfg;
  SngpState dynamics;
  SngpWorkspace dynamics_ws;
  LearnedMdpConfig mdp_cfg;
  bool halt_unknown_states = true;  // sngp.halt_unknown_states
  bool has_reward_model = false;
  SngpConfig reward_cfg;
  SngpState reward;
  SngpWorkspace reward_ws;

  // Termination from the data (the MDP is reward-free, so it cannot know the
  // goal): a lattice state that some dataset transition ends in with done = 1
  // is terminal; a predicted state that no dataset transition starts from is
  // outside the support and HALTs like an OOD action. terminal_reward is the
  // largest dataset reward into that state, used only to boost rewarding
  // rollout rows (§4.3.7) and to log the training return.
  uint8_t* known_start = nullptr;     // kLatticeStates
  uint8_t* known_terminal = nullptr;  // kLatticeStates
  float* terminal_reward = nullptr;   // kLatticeStates

  // The one-step training data (no lava transitions, §5.2.2, no duplicates):
  // generated from the true GridWorld, or, with dataset.path, the file's
  // one-step transitions (docs/decisions.md D73). The known_* tables above
  // are built from it, so with a file they hold what the file shows.
  Dataset one_step;
  bool data_from_file = false;
  uint64_t data_hash = 0;  // XXH3 of the file's one-step rows; part of a model file's identity
  float* inputs = nullptr;          // rows x 4: (s, a)
  float* delta_targets = nullptr;   // rows x 3: s' - s
  float* reward_targets = nullptr;  // rows x 1
  float* query = nullptr;           // aligned scratch: one (s, a) input

  // The lattice table (kModelTableEntries, model arena; null when
  // snap_to_lattice is off) and whether it holds the current model.
  ModelStep* table = nullptr;
  bool table_ready = false;
  // Tests only: false sends every step down the live path.
  bool table_enabled = true;

  // Diagnostics for maorl run --profile; not state (neither snapshotted nor hashed).
  int64_t table_hits = 0;    // steps answered from the lattice table
  int64_t live_queries = 0;  // steps that queried the SNGP

  // Where the SNGP state came from and the model cache's key for it
  // (summary.json's "model"); not state either.
  ModelSource source = ModelSource::None;
  uint64_t cache_key = 0;
};

int32_t lattice_index(const float state[3]);  // -1 when off the grid

SngpConfig dynamics_config_from(const RunConfig& config);
LearnedMdpConfig learned_mdp_config_from(const RunConfig& config);
// The rows the model's one-step data is sized for: the generated dataset's
// capacity bound, or, with dataset.path, the file's one-step transitions
// before lava rows and duplicates are dropped (docs/decisions.md D73). A file
// the model cannot use is refused here, so `maorl plan` refuses it too.
Status learned_model_data_rows(const RunConfig& config, const GridWorldConfig& env, int64_t* rows);
// The model arena's plan for `rows` from learned_model_data_rows.
int64_t learned_model_plan_bytes(const RunConfig& config, int64_t rows, bool with_reward_model);
// Builds the model's memory and tables; trains when `train` (else the caller
// restores or loads the SNGP state). `rows` is what the plan was made for; a
// file that holds another count now changed since and is refused. `progress`,
// when given, is told after every epoch of the dynamics model's fit and then
// of the reward model's, as one count over both (`maorl model train`'s
// progress line).
Status learned_model_init(const RunConfig& config, const GridWorldConfig& env, int64_t rows, bool with_reward_model,
                          bool train, Arena& arena, LearnedModel* model, const SngpEpochHook* progress = nullptr);

// Fits the SNGP state (and the reward model's) of a model that
// learned_model_init built with train = false; learned_model_init(train =
// true) is the two calls in a row.
Status learned_model_train(const RunConfig& config, LearnedModel* model, const SngpEpochHook* progress = nullptr);

// The model cache (docs/decisions.md D88): the fit is a pure function of its
// training rows, the [sngp] keys, the seed and the instruction-set level, so
// an entry `<dir>/<key>.model` named by the hash of those is that fit. Reads
// the entry when it is whole and its identity text equals this run's, else
// fits (saying on stderr why an existing entry was not used) and writes the
// entry atomically. An exclusive lock on `<dir>/<key>.lock` makes concurrent
// runs of one key fit it once. Sets model->source and model->cache_key.
Status learned_model_fit_cached(const RunConfig& config, const char* dir, LearnedModel* model,
                                const SngpEpochHook* progress = nullptr);
// The entry's path for this model and run, for messages and tests.
std::string learned_model_cache_path(const RunConfig& config, const char* dir, const LearnedModel& model);

// One step of the learned MDP: a table read at a lattice state once the
// table is built, else the live SNGP query (learned_model_step_live).
ModelStep learned_model_step(LearnedModel& model, const float state[3], int32_t action);
ModelStep learned_model_step_live(LearnedModel& model, const float state[3], int32_t action);

// The table entry of (state, action), or -1 when the state is not exactly
// (bitwise) one of the tabulated lattice inputs.
int32_t learned_model_table_index(const float state[3], int32_t action);
// The input of table entry `index` (the inverse of the above).
void learned_model_table_input(int32_t index, float state[3], int32_t* action);
// Fills the table from the live path; call after the SNGP state is trained,
// loaded or restored. No-op without a table or before the model is finalised.
void learned_model_build_table(LearnedModel& model);

// A standalone model file (`maorl model train` writes it, `sngp.model_path`
// loads it): a snapshot container holding the SNGP state and the settings
// it was trained with.
Status learned_model_save(const LearnedModel& model, const RunConfig& config, const char* path);
Status learned_model_load(LearnedModel& model, const RunConfig& config, const char* path);

}  // namespace maorl
