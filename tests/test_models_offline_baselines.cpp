// The offline baselines of models/offline_baselines.h: the CQL regulariser
// against a hand-computed example and finite differences, alpha = 0 against
// the Double DQN bit for bit, the behaviour-cloning loss and its gradient,
// and BCQ's constraint on the greedy and the target action.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

#include "alloc/arena.h"
#include "core/rng.h"
#include "models/offline_baselines.h"

namespace maorl {
namespace {

struct Fixture {
  DqnConfig cfg;
  BcConfig bc_cfg;
  Arena arena;
  DqnState state;
  DqnWorkspace workspace;
  BcState bc;
  BcWorkspace bc_ws;

  explicit Fixture(uint64_t seed = 0) {
    bc_cfg.net = cfg.net;
    bc_cfg.batch_size = cfg.batch_size;
    EXPECT_TRUE(arena
                    .init("test_baselines", DqnState::plan_bytes(cfg) + dqn_workspace_bytes(cfg) +
                                                BcState::plan_bytes(bc_cfg) + bc_workspace_bytes(bc_cfg) +
                                                64 * kArenaAlignment)
                    .is_ok());
    EXPECT_TRUE(state.allocate(arena, cfg).is_ok());
    EXPECT_TRUE(dqn_workspace_init(cfg, arena, &workspace).is_ok());
    EXPECT_TRUE(bc.allocate(arena, bc_cfg).is_ok());
    EXPECT_TRUE(bc_workspace_init(bc_cfg, arena, &bc_ws).is_ok());
    Rng rng = Rng::from_stream(seed, "dqn.init");
    dqn_init(cfg, state, rng);
    // A target network different from the online one, so the Double-DQN
    // selection and evaluation are told apart.
    for (int64_t i = 0; i < state.target_count; ++i) state.target[i] += 0.1f * (rng.uniform_float() - 0.5f);
    Rng bc_rng = Rng::from_stream(seed, "bcq.init");
    bc_init(bc_cfg, bc, bc_rng);
  }
};

struct BatchData {
  std::vector<float> state, reward, next_state, discount;
  std::vector<int32_t> action;
  std::vector<uint8_t> done;
  DqnBatch view() const {
    return DqnBatch{state.data(), action.data(), reward.data(), next_state.data(), done.data(), discount.data(),
                    (int32_t)action.size()};
  }
};

BatchData random_batch(int32_t size, uint64_t seed) {
  Rng rng = Rng::from_stream(seed, "batch");
  BatchData b;
  for (int32_t i = 0; i < size; ++i) {
    for (int k = 0; k < 3; ++k) {
      b.state.push_back((float)rng.uniform_int(19) - 9.0f);
      b.next_state.push_back((float)rng.uniform_int(19) - 9.0f);
    }
    b.action.push_back(rng.uniform_int(3));
    b.reward.push_back(rng.uniform_float() - 0.5f);
    b.done.push_back(rng.uniform_int(5) == 0 ? 1 : 0);
    b.discount.push_back(0.98f * 0.98f);
  }
  return b;
}

// Softmax ratio G(a) / max G in double, from logits.
double ratio(const float* logits, int32_t actions, int32_t a) {
  double m = logits[0];
  for (int32_t b = 1; b < actions; ++b) m = std::max(m, (double)logits[b]);
  return std::exp((double)logits[a] - m);
}

// ---- CQL ------------------------------------------------------------------------------

TEST(Cql, RegulariserMatchesHandComputedExample) {
  // Row 0: q = (1, 2, 3), data action 0. logsumexp = 3 + log(1 + e^-1 + e^-2) = 3.4076059644,
  //   R_0 = 2.4076059644; softmax = (0.0900305732, 0.2447284711, 0.6652409558).
  // Row 1: q = (0, 0, 0), data action 2. logsumexp = log 3, R_1 = 1.0986122887; softmax = 1/3 each.
  const float q[6] = {1.0f, 2.0f, 3.0f, 0.0f, 0.0f, 0.0f};
  const int32_t action[2] = {0, 2};
  float grad[6] = {10.0f, 10.0f, 10.0f, 0.0f, 0.0f, 0.0f};  // accumulates onto what is there
  const float r = cql_regulariser(q, action, 2, 3, 0.5f, grad);
  EXPECT_NEAR(r, (2.4076059644 + 1.0986122887) / 2.0, 1e-6);
  const double expected[6] = {10.0 + 0.5 * (0.0900305732 - 1.0), 10.0 + 0.5 * 0.2447284711, 10.0 + 0.5 * 0.6652409558,
                              0.5 / 3.0, 0.5 / 3.0, 0.5 * (1.0 / 3.0 - 1.0)};
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(grad[i], expected[i], 1e-6) << i;
  // Large values do not overflow (the log-sum-exp is taken around the maximum).
  const float big[3] = {1000.0f, 999.0f, -1000.0f};
  const int32_t a1[1] = {1};
  EXPECT_NEAR(cql_regulariser(big, a1, 1, 3, 1.0f, nullptr), 1000.0 + std::log1p(std::exp(-1.0)) - 999.0, 1e-4);
}

TEST(Cql, RegulariserGradientMatchesFiniteDifferenceInQ) {
  Rng rng = Rng::from_seed(5);
  const int32_t batch = 6, actions = 4;
  std::vector<float> q(batch * actions);
  std::vector<int32_t> action(batch);
  for (float& v : q) v = 4.0f * (rng.uniform_float() - 0.5f);
  for (int32_t& a : action) a = rng.uniform_int(actions);
  std::vector<float> grad(q.size(), 0.0f);
  cql_regulariser(q.data(), action.data(), batch, actions, 1.0f, grad.data());
  const float h = 1e-2f;
  for (size_t j = 0; j < q.size(); ++j) {
    std::vector<float> plus = q, minus = q;
    plus[j] += h;
    minus[j] -= h;
    const double fd = ((double)cql_regulariser(plus.data(), action.data(), batch, actions, 1.0f, nullptr) -
                       (double)cql_regulariser(minus.data(), action.data(), batch, actions, 1.0f, nullptr)) /
                      (2.0 * (double)h);
    // cql_regulariser's gradient is of the batch SUM when scale = 1; the value is the mean.
    EXPECT_NEAR(grad[j] / batch, fd, 2e-4) << j;
  }
}

TEST(Cql, LossGradientMatchesFiniteDifferenceInParameters) {
  Fixture f(3);
  const BatchData b = random_batch(f.cfg.batch_size, 8);
  const int64_t count = f.state.online_count;
  const float alpha = 2.0f;
  std::vector<float> grad(count), grad0(count), scratch(count);
  CqlStepParts parts{};
  cql_loss_gradient(f.cfg, alpha, f.state, f.workspace, b.view(), grad.data(), &parts);
  cql_loss_gradient(f.cfg, 0.0f, f.state, f.workspace, b.view(), grad0.data(), nullptr);
  EXPECT_GT(parts.regulariser, 0.0f);
  // The full loss L = L_DQN + alpha R, and the regulariser's share (grad - grad0) / alpha = dR/dtheta,
  // each against central differences of the values the same function reports. A ReLU kink
  // within h of the parameter shows as one-sided differences that disagree; such
  // parameters are skipped (and counted), the rest must match.
  const float h = 1e-3f;
  const double hd = (double)h;
  CqlStepParts centre{};
  const double loss_centre = cql_loss_gradient(f.cfg, alpha, f.state, f.workspace, b.view(), scratch.data(), &centre);
  int checked = 0, regulariser_nonzero = 0;
  for (int64_t j = 0; j < count; ++j) {
    const float saved = f.state.online[j];
    CqlStepParts plus{}, minus{};
    f.state.online[j] = saved + h;
    const double loss_plus = cql_loss_gradient(f.cfg, alpha, f.state, f.workspace, b.view(), scratch.data(), &plus);
    f.state.online[j] = saved - h;
    const double loss_minus = cql_loss_gradient(f.cfg, alpha, f.state, f.workspace, b.view(), scratch.data(), &minus);
    f.state.online[j] = saved;
    const double forward = (loss_plus - loss_centre) / hd, backward = (loss_centre - loss_minus) / hd;
    if (std::fabs(forward - backward) > 2e-3 + 0.01 * std::fabs(forward)) continue;  // a kink within h
    const double fd_loss = (loss_plus - loss_minus) / (2.0 * hd);
    const double fd_reg = ((double)plus.regulariser - (double)minus.regulariser) / (2.0 * hd);
    const double reg_grad = ((double)grad[j] - (double)grad0[j]) / (double)alpha;
    EXPECT_NEAR(grad[j], fd_loss, 2e-3 + 0.01 * std::fabs(fd_loss)) << "parameter " << j;
    EXPECT_NEAR(reg_grad, fd_reg, 2e-3 + 0.01 * std::fabs(fd_reg)) << "parameter " << j;
    regulariser_nonzero += std::fabs(fd_reg) > 1e-2 ? 1 : 0;
    ++checked;
  }
  EXPECT_GE(checked, count * 9 / 10);
  EXPECT_GT(regulariser_nonzero, count / 4);  // the check is not vacuous
}

TEST(Cql, AlphaZeroIsTheDoubleDqnBitForBit) {
  Fixture a(1), b(1);
  for (int step = 0; step < 300; ++step) {
    const BatchData batch = random_batch(a.cfg.batch_size, 100 + (uint64_t)step);
    const DqnStepStats sa = dqn_train_step(a.cfg, a.state, a.workspace, batch.view());
    const DqnStepStats sb = cql_train_step(b.cfg, 0.0f, b.state, b.workspace, batch.view());
    ASSERT_EQ(std::memcmp(&sa.loss, &sb.loss, sizeof(float)), 0) << step;
    ASSERT_EQ(std::memcmp(&sa.grad_norm, &sb.grad_norm, sizeof(float)), 0) << step;
  }
  const size_t bytes = sizeof(float) * (size_t)a.state.online_count;
  EXPECT_EQ(std::memcmp(a.state.online, b.state.online, bytes), 0);
  EXPECT_EQ(std::memcmp(a.state.target, b.state.target, bytes), 0);
  EXPECT_EQ(std::memcmp(a.state.adam_m, b.state.adam_m, bytes), 0);
  EXPECT_EQ(std::memcmp(a.state.adam_v, b.state.adam_v, bytes), 0);
  // And alpha > 0 is not: the regulariser is really applied.
  Fixture c(1);
  const BatchData batch = random_batch(c.cfg.batch_size, 100);
  cql_train_step(c.cfg, 1.0f, c.state, c.workspace, batch.view());
  Fixture d(1);
  dqn_train_step(d.cfg, d.state, d.workspace, batch.view());
  EXPECT_NE(std::memcmp(c.state.online, d.state.online, bytes), 0);
}

TEST(Cql, LowersTheValuesOfActionsTheDataDoesNotTake) {
  // One state, the data always takes action 0 with reward 0 and a terminal
  // end: the DQN loss alone only fits Q(s, 0) = 0; CQL also pushes Q(s, 1)
  // and Q(s, 2) below Q(s, 0).
  Fixture f(2);
  BatchData b;
  for (int i = 0; i < f.cfg.batch_size; ++i) {
    b.state.insert(b.state.end(), {1.0f, 2.0f, 0.0f});
    b.next_state.insert(b.next_state.end(), {1.0f, 2.0f, 0.0f});
    b.action.push_back(0);
    b.reward.push_back(0.0f);
    b.done.push_back(1);
    b.discount.push_back(0.9604f);
  }
  for (int step = 0; step < 500; ++step) cql_train_step(f.cfg, 1.0f, f.state, f.workspace, b.view());
  float q[3];
  dqn_q_values(f.cfg, f.state.online, f.workspace, b.state.data(), q);
  EXPECT_NEAR(q[0], 0.0f, 0.3f);
  EXPECT_LT(q[1], q[0] - 1.0f);
  EXPECT_LT(q[2], q[0] - 1.0f);
}

// ---- BC network ----------------------------------------------------------------------

TEST(Bc, LossGradientMatchesFiniteDifference) {
  Fixture f(4);
  f.bc_cfg.beta = 0.5f;
  const BatchData b = random_batch(f.bc_cfg.batch_size, 9);
  const int64_t count = f.bc.params_count;
  std::vector<float> grad(count), scratch(count);
  const float loss = bc_loss_gradient(f.bc_cfg, f.bc, f.bc_ws, b.state.data(), b.action.data(), f.bc_cfg.batch_size,
                                      grad.data());
  EXPECT_GT(loss, 0.0f);
  const float h = 1e-3f;
  const double hd = (double)h;
  const auto bc_loss = [&]() {
    return (double)bc_loss_gradient(f.bc_cfg, f.bc, f.bc_ws, b.state.data(), b.action.data(), f.bc_cfg.batch_size,
                                    scratch.data());
  };
  const double centre = bc_loss();
  int checked = 0;
  for (int64_t j = 0; j < count; ++j) {
    const float saved = f.bc.params[j];
    f.bc.params[j] = saved + h;
    const double lp = bc_loss();
    f.bc.params[j] = saved - h;
    const double lm = bc_loss();
    f.bc.params[j] = saved;
    // Skip a parameter with a ReLU kink within h (one-sided differences disagree).
    if (std::fabs((lp - centre) / hd - (centre - lm) / hd) > 2e-3 + 0.01 * std::fabs((lp - centre) / hd)) continue;
    const double fd = (lp - lm) / (2.0 * hd);
    EXPECT_NEAR(grad[j], fd, 2e-3 + 0.01 * std::fabs(fd)) << "parameter " << j;
    ++checked;
  }
  EXPECT_GE(checked, count * 9 / 10);
}

// bc_train_step without the loss value takes the feature-major path
// (bc_gradient_by_columns) whenever the batch's entries fill whole packets,
// and the row-wise bc_gradient otherwise or when the loss is asked for: the
// parameters and Adam's moments after many steps must be the same bits
// either way, on batches that take each path, on inputs large enough that
// some exponentials underflow to 0, and with the penalty on and off.
TEST(Bc, StepIsTheSameWithAndWithoutTheLossValue) {
  for (int32_t size : {32, 16, 7}) {
    for (float beta : {0.5f, 0.0f}) {
      for (float scale : {1.0f, 40.0f}) {
        Fixture with_loss(6), without_loss(6);
        with_loss.bc_cfg.beta = without_loss.bc_cfg.beta = beta;
        for (int step = 0; step < 60; ++step) {
          BatchData b = random_batch(size, 100 + (uint64_t)step);
          for (float& x : b.state) x *= scale;
          float loss = -1.0f;
          bc_train_step(with_loss.bc_cfg, with_loss.bc, with_loss.bc_ws, b.state.data(), b.action.data(), size, &loss);
          bc_train_step(without_loss.bc_cfg, without_loss.bc, without_loss.bc_ws, b.state.data(), b.action.data(), size,
                        nullptr);
          ASSERT_GE(loss, 0.0f);
          const size_t bytes = sizeof(float) * (size_t)with_loss.bc.params_count;
          ASSERT_EQ(std::memcmp(with_loss.bc.params, without_loss.bc.params, bytes), 0)
              << "batch " << size << ", beta " << beta << ", input scale " << scale << ", step " << step;
          ASSERT_EQ(std::memcmp(with_loss.bc.adam_m, without_loss.bc.adam_m, bytes), 0) << "step " << step;
          ASSERT_EQ(std::memcmp(with_loss.bc.adam_v, without_loss.bc.adam_v, bytes), 0) << "step " << step;
        }
      }
    }
  }
}

TEST(Bc, LearnsTheActionFrequenciesOfTheData) {
  // One state; the data takes actions 0, 1, 2 with frequencies 5/8, 2/8, 1/8.
  // Without the logit penalty the cross-entropy optimum is G = those frequencies.
  Fixture f(5);
  f.bc_cfg.beta = 0.0f;
  std::vector<float> states;
  std::vector<int32_t> actions;
  for (int i = 0; i < f.bc_cfg.batch_size; ++i) {
    states.insert(states.end(), {-3.0f, 4.0f, 1.0f});
    const int k = i % 8;
    actions.push_back(k < 5 ? 0 : (k < 7 ? 1 : 2));
  }
  for (int step = 0; step < 3000; ++step) {
    bc_train_step(f.bc_cfg, f.bc, f.bc_ws, states.data(), actions.data(), f.bc_cfg.batch_size, nullptr);
  }
  float logits[3];
  mlp_forward(f.bc_cfg.net, f.bc.params, states.data(), 1, f.bc_ws.evaluate, logits);
  double m = std::max({(double)logits[0], (double)logits[1], (double)logits[2]}), z = 0.0;
  for (float l : logits) z += std::exp((double)l - m);
  EXPECT_NEAR(std::exp((double)logits[0] - m) / z, 5.0 / 8.0, 0.02);
  EXPECT_NEAR(std::exp((double)logits[1] - m) / z, 2.0 / 8.0, 0.02);
  EXPECT_NEAR(std::exp((double)logits[2] - m) / z, 1.0 / 8.0, 0.02);
}

// ---- BCQ --------------------------------------------------------------------------------

TEST(Bcq, ConstrainedArgmaxNeverPicksAnActionBelowTheThreshold) {
  Rng rng = Rng::from_seed(17);
  int constraint_changed_choice = 0;
  for (double tau : {0.05, 0.3, 0.5, 0.9}) {
    const float log_tau = bcq_log_threshold(tau);
    for (int trial = 0; trial < 20000; ++trial) {
      const int32_t actions = 2 + rng.uniform_int(4);
      float q[6], logits[6];
      const float spread = 0.5f + 6.0f * rng.uniform_float();
      for (int32_t a = 0; a < actions; ++a) {
        q[a] = 4.0f * (rng.uniform_float() - 0.5f);
        logits[a] = spread * (rng.uniform_float() - 0.5f);
      }
      const int32_t chosen = bcq_constrained_argmax(q, logits, actions, log_tau);
      ASSERT_GT(ratio(logits, actions, chosen), tau) << "tau " << tau << " trial " << trial;
      ASSERT_TRUE(bcq_allowed(logits, actions, chosen, log_tau));
      // It is the best allowed action (the lowest index among equals).
      for (int32_t a = 0; a < actions; ++a) {
        if (ratio(logits, actions, a) > tau) {
          ASSERT_TRUE(q[a] < q[chosen] || (q[a] == q[chosen] && a >= chosen)) << "tau " << tau << " trial " << trial;
        }
      }
      constraint_changed_choice += chosen != argmax_action(q, actions) ? 1 : 0;
    }
  }
  EXPECT_GT(constraint_changed_choice, 1000);  // the constraint binds often in this test
  // tau = 0 allows everything: the plain argmax, also for a huge logit gap (no underflow).
  const float q[3] = {0.0f, 5.0f, 1.0f};
  const float logits[3] = {300.0f, -300.0f, 0.0f};
  EXPECT_EQ(bcq_constrained_argmax(q, logits, 3, bcq_log_threshold(0.0)), 1);
  EXPECT_EQ(bcq_constrained_argmax(q, logits, 3, bcq_log_threshold(0.3)), 0);
  // A ratio exactly at the threshold is excluded (G / max G > tau is strict): ratio 0.5 = exp(-log 2).
  const float half[2] = {0.0f, -(float)std::log(2.0)};
  const float qh[2] = {0.0f, 1.0f};
  EXPECT_EQ(bcq_constrained_argmax(qh, half, 2, bcq_log_threshold(0.5)), 0);
  EXPECT_EQ(bcq_constrained_argmax(qh, half, 2, bcq_log_threshold(0.49)), 1);
}

TEST(Bcq, TargetsBootstrapOnlyFromAllowedActions) {
  Fixture f(6);
  // Sharpen G so that the constraint binds at many s'.
  for (int64_t i = 0; i < f.bc.params_count; ++i) f.bc.params[i] *= 4.0f;
  const double tau = 0.3;
  const float log_tau = bcq_log_threshold(tau);
  int differs_from_dqn = 0, rows = 0;
  std::vector<float> y(f.cfg.batch_size), y_dqn(f.cfg.batch_size);
  for (int trial = 0; trial < 20; ++trial) {
    const BatchData b = random_batch(f.cfg.batch_size, 200 + (uint64_t)trial);
    bcq_targets(f.cfg, f.state, f.workspace, f.bc_cfg, f.bc, f.bc_ws, log_tau, b.view(), y.data());
    dqn_targets(f.cfg, f.state, f.workspace, b.view(), y_dqn.data());
    for (int32_t i = 0; i < f.cfg.batch_size; ++i) {
      float qo[3], qt[3], logits[3];
      dqn_q_values(f.cfg, f.state.online, f.workspace, b.next_state.data() + 3 * i, qo);
      dqn_q_values(f.cfg, f.state.target, f.workspace, b.next_state.data() + 3 * i, qt);
      mlp_forward(f.bc_cfg.net, f.bc.params, b.next_state.data() + 3 * i, 1, f.bc_ws.evaluate, logits);
      // Brute force: the best online value among actions with ratio > tau, evaluated by the target.
      int32_t best = -1;
      for (int32_t a = 0; a < 3; ++a) {
        if (ratio(logits, 3, a) > tau && (best < 0 || qo[a] > qo[best])) best = a;
      }
      ASSERT_GE(best, 0);
      const float not_done = b.done[i] ? 0.0f : 1.0f;
      const float expected = b.reward[i] + b.discount[i] * qt[best] * not_done;
      ASSERT_NEAR(y[i], expected, 1e-4f) << "trial " << trial << " row " << i;
      differs_from_dqn += std::fabs(y[i] - y_dqn[i]) > 1e-4f ? 1 : 0;
      ++rows;
    }
  }
  EXPECT_GT(differs_from_dqn, rows / 20);  // the constraint changed the target in many rows
}

TEST(Bcq, ThresholdZeroLeavesTheQStepOfTheDoubleDqn) {
  Fixture a(7), b(7);
  const float log_tau = bcq_log_threshold(0.0);
  for (int step = 0; step < 200; ++step) {
    const BatchData batch = random_batch(a.cfg.batch_size, 300 + (uint64_t)step);
    dqn_train_step(a.cfg, a.state, a.workspace, batch.view());
    bcq_train_step(b.cfg, b.state, b.workspace, b.bc_cfg, b.bc, b.bc_ws, log_tau, batch.view(), nullptr);
  }
  EXPECT_EQ(std::memcmp(a.state.online, b.state.online, sizeof(float) * (size_t)a.state.online_count), 0);
  EXPECT_EQ(b.bc.adam_step[0], 200);  // the BC network trained alongside
}

}  // namespace
}  // namespace maorl
