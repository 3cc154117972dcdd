// The cql and bcq learners (docs/baselines.md, docs/decisions.md D84). Per
// step, in the order of engine_step, for the cql and bcq agents (offline with
// these learners; under another sampler only the minibatch's source changes):
//   a ~ epsilon-greedy(Q)          (bcq: greedy over A_tau(s))     agent_greedy_action
//   s <- T_true(s, a)              pacing only, nothing is stored (as offline)
//   minibatch ~ U(dataset)         the naive offline sampling      agent_sample_minibatch
//   cql: one step of L_DQN + alpha R                                baselines_train_step
//   bcq: one Q step with targets over A_tau(s'), one BC step on (s, a)
#include "harness/agents/agents_baselines.h"

#include <cmath>
#include <cstring>
#include <new>

namespace maorl {

struct BaselineExtras {
  float cql_alpha = 0.0f;
  // bcq only
  bool has_bc = false;
  BcConfig bc_cfg;
  BcState bc;
  BcWorkspace bc_ws;
  float log_threshold = 0.0f;
  float* logits = nullptr;  // one state's logits, in the arena (Eigen's peeling depends on the address)
};

void baselines_extras_destroy(BaselineExtras* extras) { delete extras; }

BcConfig baselines_bc_config(const RunConfig& config, const DqnConfig& dqn) {
  BcConfig cfg;
  // G has the Q network's input, output and depth and its own width (bcq.hidden).
  cfg.net.input = dqn.net.input;
  cfg.net.output = dqn.net.output;
  cfg.net.hidden_layers = dqn.net.hidden_layers;
  for (int i = 0; i < kMlpMaxHiddenLayers; ++i) cfg.net.hidden[i] = i < dqn.net.hidden_layers ? config.bcq.hidden : 0;
  cfg.adam.lr = config.bcq.lr;
  cfg.batch_size = dqn.batch_size;
  cfg.beta = (float)config.bcq.beta;
  cfg.grad_clip_norm = dqn.grad_clip_norm;  // the DQN's clip (Appendix A.1), for the same step sizes
  return cfg;
}

static int64_t bc_bytes(const Engine& e) {
  const BcConfig cfg = baselines_bc_config(e.config, e.dqn_cfg);
  return BcState::plan_bytes(cfg) + bc_workspace_bytes(cfg) +
         align_up((int64_t)cfg.net.output * (int64_t)sizeof(float), kArenaAlignment);
}

Status baselines_plan(const Engine& e, MemoryPlan* plan) {
  // bcq's behaviour model lives in the model arena (it is one), after a learned
  // dynamics model when the agent has one; cql adds no memory.
  plan->add("model", e.learner == Learner::Bcq ? bc_bytes(e) : 0);
  return Status::ok();
}

Status baselines_init(Engine& e, bool fresh) {
  BaselineExtras* x = new (std::nothrow) BaselineExtras();
  if (x == nullptr) return Status::error("out of memory building the agent");
  e.extras.baselines = x;
  x->cql_alpha = (float)e.config.cql.alpha;
  if (e.learner != Learner::Bcq) return Status::ok();
  x->bc_cfg = baselines_bc_config(e.config, e.dqn_cfg);
  MAORL_TRY(bc_validate(x->bc_cfg));
  Arena& arena = e.arenas.model;
  MAORL_TRY(x->bc.allocate(arena, x->bc_cfg));
  MAORL_TRY(bc_workspace_init(x->bc_cfg, arena, &x->bc_ws));
  MAORL_TRY(arena.allocate(x->bc_cfg.net.output, &x->logits));
  x->log_threshold = bcq_log_threshold(e.config.bcq.threshold);
  x->has_bc = true;
  if (fresh) {
    // Its own stream: the Q network's initialisation (dqn.init) is the same as offline's.
    Rng init = Rng::from_stream((uint64_t)e.config.run.seed, "bcq.init");
    bc_init(x->bc_cfg, x->bc, init);
  }
  return Status::ok();
}

void baselines_tables(const Engine& e, StateTableList* list) {
  const BaselineExtras& x = *e.extras.baselines;
  if (x.has_bc) list->add(x.bc);
}

void baselines_tables(Engine& e, StateTableList* list) {
  BaselineExtras& x = *e.extras.baselines;
  if (x.has_bc) list->add(x.bc);
}

Status baselines_check_finite(const Engine& e) {
  const BaselineExtras& x = *e.extras.baselines;
  if (!x.has_bc) return Status::ok();
  for (int64_t i = 0; i < x.bc.params_count; ++i) {
    if (!std::isfinite(x.bc.params[i])) {
      return Status::error("behaviour-cloning weight %lld is not finite (component 'bcq')", (long long)i);
    }
  }
  return Status::ok();
}

DqnStepStats baselines_train_step(Engine& e, const DqnBatch& batch) {
  BaselineExtras& x = *e.extras.baselines;
  if (e.learner == Learner::Cql) return cql_train_step(e.dqn_cfg, x.cql_alpha, e.dqn, e.dqn_ws, batch);
  // A non-finite BC weight is found by the once-per-episode scan (baselines_check_finite).
  return bcq_train_step(e.dqn_cfg, e.dqn, e.dqn_ws, x.bc_cfg, x.bc, x.bc_ws, x.log_threshold, batch, nullptr);
}

int32_t baselines_bcq_greedy_action(Engine& e, const float* obs, const float* q) {
  BaselineExtras& x = *e.extras.baselines;
  mlp_forward(x.bc_cfg.net, x.bc.params, obs, 1, x.bc_ws.evaluate, x.logits);
  return bcq_constrained_argmax(q, x.logits, x.bc_cfg.net.output, x.log_threshold);
}

const BcState* baselines_bc_state(const Engine& e) {
  const BaselineExtras* x = e.extras.baselines;
  return x != nullptr && x->has_bc ? &x->bc : nullptr;
}

BcWorkspace* baselines_bc_workspace(Engine& e) {
  BaselineExtras* x = e.extras.baselines;
  return x != nullptr && x->has_bc ? &x->bc_ws : nullptr;
}

float baselines_bcq_log_threshold(const Engine& e) {
  const BaselineExtras* x = e.extras.baselines;
  return x != nullptr && x->has_bc ? x->log_threshold : 0.0f;
}

}  // namespace maorl
