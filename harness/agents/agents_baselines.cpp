// The cql and bcq learners (docs/baselines.md, docs/decisions.md D84). Per
// step, in the order of engine_step, for the cql and bcq agents (offline with
// these learners; under another sampler only the minibatch's source changes):
//   a ~ epsilon-greedy(Q)          (bcq: greedy over A_tau(s))     agent_greedy_action
//   s <- T_true(s, a)              pacing only, nothing is stored (as offline)
//   minibatch ~ U(dataset)         the naive offline sampling      agent_sample_minibatch
//   cql: one step of L_DQN + alpha R                                baselines_train_step
//   bcq: one Q step with targets over A_tau(s'), one BC step on (s, a)
#include "harness/agents/agents_baselines.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <new>
#include <vector>

namespace maorl {

struct BaselineExtras {
  float cql_alpha = 0.0f;
  // cql.states other than all (D86): per pose (cell * 4 + direction), the
  // weight of the regulariser on a row starting there (derived from the
  // dataset at init, so not state); and the minibatch's row weights (scratch).
  float* pose_weight = nullptr;
  float* row_weight = nullptr;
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

static bool cql_weighs_rows(const Engine& e) {
  return e.learner == Learner::Cql && std::strcmp(e.config.cql.states, "all") != 0;
}

// The pose table and row weights of a weighted regulariser, in allocation
// order; the plan calls it with a null arena (D48).
static Status carve_cql_weights(const Engine& e, Arena* arena, BaselineExtras* x, int64_t* bytes) {
  MAORL_TRY(carve(arena, (int64_t)kGridCells * kNumDirections, &x->pose_weight, bytes));
  return carve(arena, e.dqn_cfg.batch_size, &x->row_weight, bytes);
}

// The pose (cell * 4 + direction) a state stands at; -1 off the grid.
static int64_t pose_of(const float* state) {
  const int32_t cell = state_cell_index(state);
  const int32_t dir = (int32_t)std::lround((double)state[2]) + 1;
  if (cell < 0 || dir < 0 || dir >= kNumDirections) return -1;
  return (int64_t)cell * kNumDirections + dir;
}

// The regulariser's weight per pose from the dataset's actions there (D86):
// missing_actions, 1 unless the dataset holds every action at the pose;
// action_entropy, 1 - H(pi_D(.|s)) / log |A|, from 1 where the data always
// takes one action to 0 where it takes every action equally often. A pose
// the dataset never starts a row at gets 1 in both.
static void fill_pose_weights(const Dataset& d, bool entropy, float* pose_weight) {
  const int64_t poses = (int64_t)kGridCells * kNumDirections;
  std::vector<int64_t> counts((size_t)(poses * kNumActions), 0);
  for (int64_t i = 0; i < d.count; ++i) {
    const int64_t pose = pose_of(d.state + 3 * i);
    if (pose >= 0) counts[(size_t)(pose * kNumActions + d.action[i])] += 1;
  }
  for (int64_t p = 0; p < poses; ++p) {
    const int64_t* c = counts.data() + p * kNumActions;
    int64_t total = 0, seen = 0;
    for (int32_t a = 0; a < kNumActions; ++a) {
      total += c[a];
      seen += c[a] > 0 ? 1 : 0;
    }
    if (!entropy || total == 0) {
      pose_weight[p] = seen == kNumActions ? 0.0f : 1.0f;
      continue;
    }
    double h = 0.0;
    for (int32_t a = 0; a < kNumActions; ++a) {
      const double q = (double)c[a] / (double)total;
      if (q > 0.0) h -= q * std::log(q);
    }
    pose_weight[p] = (float)std::max(0.0, 1.0 - h / std::log((double)kNumActions));
  }
}

Status baselines_plan(const Engine& e, MemoryPlan* plan) {
  // bcq's behaviour model lives in the model arena (it is one), after a learned
  // dynamics model when the agent has one; cql adds only its row weights.
  int64_t cql_bytes = 0;
  BaselineExtras layout;
  if (cql_weighs_rows(e)) MAORL_TRY(carve_cql_weights(e, nullptr, &layout, &cql_bytes));
  plan->add("model", e.learner == Learner::Bcq ? bc_bytes(e) : cql_bytes);
  return Status::ok();
}

Status baselines_init(Engine& e, bool fresh) {
  BaselineExtras* x = new (std::nothrow) BaselineExtras();
  if (x == nullptr) return Status::error("out of memory building the agent");
  e.extras.baselines = x;
  x->cql_alpha = (float)e.config.cql.alpha;
  if (cql_weighs_rows(e)) {
    int64_t bytes = 0;
    MAORL_TRY(carve_cql_weights(e, &e.arenas.model, x, &bytes));
    fill_pose_weights(e.dataset, std::strcmp(e.config.cql.states, "action_entropy") == 0, x->pose_weight);
  }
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

// A row's weight is its pose's (D86); 1 for a state off the grid.
static void fill_row_weights(const BaselineExtras& x, const DqnBatch& batch) {
  for (int32_t i = 0; i < batch.size; ++i) {
    const int64_t pose = pose_of(batch.state + 3 * i);
    x.row_weight[i] = pose >= 0 ? x.pose_weight[pose] : 1.0f;
  }
}

DqnStepStats baselines_train_step(Engine& e, const DqnBatch& batch) {
  BaselineExtras& x = *e.extras.baselines;
  if (e.learner == Learner::Cql) {
    if (x.row_weight == nullptr) return cql_train_step(e.dqn_cfg, x.cql_alpha, e.dqn, e.dqn_ws, batch);
    fill_row_weights(x, batch);
    return cql_train_step(e.dqn_cfg, x.cql_alpha, e.dqn, e.dqn_ws, batch, x.row_weight);
  }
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

const float* baselines_cql_pose_weights(const Engine& e) {
  const BaselineExtras* x = e.extras.baselines;
  return x != nullptr ? x->pose_weight : nullptr;
}

float baselines_bcq_log_threshold(const Engine& e) {
  const BaselineExtras* x = e.extras.baselines;
  return x != nullptr && x->has_bc ? x->log_threshold : 0.0f;
}

}  // namespace maorl
