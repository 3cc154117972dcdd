#include "harness/cli/behaviour.h"

#include <algorithm>
#include <cstring>
#include <dirent.h>
#include <sys/stat.h>
#include <unistd.h>
#include <vector>

#include "core/rng.h"
#include "harness/engine/engine.h"
#include "models/dqn.h"

namespace maorl {

bool parse_behaviour_policy(const char* name, BehaviourPolicy* out) {
  if (std::strcmp(name, "random") == 0) {
    *out = BehaviourPolicy::Random;
  } else if (std::strcmp(name, "medium") == 0) {
    *out = BehaviourPolicy::Medium;
  } else if (std::strcmp(name, "expert") == 0) {
    *out = BehaviourPolicy::Expert;
  } else {
    return false;
  }
  return true;
}

const char* behaviour_policy_name(BehaviourPolicy policy) {
  switch (policy) {
    case BehaviourPolicy::Random: return "random";
    case BehaviourPolicy::Medium: return "medium";
    case BehaviourPolicy::Expert: return "expert";
    case BehaviourPolicy::Network: return "run";
  }
  return "?";
}

double behaviour_default_epsilon(BehaviourPolicy policy) {
  switch (policy) {
    case BehaviourPolicy::Random: return 1.0;
    case BehaviourPolicy::Medium: return 0.5;
    case BehaviourPolicy::Expert: return 0.1;
    case BehaviourPolicy::Network: return 0.0;
  }
  return 1.0;
}

static int32_t pose_index(int32_t x, int32_t y, int32_t dir) { return (y * kGridSize + x) * kNumDirections + dir; }

// Relaxation to a fixed point over all floor poses: a pose's distance is one
// more than the best successor's, the goal's successor counting 0 and lava
// never. 1,764 poses and at most that many sweeps; it converges in about
// the longest path's number of sweeps.
// Actions to the goal when `action` is taken at pose (x, y, dir) and the
// shortest path followed after it: 1 if it reaches the goal, kUnreachable if
// it ends elsewhere or its successor has no path yet.
static int32_t steps_via(const GridWorldConfig& env, const int32_t* distance, int32_t x, int32_t y, int32_t dir,
                         int32_t action) {
  const CellTransition t = gridworld_transition(env, x, y, dir, action);
  if (t.terminal) return t.reason == TerminalReason::Goal ? 1 : kUnreachable;
  const int32_t after = distance[pose_index(t.x, t.y, t.dir)];
  return after == kUnreachable ? kUnreachable : after + 1;
}

void shortest_path_distances(const GridWorldConfig& env, int32_t* distance) {
  for (int32_t i = 0; i < kGridCells * kNumDirections; ++i) distance[i] = kUnreachable;
  bool changed = true;
  while (changed) {
    changed = false;
    for (int32_t y = 0; y < kGridSize; ++y) {
      for (int32_t x = 0; x < kGridSize; ++x) {
        if (env.layout.at(x, y) != Cell::Floor) continue;
        for (int32_t dir = 0; dir < kNumDirections; ++dir) {
          int32_t best = kUnreachable;
          for (int32_t action = 0; action < kNumActions; ++action) {
            const int32_t via = steps_via(env, distance, x, y, dir, action);
            if (via != kUnreachable && (best == kUnreachable || via < best)) best = via;
          }
          int32_t& slot = distance[pose_index(x, y, dir)];
          if (best != slot) {
            slot = best;
            changed = true;
          }
        }
      }
    }
  }
}

int32_t shortest_path_action(const GridWorldConfig& env, const int32_t* distance, int32_t x, int32_t y, int32_t dir) {
  int32_t best_action = -1;
  int32_t best = kUnreachable;
  for (int32_t action = 0; action < kNumActions; ++action) {
    const int32_t via = steps_via(env, distance, x, y, dir, action);
    if (via != kUnreachable && (best == kUnreachable || via < best)) {
      best = via;
      best_action = action;
    }
  }
  return best_action;  // -1: no way to the goal from here
}

Status load_run_policy(const char* run_dir, SnapshotPolicy* out, std::string* snapshot_path) {
  struct stat info;
  if (::stat(run_dir, &info) != 0 || !S_ISDIR(info.st_mode)) {
    return Status::error("--policy run:%s: '%s' is not a folder (give a run folder written by 'maorl run --out')", run_dir, run_dir);
  }
  const std::string dir = run_dir;
  if (::access((dir + "/summary.json").c_str(), F_OK) != 0) {
    return Status::error("--policy run:%s: '%s' holds no finished run (no summary.json); finish it with 'maorl resume' first",
                         run_dir, run_dir);
  }
  // step_<12 digits>.snap, zero padded, so the last name is the last step
  // (a .snap.tmp left by a crash mid-write is not a snapshot).
  std::vector<std::string> names;
  if (DIR* listing = ::opendir((dir + "/snapshots").c_str())) {
    while (dirent* entry = ::readdir(listing)) {
      const std::string name = entry->d_name;
      if (name.size() == 22 && name.compare(0, 5, "step_") == 0 && name.compare(17, 5, ".snap") == 0) names.push_back(name);
    }
    ::closedir(listing);
  }
  if (names.empty()) return Status::error("--policy run:%s: '%s/snapshots' holds no snapshot (step_*.snap)", run_dir, run_dir);
  std::sort(names.begin(), names.end());
  *snapshot_path = dir + "/snapshots/" + names.back();
  return snapshot_load_policy(snapshot_path->c_str(), out).with_context("--policy run:%s", run_dir);
}

Status collect_episodes(const GridWorldConfig& env, const CollectConfig& config, EpisodeStore* out) {
  if (config.episodes < 1 || config.episodes > 1000000) {
    return Status::error("--episodes is %lld, but it must be between 1 and 1000000", (long long)config.episodes);
  }
  const double epsilon = config.epsilon < 0.0 ? behaviour_default_epsilon(config.policy) : config.epsilon;
  if (!(epsilon >= 0.0 && epsilon <= 1.0)) return Status::error("--epsilon is %g, but it must be in [0, 1]", epsilon);
  if ((int64_t)env.max_steps * config.episodes > kMinariStepsMax) {
    return Status::error("%lld episodes of up to %d steps may exceed %lld steps; ask for fewer episodes",
                         (long long)config.episodes, env.max_steps, (long long)kMinariStepsMax);
  }
  const bool network = config.policy == BehaviourPolicy::Network;
  if (network && config.network == nullptr) return Status::error("the run policy has no network loaded");
  std::vector<int32_t> distance((size_t)kGridCells * kNumDirections);
  shortest_path_distances(env, distance.data());
  if ((config.policy == BehaviourPolicy::Medium || config.policy == BehaviourPolicy::Expert) &&
      distance[pose_index(env.layout.start_x, env.layout.start_y, 0)] == kUnreachable) {
    return Status::error("the goal cannot be reached from the start without lava; the %s policy is undefined",
                         behaviour_policy_name(config.policy));
  }

  *out = EpisodeStore();
  Arena arena;
  MAORL_TRY(arena.init("collect env", GridWorldState::plan_bytes(env)));
  GridWorldState state;
  MAORL_TRY(state.allocate(arena, env));
  MAORL_ASSERT(arena.peak_is_budget());
  gridworld_seed(state, config.seed, "collect.env");
  Rng rng = Rng::from_stream(config.seed, "collect.policy");
  float obs[kStateDim];
  for (int64_t episode = 0; episode < config.episodes; ++episode) {
    gridworld_reset(env, state, obs);
    out->observations.insert(out->observations.end(), obs, obs + kStateDim);
    for (;;) {
      int32_t action = -1;
      // One draw decides explore/exploit, a second picks the random action,
      // for every policy, so the stream's use does not depend on the data.
      const double explore = rng.uniform_double();
      const int32_t random_action = rng.uniform_int(kNumActions);
      if (network && explore >= epsilon) {
        // The engine's greedy action on the observation the network saw in
        // training (engine_evaluate): argmax of the online Q-values.
        float q[kNumActions];
        SnapshotPolicy& p = *config.network;
        dqn_q_values(p.dqn_cfg, p.dqn.online, p.workspace, obs, q);
        action = argmax_action(q, kNumActions);
      } else if (config.policy != BehaviourPolicy::Random && explore >= epsilon) {
        action = shortest_path_action(env, distance.data(), state.x[0], state.y[0], state.dir[0]);
      }
      if (action < 0) action = random_action;
      const StepResult step = gridworld_step(env, state, action);
      out->observations.insert(out->observations.end(), step.obs, step.obs + kStateDim);
      std::memcpy(obs, step.obs, sizeof(obs));
      out->actions.push_back(action);
      out->rewards.push_back((double)step.reward);
      out->terminations.push_back(step.terminal);
      out->truncations.push_back(step.truncated);
      if (step.terminal || step.truncated) break;
    }
    out->offset.push_back((int64_t)out->actions.size());
  }
  return Status::ok();
}

}  // namespace maorl
