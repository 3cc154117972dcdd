#include "harness/cli/dataset_suite.h"

#include <getopt.h>

#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <memory>
#include <vector>

#include "env/dataset.h"
#include "env/gridworld.h"
#include "env/layout.h"
#include "harness/cli/behaviour.h"
#include "harness/engine/engine.h"
#include "harness/io/cli.h"
#include "harness/io/files.h"
#include "harness/io/json_io.h"
#include "harness/io/minari.h"

namespace maorl {
namespace {

// The behaviour datasets' fixed seed and episode count (D85): the seed of
// the behaviour datasets docs/results.md has measured since issue 13.
constexpr uint64_t kSuiteSeed = 0;
constexpr int64_t kSuiteEpisodes = 100;
// The online run whose replay is the replay dataset: its training episodes
// (the run's default, so the replay is the one a default online run ends with).
constexpr int32_t kReplayRunEpisodes = 300;

// The environment the behaviour policies act in: the layout with its
// default rewards and step limit, as `maorl dataset collect` makes it.
Status suite_env(const char* env, GridWorldConfig* out) {
  MAORL_TRY(load_layout(env, &out->layout));
  out->reward = default_reward_config(out->layout.name, false);
  return Status::ok();
}

Status collect(const GridWorldConfig& env, BehaviourPolicy policy, EpisodeStore* out) {
  CollectConfig config;
  config.policy = policy;
  config.episodes = kSuiteEpisodes;
  config.seed = kSuiteSeed;
  return collect_episodes(env, config, out);
}

void append_episodes(const EpisodeStore& from, EpisodeStore* to) {
  const int64_t base = to->steps();
  for (size_t e = 1; e < from.offset.size(); ++e) to->offset.push_back(base + from.offset[e]);
  to->observations.insert(to->observations.end(), from.observations.begin(), from.observations.end());
  to->actions.insert(to->actions.end(), from.actions.begin(), from.actions.end());
  to->rewards.insert(to->rewards.end(), from.rewards.begin(), from.rewards.end());
  to->terminations.insert(to->terminations.end(), from.terminations.begin(), from.terminations.end());
  to->truncations.insert(to->truncations.end(), from.truncations.begin(), from.truncations.end());
}

// The generated dataset of the offline agents (the penalised lava moves
// included, D5-D8), at the run defaults of the layout; *step_actions is the
// actions a row spans (dataset.n_step), as `maorl dataset export` records it.
Status exhaustive_rows(const char* env, const GridWorldConfig& env_cfg, Arena& arena, Dataset* out, int64_t* step_actions) {
  RunConfig run;
  std::snprintf(run.run.env, sizeof(run.run.env), "%s", env);
  apply_layout_defaults(&run);
  const DatasetConfig cfg = dataset_config_from(run, true);
  *step_actions = cfg.n_step;
  MAORL_TRY(arena.init("suite exhaustive", dataset_plan_bytes(env_cfg.layout, cfg)));
  return generate_dataset(env_cfg, cfg, arena, out);
}

// One training step of the online run, as the engine's observer sees it.
struct StepRecord {
  float obs[kStateDim];
  float next_obs[kStateDim];
  int32_t action;
  float reward;
  bool terminal;
  bool truncated;
};

void record_step(void* context, const float* obs, int32_t action, float reward, const float* next_obs, bool terminal,
                 bool truncated) {
  StepRecord r;
  std::memcpy(r.obs, obs, sizeof(r.obs));
  std::memcpy(r.next_obs, next_obs, sizeof(r.next_obs));
  r.action = action;
  r.reward = reward;
  r.terminal = terminal;
  r.truncated = truncated;
  static_cast<std::vector<StepRecord>*>(context)->push_back(r);
}

// The last `capacity` steps as episodes: an episode ends where a step
// terminated or truncated; the first begins at the cut.
void episodes_from_steps(const std::vector<StepRecord>& steps, int64_t capacity, EpisodeStore* out) {
  *out = EpisodeStore();
  const size_t first = steps.size() > (size_t)capacity ? steps.size() - (size_t)capacity : 0;
  bool open = false;
  for (size_t i = first; i < steps.size(); ++i) {
    const StepRecord& s = steps[i];
    if (!open) out->observations.insert(out->observations.end(), s.obs, s.obs + kStateDim);
    out->observations.insert(out->observations.end(), s.next_obs, s.next_obs + kStateDim);
    out->actions.push_back(s.action);
    out->rewards.push_back((double)s.reward);
    out->terminations.push_back(s.terminal);
    // The last recorded step ends its episode too: the file holds no open episode.
    const bool last = i + 1 == steps.size();
    out->truncations.push_back(s.truncated || (last && !s.terminal));
    open = !(s.terminal || s.truncated || last);
    if (!open) out->offset.push_back((int64_t)out->actions.size());
  }
}

// Online DQN of seed 0 at the layout's defaults for kReplayRunEpisodes
// training episodes; the FIFO's last dqn.replay_capacity steps, one by one.
Status replay_episodes(const char* env, EpisodeStore* out) {
  RunConfig config;
  std::snprintf(config.run.env, sizeof(config.run.env), "%s", env);
  apply_layout_defaults(&config);
  std::snprintf(config.run.agent, sizeof(config.run.agent), "online");
  config.run.seed = (int64_t)kSuiteSeed;
  config.run.episodes = kReplayRunEpisodes;
  std::vector<StepRecord> steps;
  StepObserver observer;
  observer.observe = record_step;
  observer.context = &steps;
  std::unique_ptr<Engine> engine(new (std::nothrow) Engine());
  if (engine == nullptr) return Status::error("out of memory building the replay dataset's online run");
  MAORL_TRY(engine_init(config, true, engine.get()).with_context("the replay dataset's online run"));
  engine->step_observer = &observer;
  while (!engine_finished(*engine)) engine_step(*engine, nullptr);
  if (!engine->fault.is_ok()) return engine->fault;
  episodes_from_steps(steps, config.dqn.replay_capacity, out);
  return Status::ok();
}

MinariMetadata suite_metadata(const char* env, const char* name, const GridWorldConfig& env_cfg) {
  MinariMetadata metadata;
  metadata.dataset_id = dataset_suite_id(env, name);
  metadata.layout = env;
  metadata.max_episode_steps = env_cfg.max_steps;
  metadata.step_actions = 1;
  char algorithm[160];
  if (std::strcmp(name, "exhaustive") == 0) {
    std::snprintf(algorithm, sizeof(algorithm), "exhaustive");
  } else if (std::strcmp(name, "mixed") == 0) {
    std::snprintf(algorithm, sizeof(algorithm), "random (seed %llu) then expert (epsilon 0.1, seed %llu)",
                  (unsigned long long)kSuiteSeed, (unsigned long long)kSuiteSeed);
  } else if (std::strcmp(name, "replay") == 0) {
    std::snprintf(algorithm, sizeof(algorithm), "online DQN replay (seed %llu, %d training episodes)",
                  (unsigned long long)kSuiteSeed, kReplayRunEpisodes);
  } else {
    BehaviourPolicy policy = BehaviourPolicy::Random;
    parse_behaviour_policy(name, &policy);
    std::snprintf(algorithm, sizeof(algorithm), "%s (epsilon %g, seed %llu)", name, behaviour_default_epsilon(policy),
                  (unsigned long long)kSuiteSeed);
  }
  metadata.algorithm_name = algorithm;
  return metadata;
}

// The named dataset's episodes (and, for exhaustive, its rows' step span).
Status suite_episodes(const char* env, const char* name, const GridWorldConfig& env_cfg, EpisodeStore* out,
                      int64_t* step_actions) {
  *step_actions = 1;
  BehaviourPolicy policy = BehaviourPolicy::Random;
  if (parse_behaviour_policy(name, &policy)) return collect(env_cfg, policy, out);
  if (std::strcmp(name, "mixed") == 0) {
    EpisodeStore expert;
    MAORL_TRY(collect(env_cfg, BehaviourPolicy::Random, out));
    MAORL_TRY(collect(env_cfg, BehaviourPolicy::Expert, &expert));
    append_episodes(expert, out);
    return Status::ok();
  }
  if (std::strcmp(name, "replay") == 0) return replay_episodes(env, out);
  MAORL_ASSERT(std::strcmp(name, "exhaustive") == 0);
  Arena arena;
  Dataset rows;
  MAORL_TRY(exhaustive_rows(env, env_cfg, arena, &rows, step_actions));
  episodes_from_rows(rows, out);
  return Status::ok();
}

}  // namespace

Status dataset_suite_write(const char* env, const char* name, const std::string& folder) {
  if (!dataset_suite_has(name)) {
    return Status::error("'%s' is not a dataset of the suite; the names are: %s", name, dataset_suite_name_list().c_str());
  }
  const std::string file = folder + "/data/main_data.hdf5";
  if (path_exists(file)) return Status::error("'%s' already exists; the suite never replaces a dataset file", file.c_str());
  GridWorldConfig env_cfg;
  MAORL_TRY(suite_env(env, &env_cfg).with_context("--env %s", env));
  EpisodeStore episodes;
  int64_t step_actions = 1;
  MAORL_TRY(suite_episodes(env, name, env_cfg, &episodes, &step_actions));
  MinariMetadata metadata = suite_metadata(env, name, env_cfg);
  metadata.step_actions = step_actions;
  return minari_write(folder.c_str(), episodes, metadata);
}

Status dataset_suite_ensure(const char* env, const char* name, const std::string& suite, std::string* folder, bool* written) {
  *folder = dataset_suite_folder(suite.c_str(), env, name);
  *written = false;
  const std::string file = *folder + "/data/main_data.hdf5";
  if (!path_exists(file)) {
    MAORL_TRY(dataset_suite_write(env, name, *folder));
    *written = true;
    return Status::ok();
  }
  // The id is read from data/metadata.json (what Minari 0.5 reads): the
  // HDF5 reader skips string attributes on purpose (harness/io/minari.cpp).
  const std::string metadata_path = *folder + "/data/metadata.json";
  Json metadata;
  std::string id;
  if (!json_read_object_file(metadata_path, &metadata).is_ok() || !json_get_string(metadata, "dataset_id", &id)) {
    return Status::error("'%s' has no readable dataset_id in '%s', so it is not known to be the suite's %s dataset; move "
                         "it away or choose another dataset.suite", folder->c_str(), metadata_path.c_str(), name);
  }
  const std::string expected = dataset_suite_id(env, name);
  if (id != expected) {
    return Status::error("'%s' holds dataset '%s', not '%s'; move it away or choose another dataset.suite", file.c_str(),
                         id.c_str(), expected.c_str());
  }
  return Status::ok();
}

Status ensure_named_dataset(const RunConfig& config) {
  if (!dataset_name_is_file(config.dataset.name) || config.run.agent == std::string("online")) return Status::ok();
  std::string folder;
  bool written = false;
  MAORL_TRY(dataset_suite_ensure(config.run.env, config.dataset.name, config.dataset.suite, &folder, &written)
                .with_context("dataset.name = %s", config.dataset.name));
  if (written) std::fprintf(stderr, "maorl: wrote the %s dataset to %s\n", config.dataset.name, folder.c_str());
  return Status::ok();
}

namespace {

std::vector<std::string> split_list(const char* text) {
  std::vector<std::string> out;
  std::string item;
  for (const char* c = text;; ++c) {
    if (*c == ',' || *c == '\0') {
      if (!item.empty()) out.push_back(item);
      item.clear();
      if (*c == '\0') break;
    } else {
      item += *c;
    }
  }
  return out;
}

const char* const kSuiteUsage =
    "usage: maorl dataset suite [--envs v0,v1] [--names exhaustive,expert,medium,random,mixed,replay] --out DIR\n"
    "Writes DIR/gridworld-<layout>/<name>-v0 (Minari folders; docs/dataset_format.md \"The dataset suite\");\n"
    "datasets already there are checked and kept.\n";

}  // namespace

int cmd_dataset_suite(int argc, char** argv) {
  enum { kEnvs = 1000, kNames, kOut, kHelp };
  static const option kOptions[] = {{"envs", required_argument, nullptr, kEnvs},
                                    {"names", required_argument, nullptr, kNames},
                                    {"out", required_argument, nullptr, kOut},
                                    {"help", no_argument, nullptr, kHelp},
                                    {nullptr, 0, nullptr, 0}};
  std::vector<std::string> envs{"v0", "v1"};
  std::vector<std::string> names(kDatasetSuiteNames, kDatasetSuiteNames + 6);
  const char* out = nullptr;
  opterr = 0;
  optind = 1;
  for (int c; (c = getopt_long(argc, argv, "", kOptions, nullptr)) != -1;) {
    if (c == kEnvs) envs = split_list(optarg);
    if (c == kNames) names = split_list(optarg);
    if (c == kOut) out = optarg;
    if (c == kHelp) {
      std::fputs(kSuiteUsage, stdout);
      return 0;
    }
    if (c == '?') return cli_errorf(kExitUsage, "'maorl dataset suite' does not know the option '%s'", argv[optind - 1]);
  }
  if (optind < argc) return cli_errorf(kExitUsage, "'maorl dataset suite' takes no argument '%s'", argv[optind]);
  if (out == nullptr) return cli_errorf(kExitUsage, "'maorl dataset suite' needs --out DIR");
  if (envs.empty() || names.empty()) return cli_errorf(kExitUsage, "'maorl dataset suite': --envs and --names need a value");
  for (const std::string& name : names) {
    if (!dataset_suite_has(name.c_str())) {
      return cli_errorf(kExitUsage, "--names: '%s' is not a dataset of the suite; the names are: %s", name.c_str(),
                        dataset_suite_name_list().c_str());
    }
  }
  for (const std::string& env : envs) {
    for (const std::string& name : names) {
      std::string folder;
      bool written = false;
      const Status status = dataset_suite_ensure(env.c_str(), name.c_str(), out, &folder, &written);
      if (!status.is_ok()) return cli_error(kExitRuntime, status);
      std::fprintf(stderr, "maorl: %s %s\n", written ? "wrote" : "kept", folder.c_str());
    }
  }
  return 0;
}

}  // namespace maorl
