#include "harness/agents/learned_model.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>

#include <algorithm>
#include <string_view>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include "core/determinism.h"
#include "core/hash.h"
#include "core/snapshot.h"
#include "harness/io/files.h"
#include "harness/io/minari.h"

namespace maorl {

int32_t lattice_index(const float state[3]) {
  const int32_t x = (int32_t)std::lround((double)state[0]) + 10;
  const int32_t y = (int32_t)std::lround((double)state[1]) + 10;
  const int32_t dir = (int32_t)std::lround((double)state[2]) + 1;
  if (x < 0 || x >= kGridSize || y < 0 || y >= kGridSize || dir < 0 || dir >= kNumDirections) return -1;
  return (y * kGridSize + x) * kNumDirections + dir;
}

SngpConfig dynamics_config_from(const RunConfig& config) {
  SngpConfig c;
  c.input_dim = 4;
  c.output_dim = 3;
  c.hidden = config.sngp.hidden;
  c.features = config.sngp.features;
  c.lr = (float)config.sngp.lr;
  c.batch_size = config.sngp.batch_size;
  c.epochs = config.sngp.epochs;
  c.ridge = config.sngp.ridge;
  c.input_scale = (float)config.sngp.input_scale;
  c.refit_beta = config.sngp.refit_beta;
  c.variance_normaliser_quantile = config.sngp.variance_quantile;
  c.normalise_input_layer = config.sngp.normalise_input_layer;
  c.spectral_c = (float)config.sngp.spectral_c;
  c.train_input_layer = config.sngp.train_input_layer;
  return c;
}

LearnedMdpConfig learned_mdp_config_from(const RunConfig& config) {
  LearnedMdpConfig c;
  c.halt_threshold = config.sngp.halt_threshold;
  c.snap_to_lattice = config.sngp.snap_to_lattice;
  c.halt_penalty = config.sngp.halt_penalty;
  return c;
}

static SngpConfig reward_config_from(const RunConfig& config) {
  SngpConfig c = dynamics_config_from(config);
  c.output_dim = 1;
  return c;
}

static DatasetConfig one_step_dataset_config(const RunConfig& config) {
  // The dynamics model learns T(s, a) from one-step transitions that do not
  // end on lava (§5.2.2, docs/decisions.md D34): lava is what it must discover as OOD.
  DatasetConfig d;
  d.n_step = 1;
  d.include_lava_actions = false;
  d.exclude_lava_neighbours = config.dataset.exclude_lava_neighbours;
  d.deduplicate = true;
  d.gamma = config.dqn.gamma;
  return d;
}

// The table's memory: one function for the plan (arena == nullptr) and the
// allocation, as models/sngp.cpp carve_workspace does.
static Status carve_table(const RunConfig& config, Arena* arena, ModelStep** table, int64_t* bytes) {
  const int64_t count = config.sngp.snap_to_lattice ? kModelTableEntries : 0;
  *bytes += align_up(count * (int64_t)sizeof(ModelStep), kArenaAlignment);
  if (arena == nullptr || count == 0) return Status::ok();
  return arena->allocate(count, table);
}

// The model's buffers after its one-step dataset, in allocation order: the
// plan calls this with a null arena, init with the model arena, so the two
// cannot disagree (docs/decisions.md D48). Row buffers are sized for the
// dataset's capacity bound, which the plan knows before the data exists.
static Status carve_model(const RunConfig& config, int64_t rows, bool with_reward_model, Arena* arena, LearnedModel* m,
                          int64_t* bytes) {
  MAORL_TRY(carve(arena, rows * 4, &m->inputs, bytes));
  MAORL_TRY(carve(arena, rows * 3, &m->delta_targets, bytes));
  MAORL_TRY(carve(arena, rows, &m->reward_targets, bytes));
  MAORL_TRY(carve(arena, 4, &m->query, bytes));
  MAORL_TRY(carve(arena, kLatticeStates, &m->known_start, bytes));
  MAORL_TRY(carve(arena, kLatticeStates, &m->known_terminal, bytes));
  MAORL_TRY(carve(arena, kLatticeStates, &m->terminal_reward, bytes));
  const SngpConfig dynamics = dynamics_config_from(config);
  const SngpConfig reward = reward_config_from(config);
  *bytes += SngpState::plan_bytes(dynamics) + sngp_workspace_bytes(dynamics, rows);
  if (with_reward_model) *bytes += SngpState::plan_bytes(reward) + sngp_workspace_bytes(reward, rows);
  if (arena != nullptr) {
    MAORL_TRY(m->dynamics.allocate(*arena, dynamics));
    MAORL_TRY(sngp_workspace_init(dynamics, rows, *arena, &m->dynamics_ws));
    if (with_reward_model) {
      MAORL_TRY(m->reward.allocate(*arena, reward));
      MAORL_TRY(sngp_workspace_init(reward, rows, *arena, &m->reward_ws));
    }
  }
  m->table = nullptr;
  return carve_table(config, arena, &m->table, bytes);
}

static bool model_data_from_file(const RunConfig& config) { return config.dataset.path[0] != '\0'; }

Status learned_model_data_rows(const RunConfig& config, const GridWorldConfig& env, int64_t* rows) {
  if (!model_data_from_file(config)) {
    *rows = dataset_capacity_bound(env.layout, one_step_dataset_config(config));
    return Status::ok();
  }
  return dataset_file_count_one_step(config.dataset.path, rows).with_context("dataset.path");
}

int64_t learned_model_plan_bytes(const RunConfig& config, int64_t rows, bool with_reward_model) {
  // The dataset's scratch (generation's or the file rows' de-duplication) is
  // released before the model's buffers follow it, so the peak holds the
  // larger of the two (docs/decisions.md D48).
  const int64_t scratch = model_data_from_file(config) ? dataset_deduplicate_scratch_bytes(rows)
                                                       : dataset_scratch_plan_bytes(one_step_dataset_config(config));
  LearnedModel model;
  int64_t model_bytes = 0;
  (void)carve_model(config, rows, with_reward_model, nullptr, &model, &model_bytes);
  return dataset_plan_bytes_for_rows(rows) + std::max(scratch, model_bytes);
}

// The one-step rows of dataset.path, made like the generated ones (D73): no
// lava rows (§5.2.2, D34: lava is what the model must find out of
// distribution) and no duplicates (the generated data is de-duplicated, so
// the fit sees the support, not the behaviour policy's visit counts).
static Status read_file_one_step(const RunConfig& config, int64_t rows, Arena& arena, Dataset* out) {
  const char* path = config.dataset.path;
  MAORL_TRY(dataset_file_read_one_step(path, arena, out).with_context("dataset.path"));
  if (out->capacity != rows) {
    return Status::error("dataset.path: '%s' changed while the run started (%lld one-step transitions, then %lld)", path,
                         (long long)rows, (long long)out->capacity);
  }
  dataset_drop_lava_rows(out);
  MAORL_TRY(dataset_deduplicate(out, arena).with_context("dataset.path"));
  if (out->count == 0) {
    return Status::error("dataset.path: '%s' holds no one-step transition that does not end on lava, so the learned "
                         "model has nothing to fit",
                         path);
  }
  return Status::ok();
}

static uint64_t one_step_hash(const Dataset& d) {
  Hasher hasher;
  hash_dataset_transitions(hasher, d);
  return hasher.digest();
}

namespace {

// Forwards one fit's epochs to the caller's hook as part of a count over
// every fit of the model.
struct FitCounter {
  const SngpEpochHook* outer;
  int32_t before;  // epochs of the fits already done
  int32_t total;   // epochs of all fits
};

void count_epoch(void* context, int32_t epochs_done, int32_t /*epochs*/) {
  const FitCounter* c = static_cast<const FitCounter*>(context);
  c->outer->on_epoch(c->outer->context, c->before + epochs_done, c->total);
}

}  // namespace

Status learned_model_init(const RunConfig& config, const GridWorldConfig& env, int64_t planned_rows, bool with_reward_model,
                          bool train, Arena& arena, LearnedModel* m, const SngpEpochHook* progress) {
  m->dynamics_cfg = dynamics_config_from(config);
  m->mdp_cfg = learned_mdp_config_from(config);
  m->halt_unknown_states = config.sngp.halt_unknown_states;
  m->has_reward_model = with_reward_model;
  MAORL_TRY(sngp_validate_config(m->dynamics_cfg));

  m->data_from_file = model_data_from_file(config);
  if (m->data_from_file) {
    MAORL_TRY(read_file_one_step(config, planned_rows, arena, &m->one_step));
    m->data_hash = one_step_hash(m->one_step);
  } else {
    MAORL_TRY(generate_dataset(env, one_step_dataset_config(config), arena, &m->one_step));
  }
  const int64_t rows = m->one_step.count;
  if (with_reward_model) m->reward_cfg = reward_config_from(config);
  int64_t bytes = 0;
  MAORL_TRY(carve_model(config, m->one_step.capacity, with_reward_model, &arena, m, &bytes));
  m->table_ready = false;
  for (int64_t i = 0; i < rows; ++i) {
    learned_mdp_input(m->one_step.state + 3 * i, m->one_step.action[i], m->inputs + 4 * i);
    for (int d = 0; d < 3; ++d) m->delta_targets[3 * i + d] = m->one_step.next_state[3 * i + d] - m->one_step.state[3 * i + d];
    m->reward_targets[i] = m->one_step.reward[i];
  }
  for (int64_t i = 0; i < rows; ++i) {
    const int32_t s = lattice_index(m->one_step.state + 3 * i);
    if (s >= 0) m->known_start[s] = 1;
    if (m->one_step.done[i] != 0) {
      const int32_t t = lattice_index(m->one_step.next_state + 3 * i);
      if (t >= 0) {
        if (m->known_terminal[t] == 0 || m->one_step.reward[i] > m->terminal_reward[t]) m->terminal_reward[t] = m->one_step.reward[i];
        m->known_terminal[t] = 1;
      }
    }
  }
  if (!train) return Status::ok();
  return learned_model_train(config, m, progress);
}

Status learned_model_train(const RunConfig& config, LearnedModel* m, const SngpEpochHook* progress) {
  const bool with_reward_model = m->has_reward_model;
  const int64_t rows = m->one_step.count;
  const uint64_t seed = (uint64_t)config.run.seed;
  const int32_t total_epochs = m->dynamics_cfg.epochs + (with_reward_model ? m->reward_cfg.epochs : 0);
  FitCounter counter{progress, 0, total_epochs};
  SngpEpochHook hook;
  hook.on_epoch = count_epoch;
  hook.context = &counter;
  const SngpEpochHook* fit_hook = progress != nullptr && progress->on_epoch != nullptr ? &hook : nullptr;
  MAORL_TRY(sngp_fit(m->dynamics_cfg, m->dynamics, m->dynamics_ws, m->inputs, m->delta_targets, rows, seed, fit_hook)
                .with_context("training the SNGP dynamics model"));
  if (with_reward_model) {
    counter.before = m->dynamics_cfg.epochs;
    MAORL_TRY(sngp_fit(m->reward_cfg, m->reward, m->reward_ws, m->inputs, m->reward_targets, rows, seed ^ 0x5eed, fit_hook)
                  .with_context("training the SNGP reward model"));
  }
  m->source = ModelSource::Fit;
  return Status::ok();
}

// -10..-1 -> 0..9, -0.0 -> 10, +0.0 -> 11, 1..10 -> 12..21; -1 for
// anything else (not an integer, outside the grid, NaN).
static int32_t table_coordinate(float v) {
  if (!(v >= -10.0f && v <= 10.0f)) return -1;
  const int32_t i = (int32_t)v;
  if ((float)i != v) return -1;
  if (i < 0) return i + 10;
  if (i > 0) return i + 11;
  return std::signbit(v) ? 10 : 11;
}

static float table_coordinate_value(int32_t code) {
  if (code < 10) return (float)(code - 10);
  if (code == 10) return -0.0f;
  return (float)(code - 11);
}

int32_t learned_model_table_index(const float state[3], int32_t action) {
  const int32_t x = table_coordinate(state[0]);
  const int32_t y = table_coordinate(state[1]);
  if (x < 0 || y < 0 || action < 0 || action >= kNumActions) return -1;
  const float d = state[2];
  if (!(d >= -1.0f && d <= 2.0f)) return -1;
  const int32_t dir = (int32_t)d;
  if ((float)dir != d || (dir == 0 && std::signbit(d))) return -1;
  return ((y * kModelTableCoordinates + x) * kNumDirections + (dir + 1)) * kNumActions + action;
}

void learned_model_table_input(int32_t index, float state[3], int32_t* action) {
  *action = index % kNumActions;
  index /= kNumActions;
  state[2] = (float)(index % kNumDirections - 1);
  index /= kNumDirections;
  state[0] = table_coordinate_value(index % kModelTableCoordinates);
  state[1] = table_coordinate_value(index / kModelTableCoordinates);
}

void learned_model_build_table(LearnedModel& m) {
  m.table_ready = false;
  if (m.table == nullptr || m.dynamics.trained[0] == 0) return;
  if (m.has_reward_model && m.reward.trained[0] == 0) return;
  for (int32_t i = 0; i < kModelTableEntries; ++i) {
    float state[3];
    int32_t action = 0;
    learned_model_table_input(i, state, &action);
    m.table[i] = learned_model_step_live(m, state, action);
  }
  m.table_ready = true;
}

ModelStep learned_model_step(LearnedModel& m, const float state[3], int32_t action) {
  if (m.table_ready && m.table_enabled) {
    const int32_t index = learned_model_table_index(state, action);
    if (index >= 0) {
      m.table_hits += 1;
      return m.table[index];
    }
  }
  m.live_queries += 1;
  return learned_model_step_live(m, state, action);
}

ModelStep learned_model_step_live(LearnedModel& m, const float state[3], int32_t action) {
  ModelStep out{};
  const LearnedStep step = learned_mdp_step(m.dynamics_cfg, m.mdp_cfg, m.dynamics, m.dynamics_ws, state, action);
  std::memcpy(out.next_state, step.next_state, sizeof(out.next_state));
  out.normalised_variance = step.normalised_variance;
  // The data's evidence on s' for the HALT rule (halt_verdict): off the
  // lattice nothing is known, so s' is neither a known start nor terminal.
  HaltEvidence evidence;
  evidence.uncertain = step.halt;
  const int32_t next = step.halt ? -1 : lattice_index(step.next_state);
  evidence.successor_known_start = next >= 0 && m.known_start[next] != 0;
  evidence.successor_known_terminal = next >= 0 && m.known_terminal[next] != 0;
  const HaltVerdict verdict = halt_verdict(evidence, m.halt_unknown_states);
  if (verdict == HaltVerdict::KnownTerminal) {
    out.terminal = true;
    out.reason = TerminalReason::Goal;
    out.reward = m.terminal_reward[next];
  }
  if (verdict == HaltVerdict::Halt) {
    out.halt = true;
    out.terminal = true;
    out.reason = TerminalReason::Halt;
    out.reward = (float)m.mdp_cfg.halt_penalty;
    return out;
  }
  if (m.has_reward_model) {
    // mborl learns from the model's reward, not the data's (§6.1.4).
    learned_mdp_input(state, action, m.query);
    float predicted = 0.0f;
    sngp_predict(m.reward_cfg, m.reward, m.reward_ws, m.query, &predicted, nullptr);
    out.reward = predicted;
  } else if (!out.terminal) {
    out.reward = 0.0f;  // the MAORL MDP is reward-free (§5.1)
  }
  return out;
}

// What a model file must agree on with the run that loads it: everything
// that shapes the network or how it is queried (input_scale is applied at
// prediction time), but not the seed it was trained with.
static int model_identity_text(const RunConfig& config, bool reward_model, const LearnedModel& m, char* text,
                               size_t capacity) {
  int length = std::snprintf(text, capacity,
                       "env = \"%s\"\nhidden = %d\nfeatures = %d\nepochs = %d\nlr = %.17g\nbatch_size = %d\n"
                       "ridge = %.17g\nreward_model = %s\ninput_scale = %.17g\nrefit_beta = %s\n"
                       "variance_quantile = %.17g\nnormalise_input_layer = %s\nexclude_lava_neighbours = %s\n"
                       "spectral_c = %.17g\ntrain_input_layer = %s\n",
                       config.run.env, config.sngp.hidden, config.sngp.features, config.sngp.epochs, config.sngp.lr,
                       config.sngp.batch_size, config.sngp.ridge, reward_model ? "true" : "false",
                       config.sngp.input_scale, config.sngp.refit_beta ? "true" : "false", config.sngp.variance_quantile,
                       config.sngp.normalise_input_layer ? "true" : "false",
                       config.dataset.exclude_lava_neighbours ? "true" : "false", config.sngp.spectral_c,
                       config.sngp.train_input_layer ? "true" : "false");
  // A model fitted on a file's transitions is another model than one fitted
  // on the generated data (D73); the line is absent for the generated data,
  // so model files written before it still load.
  if (m.data_from_file && length > 0 && (size_t)length < capacity) {
    length += std::snprintf(text + length, capacity - (size_t)length, "one_step_data = file %016llx\n",
                            (unsigned long long)m.data_hash);
  }
  return length;
}

// A model file and a cache entry are the same container: the identity hash
// in the header, one text section naming what the model is, then the SNGP
// state (and the reward model's).
static Status write_model_container(const char* path, const char* text_section, const char* text, int len,
                                    uint64_t identity, const LearnedModel& m) {
  SnapshotWriter writer;
  MAORL_TRY(writer.open(path, m.has_reward_model ? 3u : 2u, identity, 0, 0));
  MAORL_TRY(writer.begin_section(text_section, (uint64_t)len));
  MAORL_TRY(writer.write(text, (uint64_t)len));
  MAORL_TRY(writer.end_section());
  MAORL_TRY(write_state_section(writer, m.dynamics, "SngpDynamics"));
  if (m.has_reward_model) MAORL_TRY(write_state_section(writer, m.reward, "SngpReward"));
  return writer.commit();
}

Status learned_model_save(const LearnedModel& m, const RunConfig& config, const char* path) {
  char text[1 << 14];
  int len = model_identity_text(config, m.has_reward_model, m, text, sizeof(text));
  const uint64_t identity = hash_bytes(text, (size_t)len);
  len += std::snprintf(text + len, sizeof(text) - (size_t)len, "trained_with_seed = %lld\n", (long long)config.run.seed);
  return write_model_container(path, "model_config", text, len, identity, m);
}

// The value of `key = ...` in a block of "key = value" lines, or an empty
// view when the key is absent.
static std::string_view setting_value(std::string_view block, std::string_view key) {
  size_t at = 0;
  while (at < block.size()) {
    size_t end = block.find('\n', at);
    if (end == std::string_view::npos) end = block.size();
    const std::string_view line = block.substr(at, end - at);
    if (line.size() > key.size() + 3 && line.substr(0, key.size()) == key && line.substr(key.size(), 3) == " = ") {
      return line.substr(key.size() + 3);
    }
    at = end + 1;
  }
  return {};
}

// One line naming the first setting in which the model file and this run
// differ (a model file written by an older build may lack a key).
static Status model_mismatch_error(const char* path, const char* ours, size_t ours_length, const char* theirs,
                                   uint64_t theirs_length) {
  const std::string_view mine(ours, ours_length);
  const std::string_view file(theirs, (size_t)std::min<uint64_t>(theirs_length, 1u << 14));
  size_t at = 0;
  while (at < mine.size()) {
    size_t end = mine.find('\n', at);
    if (end == std::string_view::npos) end = mine.size();
    const std::string_view line = mine.substr(at, end - at);
    const size_t equals = line.find(" = ");
    if (equals != std::string_view::npos) {
      const std::string_view key = line.substr(0, equals);
      const std::string_view value = line.substr(equals + 3);
      const std::string_view stored = setting_value(file, key);
      if (stored != value) {
        return Status::error("model '%s' does not match this run: %.*s is %.*s in the model and %.*s here (the layout "
                             "and sngp.* settings must match; retrain with maorl model train)",
                             path, (int)key.size(), key.data(), stored.empty() ? 9 : (int)stored.size(),
                             stored.empty() ? "(missing)" : stored.data(), (int)value.size(), value.data());
      }
    }
    at = end + 1;
  }
  return Status::error("model '%s' was trained for another layout or other sngp.* settings than this run", path);
}

Status learned_model_load(LearnedModel& m, const RunConfig& config, const char* path) {
  SnapshotReader reader;
  MAORL_TRY(reader.open(path).with_context("loading model"));
  const SnapshotSectionView* view = nullptr;
  MAORL_TRY(reader.find_section("model_config", &view).with_context("'%s' is not a maorl model file", path));
  char text[1 << 14];
  const int len = model_identity_text(config, m.has_reward_model, m, text, sizeof(text));
  if (hash_bytes(text, (size_t)len) != reader.config_hash()) {
    return model_mismatch_error(path, text, (size_t)len, (const char*)view->payload, view->payload_bytes);
  }
  MAORL_TRY(read_state_section(reader, m.dynamics, "SngpDynamics").with_context("model '%s' does not fit sngp.* settings", path));
  if (m.has_reward_model) {
    MAORL_TRY(read_state_section(reader, m.reward, "SngpReward")
                  .with_context("model '%s' has no reward model (train it with --agent mborl)", path));
  }
  if (m.dynamics.trained[0] == 0) return Status::error("model '%s' was never finalised", path);
  m.source = ModelSource::File;
  return Status::ok();
}

const char* model_source_name(ModelSource source) {
  switch (source) {
    case ModelSource::None: return "none";
    case ModelSource::Fit: return "fit";
    case ModelSource::Cache: return "cache";
    case ModelSource::File: return "model_path";
    case ModelSource::Snapshot: return "snapshot";
  }
  return "none";
}

// The entry format's version. A change to the fit's arithmetic (one that
// moves a learned-model agent's golden hashes) must raise it, so that no
// entry of the old arithmetic is read as a fit of the new one.
static constexpr int kModelCacheFormat = 1;

// What a fit is a function of (D88): the training rows as the fit reads them
// (inputs and targets), the SngpConfig of each fitted model (every field,
// sngp_config_text), the seed, and the instruction-set level the
// arithmetic ran at. The key is its
// hash; the entry carries the whole text, compared byte for byte on reading.
static int cache_identity_text(const RunConfig& config, const LearnedModel& m, char* text, size_t capacity) {
  const int64_t rows = m.one_step.count;
  Hasher data;
  data.update(m.inputs, sizeof(float) * 4 * (size_t)rows);
  data.update(m.delta_targets, sizeof(float) * 3 * (size_t)rows);
  if (m.has_reward_model) data.update(m.reward_targets, sizeof(float) * (size_t)rows);
  const int head = std::snprintf(text, capacity,
                                 "maorl model cache %d\nisa = %s\nseed = %lld\nreward_model = %s\nrows = %lld\n"
                                 "training_data = %016llx\n",
                                 kModelCacheFormat, build_isa_name(), (long long)config.run.seed,
                                 m.has_reward_model ? "true" : "false", (long long)rows,
                                 (unsigned long long)data.digest());
  if (head < 0 || (size_t)head >= capacity) return -1;
  int length = head;
  const int dynamics = sngp_config_text(m.dynamics_cfg, text + length, capacity - (size_t)length);
  if (dynamics < 0) return -1;
  length += dynamics;
  if (m.has_reward_model) {
    const int reward = sngp_config_text(m.reward_cfg, text + length, capacity - (size_t)length);
    if (reward < 0) return -1;
    length += reward;
  }
  return length;
}

static std::string cache_entry_path(const char* dir, uint64_t key, const char* suffix) {
  char name[64];
  std::snprintf(name, sizeof(name), "/%016llx%s", (unsigned long long)key, suffix);
  return std::string(dir) + name;
}

std::string learned_model_cache_path(const RunConfig& config, const char* dir, const LearnedModel& m) {
  char text[1 << 14];
  const int len = cache_identity_text(config, m, text, sizeof(text));
  return cache_entry_path(dir, len < 0 ? 0 : hash_bytes(text, (size_t)len), ".model");
}

// Reads an entry whose identity text is `text`; any fault is an error that
// says why, and leaves the model untouched up to the state sections (whose
// checksums the reader has verified before the first byte is copied).
static Status read_cache_entry(const std::string& path, const char* text, int len, uint64_t key, LearnedModel& m) {
  SnapshotReader reader;
  MAORL_TRY(reader.open(path.c_str()));
  const SnapshotSectionView* view = nullptr;
  MAORL_TRY(reader.find_section("cache_identity", &view).with_context("not a model cache entry"));
  if (reader.config_hash() != key || view->payload_bytes != (uint64_t)len || std::memcmp(view->payload, text, (size_t)len) != 0) {
    return Status::error("it holds the fit of other data, sngp.* keys, seed or build");
  }
  MAORL_TRY(read_state_section(reader, m.dynamics, "SngpDynamics"));
  if (m.has_reward_model) MAORL_TRY(read_state_section(reader, m.reward, "SngpReward"));
  if (m.dynamics.trained[0] == 0) return Status::error("its model was never finalised");
  return Status::ok();
}

Status learned_model_fit_cached(const RunConfig& config, const char* dir, LearnedModel* m, const SngpEpochHook* progress) {
  char text[1 << 14];
  const int len = cache_identity_text(config, *m, text, sizeof(text));
  if (len < 0) return Status::error("sngp.model_cache: the model's identity text does not fit its buffer");
  const uint64_t key = hash_bytes(text, (size_t)len);
  m->cache_key = key;
  MAORL_TRY(make_dirs(dir).with_context("sngp.model_cache"));
  const std::string entry = cache_entry_path(dir, key, ".model");
  const std::string lock_path = cache_entry_path(dir, key, ".lock");
  // The lock makes a second run of the same key wait for the first one's fit
  // and then read it; it is released when the descriptor closes.
  const int lock = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock < 0) return Status::error("sngp.model_cache: cannot open '%s': %s", lock_path.c_str(), std::strerror(errno));
  while (::flock(lock, LOCK_EX) != 0) {
    if (errno != EINTR) {
      const int error = errno;
      ::close(lock);
      return Status::error("sngp.model_cache: cannot lock '%s': %s", lock_path.c_str(), std::strerror(error));
    }
  }
  if (path_exists(entry)) {
    const Status read = read_cache_entry(entry, text, len, key, *m);
    if (read.is_ok()) {
      m->source = ModelSource::Cache;
      ::close(lock);
      return Status::ok();
    }
    std::fprintf(stderr, "maorl: note: model cache entry '%s' not used (%s); fitting the model again\n", entry.c_str(),
                 read.message());
  }
  const Status status = learned_model_train(config, m, progress);
  if (status.is_ok()) {
    // The run has its fit either way: an entry that cannot be written (a full
    // disk, a read-only folder) costs the next run a fit, not this one.
    const Status written = write_model_container(entry.c_str(), "cache_identity", text, len, key, *m);
    if (!written.is_ok()) {
      std::fprintf(stderr, "maorl: note: model cache entry '%s' not written (%s)\n", entry.c_str(), written.message());
    }
  }
  ::close(lock);
  return status;
}

}  // namespace maorl
