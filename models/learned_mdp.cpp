#include "models/learned_mdp.h"

#include <cmath>

namespace maorl {

void learned_mdp_input(const float state[3], int32_t action, float out[4]) {
  out[0] = state[0];
  out[1] = state[1];
  out[2] = state[2];
  out[3] = (float)action;
}

void snap_state_to_lattice(float state[3]) {
  // The grid is 21 x 21 with the origin moved to its centre cell (10, 10).
  constexpr float kHalfGrid = 10.0f;
  for (int i = 0; i < 2; ++i) {
    state[i] = std::fmin(kHalfGrid, std::fmax(-kHalfGrid, std::nearbyint(state[i])));
  }
  const int32_t direction = (int32_t)std::nearbyint(state[2] + 1.0f);
  state[2] = (float)(((direction % 4) + 4) % 4 - 1);
}

bool learned_mdp_uncertain(const LearnedMdpConfig& cfg, double normalised_variance) {
  return normalised_variance > cfg.halt_threshold;  // Eq. 5.3: U(s, a) = sigma^2 > epsilon
}

HaltVerdict halt_verdict(const HaltEvidence& evidence, bool halt_unknown_states) {
  if (evidence.uncertain || evidence.entered_lava) return HaltVerdict::Halt;
  if (evidence.successor_known_terminal) return HaltVerdict::KnownTerminal;
  if (halt_unknown_states && !evidence.successor_known_start) return HaltVerdict::Halt;
  return HaltVerdict::NoHalt;
}

LearnedStep learned_mdp_step(const SngpConfig& sngp_cfg, const LearnedMdpConfig& cfg, const SngpState& sngp,
                             SngpWorkspace& ws, const float state[3], int32_t action) {
  MAORL_ASSERT(sngp_cfg.input_dim == 4 && sngp_cfg.output_dim == 3);
  // The input goes straight into the workspace's aligned minibatch buffer
  // (sngp_predict accepts it in place), so no stack array ever reaches Eigen
  // and the bits cannot depend on stack alignment (core/determinism.h).
  learned_mdp_input(state, action, ws.batch_input);
  float delta[3];
  LearnedStep step{};
  sngp_predict(sngp_cfg, sngp, ws, ws.batch_input, delta, &step.normalised_variance);
  // Eq. 5.2: an action U calls OOD HALTs where it stands.
  step.halt = learned_mdp_uncertain(cfg, step.normalised_variance);
  for (int i = 0; i < 3; ++i) step.next_state[i] = step.halt ? state[i] : state[i] + delta[i];
  if (!step.halt && cfg.snap_to_lattice) snap_state_to_lattice(step.next_state);
  step.reward = step.halt ? cfg.halt_penalty : 0.0;
  return step;
}

}  // namespace maorl
