// gradalign (Algorithm 2 + 4 + 5), nsa (Algorithm 3) and mborl (§6.1.4).
//
// Per step, in the order of Algorithm 2:
//   a ~ epsilon-greedy(Q)                                  (engine_step)
//   if U(s, a): incorporate (s, a, k, HALT)  (Algorithm 5)  maorl_note_halt
//   else s <- T(s, a)                                      maorl_learned_step
//   update pi_beta towards the rollout's visitation         maorl_store_transition + maorl_sample_minibatch
//   sample a minibatch from pi_beta over the REAL dataset   maorl_sample_minibatch
//   one Double-DQN step                                     (engine_step)
#include "harness/agents/agents_maorl.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <new>
#include <vector>

#include "align/aligner.h"
#include "align/nsa.h"
#include "harness/agents/learned_model.h"

namespace maorl {

struct MaorlStateConfig {
  int32_t unused = 0;
};
#define MAORL_MAORL_STATE(X)    \
  X(int64_t, halts_episode, 1)  \
  X(int64_t, halts_total, 1)
MAORL_DECLARE_STATE(MaorlState, MaorlStateConfig, MAORL_MAORL_STATE)

struct MaorlExtras {
  LearnedModel model;
  bool has_model = false;
  MaorlState state;
  // gradalign
  AlignConfig align_cfg;
  AlignPlan align_plan;
  Aligner aligner;
  bool has_aligner = false;
  // nsa
  NsaConfig nsa_cfg;
  NsaPlan nsa_plan;
  Nsa nsa;
  bool has_nsa = false;
  // both: the dataset as [s, a, s'] rows, and which rows end on the goal
  float* dataset_rows = nullptr;
  uint8_t* goal_row = nullptr;
  float* row = nullptr;  // aligned scratch: one transition row
  // gradalign on a dataset with identical rows (issue 13, D77): the aligner
  // holds each distinct row once, in order of its first copy, with its
  // count; dataset_rows and goal_row are then indexed by distinct row.
  // Null when every row is distinct (the aligner then sees the dataset as is).
  int64_t distinct_count = 0;      // rows the aligner holds
  int32_t* row_counts = nullptr;   // copies of each distinct row
  int32_t* first_copy = nullptr;   // the dataset row a distinct row's draws report
};

void maorl_extras_destroy(MaorlExtras* extras) { delete extras; }

static MaorlExtras& extras_of(Engine& e) { return *e.extras.maorl; }
static const MaorlExtras& extras_of(const Engine& e) { return *e.extras.maorl; }

static void transition_row(const float state[3], int32_t action, const float next_state[3], float out[7]) {
  out[0] = state[0];
  out[1] = state[1];
  out[2] = state[2];
  out[3] = (float)action;
  out[4] = next_state[0];
  out[5] = next_state[1];
  out[6] = next_state[2];
}

static void fill_dataset_rows(const Dataset& d, float* rows) {
  for (int64_t i = 0; i < d.count; ++i) transition_row(d.state + 3 * i, d.action[i], d.next_state + 3 * i, rows + 7 * i);
}

AlignConfig align_config_from(const RunConfig& c, int64_t dataset_rows) {
  AlignConfig a;
  a.dataset_rows = dataset_rows;
  a.ood_capacity = c.align.ood_capacity;
  a.ring_capacity = c.align.ring_capacity;
  a.lengthscale = c.align.lengthscale;
  a.truncation = c.align.truncation;
  a.iterations = c.align.iterations;
  a.tolerance = c.align.tolerance;
  a.reward_boost = c.align.reward_boost;
  a.gamma_dup = c.align.gamma_dup;
  a.optimizer = std::strcmp(c.align.optimizer, "pgd") == 0     ? AlignOptimizer::kPgd
                : std::strcmp(c.align.optimizer, "solve") == 0 ? AlignOptimizer::kSolve
                                                                : AlignOptimizer::kAdam;
  a.solve_iterations_max = c.align.solve_iterations_max;
  a.rollout_mass_match = std::strcmp(c.align.rollout_mass, "match") == 0;
  a.priority_floor = c.align.priority_floor;
  return a;
}

NsaConfig nsa_config_from(const RunConfig& c, int64_t dataset_rows) {
  NsaConfig n;
  n.dataset_rows = dataset_rows;
  n.queue_capacity = c.nsa.queue_capacity;
  n.tolerance = c.nsa.tolerance;
  return n;
}

// The align arena's own buffers ahead of the aligner's, in allocation order:
// the row scratch and, for the aligners, the dataset as [s, a, s'] rows and
// its goal flags. The plan calls it with a null arena (docs/decisions.md D48).
static Status carve_maorl_buffers(int64_t dataset_rows, Arena* arena, MaorlExtras* x, int64_t* bytes) {
  *bytes += MaorlState::plan_bytes(MaorlStateConfig{});
  if (arena != nullptr) MAORL_TRY(x->state.allocate(*arena, MaorlStateConfig{}));
  MAORL_TRY(carve(arena, 7, &x->row, bytes));
  if (dataset_rows == 0) return Status::ok();
  MAORL_TRY(carve(arena, dataset_rows * 7, &x->dataset_rows, bytes));
  return carve(arena, dataset_rows, &x->goal_row, bytes);
}

static bool has_aligner_family(AgentKind agent) { return agent == AgentKind::GradAlign || agent == AgentKind::Nsa; }

// Two dataset rows are copies when every field a minibatch reads is the
// same bit for bit (state, action, reward, next state, done, steps, end
// reason): then the aligner's rows are equal (so are their priorities,
// D77) and a draw of either fills the same minibatch entry.
static int compare_dataset_rows(const Dataset& d, int64_t i, int64_t j) {
  int c = std::memcmp(d.state + 3 * i, d.state + 3 * j, 3 * sizeof(float));
  if (c == 0) c = std::memcmp(d.next_state + 3 * i, d.next_state + 3 * j, 3 * sizeof(float));
  if (c == 0) c = std::memcmp(&d.action[i], &d.action[j], sizeof(int32_t));
  if (c == 0) c = std::memcmp(&d.reward[i], &d.reward[j], sizeof(float));
  if (c == 0) c = std::memcmp(&d.steps[i], &d.steps[j], sizeof(int32_t));
  if (c == 0) c = (int)d.done[i] - (int)d.done[j];
  if (c == 0) c = (int)d.end_reason[i] - (int)d.end_reason[j];
  return c;
}

// The distinct rows of the dataset in order of first copy: first_copy[j] is
// the first dataset row of the j-th distinct row, counts[j] its copies, and
// the return value their number (== d.count without duplicates). Heap
// temporaries: it runs once, at plan and at init. The order is a total one
// (content, then index), so the result is the same on every machine.
static int64_t distinct_rows(const Dataset& d, std::vector<int32_t>* first_copy, std::vector<int32_t>* counts) {
  const int64_t m = d.count;
  std::vector<int32_t> order((size_t)m);
  for (int64_t i = 0; i < m; ++i) order[(size_t)i] = (int32_t)i;
  std::sort(order.begin(), order.end(), [&](int32_t l, int32_t r) {
    const int c = compare_dataset_rows(d, l, r);
    return c != 0 ? c < 0 : l < r;
  });
  std::vector<int32_t> representative((size_t)m);  // the first copy of each row
  for (int64_t k = 0; k < m; ++k) {
    const int32_t i = order[(size_t)k];
    const bool same = k > 0 && compare_dataset_rows(d, order[(size_t)k - 1], i) == 0;
    representative[(size_t)i] = same ? representative[(size_t)order[(size_t)k - 1]] : i;
  }
  std::vector<int32_t>& distinct_of = order;  // reused: dataset row -> distinct row
  first_copy->clear();
  counts->clear();
  for (int64_t i = 0; i < m; ++i) {
    if (representative[(size_t)i] == i) {
      distinct_of[(size_t)i] = (int32_t)first_copy->size();
      first_copy->push_back((int32_t)i);
      counts->push_back(0);
    }
    ++(*counts)[(size_t)distinct_of[(size_t)representative[(size_t)i]]];
  }
  return (int64_t)first_copy->size();
}

// The aligner's rows reduced to the distinct ones, in place: row j becomes
// the row of its first copy (first_copy[j] >= j, so nothing is overwritten
// before it is read).
static void keep_first_copies(float* rows, const std::vector<int32_t>& first_copy) {
  for (size_t j = 0; j < first_copy.size(); ++j) {
    std::memmove(rows + kTransitionWidth * (int64_t)j, rows + kTransitionWidth * (int64_t)first_copy[j],
                 kTransitionWidth * sizeof(float));
  }
}

// The plan needs the dataset (the aligner's K_YY size depends on the data),
// so planning generates it into a temporary arena.
Status maorl_agents_plan(const Engine& e, MemoryPlan* plan) {
  const bool reward_model = e.agent == AgentKind::Mborl;
  plan->add("model", e.uses_learned_mdp ? learned_model_plan_bytes(e.config, e.model_data_rows, reward_model) : 0);
  int64_t align_bytes = 0;
  MaorlExtras layout;
  if (has_aligner_family(e.agent)) {
    Arena temp;
    const int64_t bound = e.dataset_file_rows >= 0 ? e.dataset_file_rows : dataset_capacity_bound(e.env_cfg.layout, e.dataset_cfg);
    int64_t temp_bytes = agents_dataset_plan_bytes(e);
    float* rows = nullptr;
    (void)carve(nullptr, bound * 7, &rows, &temp_bytes);
    MAORL_TRY(temp.init("plan", temp_bytes));
    Dataset d;
    MAORL_TRY(agents_load_dataset(e, temp, &d));
    MAORL_TRY(temp.allocate(d.count * 7, &rows));
    fill_dataset_rows(d, rows);
    MAORL_TRY(carve_maorl_buffers(d.count, nullptr, &layout, &align_bytes));
    if (e.agent == AgentKind::GradAlign) {
      std::vector<int32_t> first_copy, counts;
      const int64_t distinct = distinct_rows(d, &first_copy, &counts);
      AlignConfig config = align_config_from(e.config, distinct);
      if (distinct < d.count) {
        // The distinct rows with their counts (D77), as init will build them.
        keep_first_copies(rows, first_copy);
        config.row_counts = counts.data();
        align_bytes += align_up(2 * distinct * (int64_t)sizeof(int32_t), kArenaAlignment);  // counts, first copies
      }
      AlignPlan p;
      MAORL_TRY(aligner_plan(config, rows, &p));
      align_bytes += p.total_bytes;
    } else {
      NsaPlan p;
      MAORL_TRY(nsa_plan(nsa_config_from(e.config, d.count), rows, &p));
      align_bytes += p.total_bytes;
    }
  } else {
    MAORL_TRY(carve_maorl_buffers(0, nullptr, &layout, &align_bytes));
  }
  plan->add("align", align_bytes);
  return Status::ok();
}

// §6.1.5 "prefilling OOD transitions": the transitions into lava that the
// MAORL dataset lacks, entered as penalised OOD rows before training.
static Status prefill_ood(Engine& e, MaorlExtras& x) {
  DatasetConfig with_lava = e.dataset_cfg;
  with_lava.include_lava_actions = true;
  Arena temp;
  MAORL_TRY(temp.init("prefill", dataset_plan_bytes(e.env_cfg.layout, with_lava)));
  Dataset d;
  MAORL_TRY(generate_dataset(e.env_cfg, with_lava, temp, &d));
  for (int64_t i = 0; i < d.count; ++i) {
    if (d.end_reason[i] != (uint8_t)TerminalReason::Lava) continue;
    transition_row(d.state + 3 * i, d.action[i], d.next_state + 3 * i, x.row);
    bool inserted = false;
    if (x.has_aligner) {
      MAORL_TRY(aligner_add_ood(x.aligner, x.row, &inserted));
    } else if (x.has_nsa) {
      nsa_push_synthetic(x.nsa, x.row, (float)e.config.sngp.halt_penalty);
    }
  }
  return Status::ok();
}

// gradalign's dataset rows and goal flags reduced to the distinct rows with
// their counts (D77), in place (first_copy[j] >= j), when there are copies.
static Status collapse_copies(const Engine& e, Arena& arena, MaorlExtras* x) {
  std::vector<int32_t> first_copy, counts;
  x->distinct_count = distinct_rows(e.dataset, &first_copy, &counts);
  if (x->distinct_count == e.dataset.count) return Status::ok();
  MAORL_TRY(arena.allocate(2 * x->distinct_count, &x->row_counts));
  x->first_copy = x->row_counts + x->distinct_count;
  keep_first_copies(x->dataset_rows, first_copy);
  for (int64_t j = 0; j < x->distinct_count; ++j) {
    const int64_t i = first_copy[(size_t)j];
    x->row_counts[j] = counts[(size_t)j];
    x->first_copy[j] = (int32_t)i;
    x->goal_row[j] = x->goal_row[i];
  }
  return Status::ok();
}

Status maorl_agents_init(Engine& e, bool fresh) {
  MaorlExtras* x = new (std::nothrow) MaorlExtras();
  if (x == nullptr) return Status::error("out of memory building the agent");
  e.extras.maorl = x;
  Arena& arena = e.arenas.align;
  int64_t own_bytes = 0;
  MAORL_TRY(carve_maorl_buffers(has_aligner_family(e.agent) ? e.dataset.count : 0, &arena, x, &own_bytes));
  if (e.uses_learned_mdp) {
    const bool reward_model = e.agent == AgentKind::Mborl;
    const bool load = e.config.sngp.model_path[0] != '\0';
    // A model file, when named, wins over the cache (it is the run's identity: sngp.model_path is hashed).
    const bool cached = !load && e.config.sngp.model_cache[0] != '\0';
    {
      RunPhaseScope phase(e.phase_hook, RunPhase::kSngpFit);
      MAORL_TRY(learned_model_init(e.config, e.env_cfg, e.model_data_rows, reward_model, fresh && !load && !cached,
                                   e.arenas.model, &x->model));
      if (fresh && load) MAORL_TRY(learned_model_load(x->model, e.config, e.config.sngp.model_path));
      if (fresh && cached) MAORL_TRY(learned_model_fit_cached(e.config, e.config.sngp.model_cache, &x->model));
      if (!fresh) x->model.source = ModelSource::Snapshot;
    }
    if (fresh) {
      // A resumed engine builds it in maorl_agents_after_restore, from the restored model.
      RunPhaseScope phase(e.phase_hook, RunPhase::kModelTable);
      learned_model_build_table(x->model);
    }
    x->has_model = true;
  }
  if (has_aligner_family(e.agent)) {
    const int64_t m = e.dataset.count;
    fill_dataset_rows(e.dataset, x->dataset_rows);
    for (int64_t i = 0; i < m; ++i) x->goal_row[i] = e.dataset.end_reason[i] == (uint8_t)TerminalReason::Goal;
    if (e.agent == AgentKind::GradAlign) {
      RunPhaseScope phase(e.phase_hook, RunPhase::kAlignerInit);
      MAORL_TRY(collapse_copies(e, arena, x));
      x->align_cfg = align_config_from(e.config, x->distinct_count);
      x->align_cfg.row_counts = x->row_counts;
      MAORL_TRY(aligner_plan(x->align_cfg, x->dataset_rows, &x->align_plan));
      MAORL_TRY(aligner_init(x->align_cfg, x->align_plan, x->dataset_rows, arena, &x->aligner));
      x->has_aligner = true;
    } else {
      RunPhaseScope phase(e.phase_hook, RunPhase::kAlignerInit);
      x->nsa_cfg = nsa_config_from(e.config, m);
      MAORL_TRY(nsa_plan(x->nsa_cfg, x->dataset_rows, &x->nsa_plan));
      MAORL_TRY(nsa_init(x->nsa_cfg, x->nsa_plan, x->dataset_rows, arena, &x->nsa));
      x->has_nsa = true;
    }
    if (fresh && e.config.align.prefill_ood) {
      RunPhaseScope prefill(e.phase_hook, RunPhase::kPrefill);
      MAORL_TRY(prefill_ood(e, *x));
    }
  }
  return Status::ok();
}

// The maorl family's state tables, in hash and snapshot order: the one list
// that hash, write, read and the coverage check walk (docs/decisions.md D48).
// `Extras` is MaorlExtras or const MaorlExtras.
template <typename Extras>
static void list_maorl_tables(Extras& x, StateTableList* list) {
  list->add(x.state);
  if (x.has_model) {
    list->add(x.model.dynamics, "SngpDynamics");
    if (x.model.has_reward_model) list->add(x.model.reward, "SngpReward");
  }
  if (x.has_aligner) list->add(x.aligner.state);
  if (x.has_nsa) list->add(x.nsa.state);
}

void maorl_agents_tables(const Engine& e, StateTableList* list) { list_maorl_tables(extras_of(e), list); }
void maorl_agents_tables(Engine& e, StateTableList* list) { list_maorl_tables(extras_of(e), list); }

Status maorl_agents_after_restore(Engine& e) {
  MaorlExtras& x = extras_of(e);
  if (x.has_aligner) MAORL_TRY(aligner_after_restore(x.aligner));
  // The SNGP state came from the snapshot: tabulate that model (the table
  // is derived data, never snapshotted).
  if (x.has_model) learned_model_build_table(x.model);
  return Status::ok();
}

void maorl_begin_episode(Engine& e, float*) { extras_of(e).state.halts_episode[0] = 0; }

RolloutStep maorl_learned_step(Engine& e, const float obs[3], int32_t action) {
  MaorlExtras& x = extras_of(e);
  const ModelStep m = learned_model_step(x.model, obs, action);
  RolloutStep out;
  std::memcpy(out.next_state, m.next_state, sizeof(out.next_state));
  out.reward = m.reward;
  out.terminal = m.terminal;
  out.halt = m.halt;
  out.reason = m.reason;
  return out;
}

// In the true-MDP variants (§4.2.2, §6.1.5) a step into lava is the OOD
// event: the MAORL dataset has no lava transitions, so the HALT rule
// (halt_verdict) makes it a penalised HALT exactly like a learned-MDP OOD
// action. Only gradalign and nsa judge true steps by that rule.
RolloutStep maorl_true_step_as_halt(Engine& e, RolloutStep step) {
  if (e.agent != AgentKind::GradAlign && e.agent != AgentKind::Nsa) return step;
  HaltEvidence evidence;
  evidence.entered_lava = step.reason == TerminalReason::Lava;
  if (halt_verdict(evidence, e.config.sngp.halt_unknown_states) == HaltVerdict::Halt) {
    step.halt = true;
    step.reason = TerminalReason::Halt;
    step.reward = (float)e.config.sngp.halt_penalty;
  }
  return step;
}

void maorl_store_transition(Engine& e, const TransitionRecord& t) {
  MaorlExtras& x = extras_of(e);
  transition_row(t.state, t.action, t.next_state, x.row);
  if (x.has_aligner) {
    // A row of X with weight p_pi (boosted when rewarding, §4.3.7); its
    // kernel row K(x, Y) is computed once here and the linear term
    // K_XY^T p_pi updated incrementally (§4.3.6).
    aligner_push_rollout(x.aligner, x.row, aligner_rollout_weight(x.align_cfg, (double)t.reward));
  } else if (x.has_nsa) {
    nsa_update(x.nsa, x.row);  // Algorithm 3: find within tolerance, enqueue the real matches
  }
}

void maorl_note_halt(Engine& e, const float state[3], int32_t action, const float next_state[3]) {
  MaorlExtras& x = extras_of(e);
  x.state.halts_episode[0] += 1;
  x.state.halts_total[0] += 1;
  transition_row(state, action, next_state, x.row);
  if (x.has_aligner) {
    bool inserted = false;
    // Algorithm 5: appended with priority 0 unless a near-duplicate is stored.
    // A full OOD store is an operating limit of this configuration, not a
    // programmer error: the run stops with the key to raise and keeps its
    // last snapshot (the driver reports e.fault).
    const Status status = aligner_add_ood(x.aligner, x.row, &inserted);
    if (!status.is_ok() && e.fault.is_ok()) {
      e.fault = Status::error("at step %lld (episode %lld): %s", (long long)e.run.global_step[0],
                              (long long)e.run.episode[0] + 1, status.message());
    }
  } else if (x.has_nsa) {
    nsa_push_synthetic(x.nsa, x.row, (float)e.config.sngp.halt_penalty);  // §4.2.1
  }
}

static void copy_ood_row(const Engine& e, const float* row, MinibatchBuffers& b, int32_t i, int64_t index) {
  std::memcpy(b.state + 3 * i, row, 3 * sizeof(float));
  b.action[i] = (int32_t)row[3];
  b.reward[i] = (float)e.config.sngp.halt_penalty;
  std::memcpy(b.next_state + 3 * i, row + 4, 3 * sizeof(float));
  b.done[i] = 1;
  b.discount[i] = (float)e.dqn_cfg.gamma;
  b.index[i] = index;
}

bool maorl_sample_minibatch(Engine& e) {
  MaorlExtras& x = extras_of(e);
  const int32_t batch = e.dqn_cfg.batch_size;
  Rng rng;
  std::memcpy(rng.s, e.run.rng_minibatch, sizeof(rng.s));
  bool sampled = false;
  if (x.has_aligner) {
    Aligner& a = x.aligner;
    // Algorithm 4: realign p by projected gradient descent (warm-started
    // from the previous optimum), then draw from Categorical(p); with
    // align.every = k only on every k-th step of the run (D87: the rollout
    // rows still enter at every step, only the optimisation waits).
    const bool realign = e.config.align.every == 1 || e.run.global_step[0] % e.config.align.every == 0;
    if (a.state.ring_size[0] > 0 && realign) aligner_step(a);
    const double mix = e.config.align.uniform_mix;
    // Indices below are of the uncollapsed Y: dataset rows, then OOD rows
    // (with copies collapsed, D77, a distinct row reports its first copy).
    const int64_t rows = aligner_active_copies(a);
    const int64_t held = a.dataset_count;  // rows the aligner holds before its OOD rows
    if (a.phase_hook != nullptr) a.phase_hook->mark(a.phase_hook->context, AlignPhase::kSampling, true);
    for (int32_t i = 0; i < batch; ++i) {
      int64_t index = 0;
      if (mix > 0.0 && rng.uniform_double() < mix) {
        index = (int64_t)rng.uniform_u64((uint64_t)rows);  // the probability floor (beyond the report)
      } else {
        aligner_sample(a, rng, 1, &index);
        if (index >= held) {
          index += e.dataset.count - held;
        } else if (x.first_copy != nullptr) {
          index = x.first_copy[index];
        }
      }
      if (index < e.dataset.count) {
        copy_dataset_row(e, index, e.batch, i);
      } else {
        copy_ood_row(e, aligner_y_row(a, index - e.dataset.count + held), e.batch, i, index);
      }
    }
    if (a.phase_hook != nullptr) a.phase_hook->mark(a.phase_hook->context, AlignPhase::kSampling, false);
    sampled = true;
  } else if (x.has_nsa) {
    const Nsa& n = x.nsa;
    if (n.state.queue_size[0] >= e.config.dqn.learning_starts && n.state.queue_size[0] >= batch) {
      nsa_sample(n, rng, batch, e.batch.index);
      for (int32_t i = 0; i < batch; ++i) {
        const int64_t index = e.batch.index[i];
        if (nsa_is_synthetic(n, index)) {
          copy_ood_row(e, nsa_row(n, index), e.batch, i, index);
          e.batch.reward[i] = nsa_synthetic_reward(n, index);
        } else {
          copy_dataset_row(e, index, e.batch, i);
        }
      }
      sampled = true;
    }
  }
  std::memcpy(e.run.rng_minibatch, rng.s, sizeof(rng.s));
  return sampled;
}

void maorl_nsa_buffer_rows(const Engine& e, MmdProbe& probe) {
  const MaorlExtras& x = extras_of(e);
  if (!x.has_nsa) return;
  const Nsa& n = x.nsa;
  for (int64_t i = 0; i < n.state.queue_size[0]; ++i) {
    mmd_probe_add(probe, nsa_row(n, n.state.queue_rows[(n.state.queue_head[0] + i) % n.config.queue_capacity]), 1.0);
  }
}

Aligner* maorl_aligner(Engine& e) {
  if (e.extras.maorl == nullptr || !e.extras.maorl->has_aligner) return nullptr;
  return &e.extras.maorl->aligner;
}

LearnedModel* maorl_learned_model(Engine& e) {
  if (e.extras.maorl == nullptr || !e.extras.maorl->has_model) return nullptr;
  return &e.extras.maorl->model;
}

const LearnedModel* maorl_learned_model(const Engine& e) {
  if (e.extras.maorl == nullptr || !e.extras.maorl->has_model) return nullptr;
  return &e.extras.maorl->model;
}

int64_t maorl_halts_total(const Engine& e) {
  return e.extras.maorl == nullptr ? 0 : e.extras.maorl->state.halts_total[0];
}

void maorl_sampling_mass(const Engine& e, double* mass) {
  const MaorlExtras& x = extras_of(e);
  auto add = [&](const float* state, double weight) { add_cell_mass(state, weight, mass); };
  if (x.has_aligner) {
    const Aligner& a = x.aligner;
    const double c = aligner_capacity_sum(a);
    const int64_t rows = aligner_active_rows(a);
    for (int64_t i = 0; i < rows; ++i) {
      // Row i's mass is that of its copies (D77); c_i p_i == p_i without them.
      if (a.state.priorities[i] > 0.0) add(aligner_y_row(a, i), aligner_row_weight(a, i) * a.state.priorities[i] / c);
    }
  } else if (x.has_nsa) {
    const Nsa& n = x.nsa;
    const int64_t size = n.state.queue_size[0];
    for (int64_t i = 0; i < size; ++i) {
      add(nsa_row(n, n.state.queue_rows[(n.state.queue_head[0] + i) % n.config.queue_capacity]), 1.0 / (double)size);
    }
  } else {
    // mborl samples its replay buffer (handled by the caller).
  }
}

Status maorl_check_finite(const Engine& e) {
  const MaorlExtras& x = extras_of(e);
  if (x.has_aligner) {
    const Aligner& a = x.aligner;
    const int64_t rows = aligner_active_rows(a);
    for (int64_t i = 0; i < rows; ++i) {
      if (!std::isfinite(a.state.priorities[i])) return Status::error("priority %lld is not finite (component 'align')", (long long)i);
    }
  }
  return Status::ok();
}

AgentDiagnostics maorl_end_episode(Engine& e) {
  MaorlExtras& x = extras_of(e);
  AgentDiagnostics d{};
  d.halts = x.state.halts_episode[0];
  if (x.has_aligner) {
    Aligner& a = x.aligner;
    d.mmd = aligner_mmd(a, true);
    // Copies count as rows (D77): the figures of the uncollapsed aligner.
    d.nonzero_priorities = a.state.support_size[0];
    if (x.row_counts != nullptr) {
      d.nonzero_priorities = 0;
      for (int64_t k = 0; k < a.state.support_size[0]; ++k) d.nonzero_priorities += (int64_t)aligner_row_weight(a, a.state.support_rows[k]);
    }
    const double c = aligner_capacity_sum(a);
    double max_p = 0.0, goal = 0.0;
    const int64_t rows = aligner_active_copies(a);
    for (int64_t i = 0; i < aligner_active_rows(a); ++i) {
      const double p = a.state.priorities[i];
      if (p > max_p) max_p = p;
      if (i < a.dataset_count && x.goal_row[i] != 0) goal += aligner_row_weight(a, i) * p;
    }
    const double mix = e.config.align.uniform_mix;
    int64_t goal_rows = 0;
    for (int64_t i = 0; i < e.dataset.count; ++i) goal_rows += e.dataset.end_reason[i] == (uint8_t)TerminalReason::Goal;
    d.max_priority = c > 0 ? max_p / c : 0.0;
    d.goal_mass = (1.0 - mix) * (c > 0 ? goal / c : 0.0) + mix * (double)goal_rows / (double)rows;
    d.ood_rows = a.state.ood_count[0];
  } else if (x.has_nsa) {
    const Nsa& n = x.nsa;
    int64_t goal = 0;
    const int64_t size = n.state.queue_size[0];
    for (int64_t i = 0; i < size; ++i) {
      const int64_t index = n.state.queue_rows[(n.state.queue_head[0] + i) % n.config.queue_capacity];
      if (!nsa_is_synthetic(n, index) && x.goal_row[index] != 0) ++goal;
    }
    d.goal_mass = size > 0 ? (double)goal / (double)size : 0.0;
    d.nonzero_priorities = size;
    d.ood_rows = n.state.synthetic_inserted[0];
  }
  return d;
}

}  // namespace maorl
