// The uncertainty-penalised learned MDP M = {T, U, k} (report Chapter 5,
// Eq. 5.2 and 5.3) built on a trained SNGP dynamics model:
//   T(s, a) = s + delta(s, a)                 (optionally snapped to the lattice)
//   U(s, a) = normalised variance(s, a) > epsilon
//   a step with U(s, a) true is a terminal HALT transition with reward k.
// Apart from HALT the MDP is reward-free: gradalign takes rewards from the
// dataset (§5.1); mborl adds its own SNGP reward model.
#pragma once

#include <cstdint>

#include "models/sngp.h"

namespace maorl {

struct LearnedMdpConfig {
  // Epsilon of Eq. 5.3: 0.5 on GridWorld-v0 (Figure 5.5), 0.4 on v1 (Figure 5.4).
  double halt_threshold = 0.5;
  // Round (x, y) to integers and the direction to one of the four lattice
  // directions, so the learned MDP visits the same states as the dataset.
  bool snap_to_lattice = true;
  // Reward k of a HALT transition. The default equals the small-mode lava
  // reward (Appendix C, Figure C.2), the penalty the naive offline baseline sees for the
  // same OOD moves, so both agents are punished on one scale.
  double halt_penalty = -1.764;
};

struct LearnedStep {
  float next_state[3];  // s + delta (snapped if configured); equals s on HALT
  bool halt;            // U(s, a) was true (learned_mdp_uncertain): terminal HALT transition
  double reward;        // halt_penalty on HALT, otherwise 0 (the MDP is reward-free)
  double normalised_variance;
};

// The SNGP input for a state vector (x - 10, y - 10, dir - 1) and an action
// 0 (left), 1 (right), 2 (forward): the three state numbers, then the action
// as a number.
void learned_mdp_input(const float state[3], int32_t action, float out[4]);

// Rounds x and y to the nearest integer inside the 21 x 21 grid
// ([-10, 10] after the offset) and the direction to the nearest integer
// direction, wrapped into 0..3 (so a prediction of 3.6 for dir becomes 0),
// stored as dir - 1.
void snap_state_to_lattice(float state[3]);

// U(s, a) of Eq. 5.3: the SNGP's normalised variance at (s, a) is above
// epsilon (sngp.halt_threshold).
bool learned_mdp_uncertain(const LearnedMdpConfig& cfg, double normalised_variance);

// What a MAORL rollout step found out, for the HALT rule. The neutral values
// are those of a step that knows nothing against going on.
struct HaltEvidence {
  // U(s, a) was true (learned_mdp_uncertain). Never in the true MDP.
  bool uncertain = false;
  // The true-MDP variants (§4.2.2, §6.1.5): the step entered lava, a
  // transition the MAORL dataset never contains.
  bool entered_lava = false;
  // What the data says of the successor s' in the learned MDP (in the true
  // MDP the environment decides termination and these keep their neutral
  // values): s' is a lattice state some dataset transition starts from; s'
  // is a lattice state some dataset transition ends in with done = 1.
  bool successor_known_start = true;
  bool successor_known_terminal = false;
};

enum class HaltVerdict : uint8_t {
  NoHalt,         // the step stands as the MDP produced it
  KnownTerminal,  // the data says s' is terminal: the episode ends there as in the data
  Halt,           // a terminal HALT transition with reward k (Eq. 5.2)
};

// The HALT rule of every MAORL agent, whole, in one place (Eq. 5.2 and 5.3,
// docs/decisions.md D33): U true -> HALT; a step into lava -> HALT; a known
// terminal s' ends the episode; with halt_unknown_states
// (sngp.halt_unknown_states) an s' the data never starts from -> HALT.
HaltVerdict halt_verdict(const HaltEvidence& evidence, bool halt_unknown_states);

// One step of M from `state` with `action`: T, and U alone (the data's part
// of the rule needs the dataset, harness/agents/learned_model.cpp). No
// allocation.
LearnedStep learned_mdp_step(const SngpConfig& sngp_cfg, const LearnedMdpConfig& cfg, const SngpState& sngp,
                             SngpWorkspace& ws, const float state[3], int32_t action);

}  // namespace maorl
