#include "harness/agents_maorl.h"

namespace maorl {

// The learned-model agents are wired in once models/sngp and align/ land.
Status maorl_agents_plan(const Engine&, MemoryPlan* plan) {
  plan->add("model", 0);
  plan->add("align", 0);
  return Status::ok();
}
Status maorl_agents_init(Engine& e, bool) {
  return Status::error("agent '%s' is not available in this build yet; use --agent online or --agent offline",
                       agent_name(e.agent));
}
void maorl_agents_hash(const Engine&, Hasher&) {}
int maorl_agents_section_count(const Engine&) { return 0; }
Status maorl_agents_write_sections(const Engine&, SnapshotWriter&) { return Status::ok(); }
Status maorl_agents_read_sections(Engine&, const SnapshotReader&) { return Status::ok(); }
Status maorl_agents_after_restore(Engine&) { return Status::ok(); }
void maorl_begin_episode(Engine&, float*) {}
RolloutStep maorl_learned_step(Engine&, const float*, int32_t) { return RolloutStep{}; }
void maorl_store_transition(Engine&, const TransitionRecord&) {}
void maorl_note_halt(Engine&, const float*, int32_t, const float*) {}
bool maorl_sample_minibatch(Engine&) { return false; }
AgentDiagnostics maorl_end_episode(Engine&) { return AgentDiagnostics{}; }

}  // namespace maorl
