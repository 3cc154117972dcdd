// Behaviour-policy datasets (`maorl dataset collect`, docs/decisions.md D53):
// episodes of a fixed policy in the true GridWorld, recorded step by step,
// deterministic from the seed.
//
//   random  uniform over the three actions at every step;
//   expert  the shortest-path policy (fewest actions to the goal without
//           touching lava, by breadth-first search over the 1,764 poses),
//           epsilon-greedy with epsilon 0.1 by default;
//   medium  the same policy with epsilon 0.5 (every other action, on
//           average, uniformly random): a per-step mixture of expert and random.
//   run:DIR the online network of a finished run (its last snapshot), greedy
//           (argmax Q, the lowest action on ties, as the engine acts) unless
//           --epsilon makes it epsilon-greedy (docs/decisions.md, "Issue 13,
//           remainder").
#pragma once

#include <cstdint>
#include <string>

#include "core/status.h"
#include "env/gridworld.h"
#include "harness/io/minari.h"

namespace maorl {

enum class BehaviourPolicy : int32_t { Random = 0, Medium = 1, Expert = 2, Network = 3 };

struct SnapshotPolicy;  // harness/engine/engine.h

// "random", "medium", "expert"; false for any other name ("run:DIR" is
// parsed by the caller, which loads the network).
bool parse_behaviour_policy(const char* name, BehaviourPolicy* out);
const char* behaviour_policy_name(BehaviourPolicy policy);
// The epsilon a policy uses unless told otherwise (random: 1, network: 0).
double behaviour_default_epsilon(BehaviourPolicy policy);

struct CollectConfig {
  BehaviourPolicy policy = BehaviourPolicy::Random;
  double epsilon = -1.0;  // < 0: behaviour_default_epsilon(policy)
  int64_t episodes = 10;
  uint64_t seed = 0;
  // BehaviourPolicy::Network: the network that acts (not owned; its
  // workspace is scratch for the forward pass).
  SnapshotPolicy* network = nullptr;
};

// The last snapshot of a finished run folder (one with summary.json), loaded
// as a policy; every refusal names the folder.
Status load_run_policy(const char* run_dir, SnapshotPolicy* out, std::string* snapshot_path);

// Actions to the goal from each pose (index (y * kGridSize + x) * 4 + dir)
// under the true dynamics, never entering lava; -1 where the goal cannot be
// reached. The greedy action of the expert is the one whose successor has
// the fewest, the lowest action number on ties.
inline constexpr int32_t kUnreachable = -1;
void shortest_path_distances(const GridWorldConfig& env, int32_t* distance /* kGridCells * 4 */);
int32_t shortest_path_action(const GridWorldConfig& env, const int32_t* distance, int32_t x, int32_t y, int32_t dir);

// Records `episodes` episodes from the layout's start (random start direction
// from the stream "collect.env"; policy draws from "collect.policy").
Status collect_episodes(const GridWorldConfig& env, const CollectConfig& config, EpisodeStore* out);

}  // namespace maorl
