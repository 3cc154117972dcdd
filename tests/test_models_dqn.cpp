// Double DQN: targets on a hand-made batch, the loss gradient, the target
// sync schedule, allocation freedom, and a training sanity check.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "alloc/arena.h"
#include "alloc/heap_counter/heap_counter.h"
#include "heap_check.h"
#include "core/rng.h"
#include "models/dqn.h"

namespace maorl {
namespace {

struct DqnFixture {
  DqnConfig cfg;
  Arena arena;
  DqnState state;
  DqnWorkspace workspace;

  explicit DqnFixture(const DqnConfig& config, uint64_t seed = 0) : cfg(config) {
    EXPECT_TRUE(arena.init("test_dqn", DqnState::plan_bytes(cfg) + dqn_workspace_bytes(cfg)).is_ok());
    EXPECT_TRUE(state.allocate(arena, cfg).is_ok());
    Status status = dqn_workspace_init(cfg, arena, &workspace);
    EXPECT_TRUE(status.is_ok()) << status.message();
    Rng rng = Rng::from_stream(seed, "dqn_init");
    dqn_init(cfg, state, rng);
  }
  std::vector<float> online() const { return std::vector<float>(state.online, state.online + state.online_count); }
  std::vector<float> target() const { return std::vector<float>(state.target, state.target + state.target_count); }
};

// Owned storage behind a DqnBatch.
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

// A 3 -> 3 (ReLU) -> 3 network whose first layer is the identity, so
// Q(s) = W2 relu(s) + b2 can be written down by hand.
DqnConfig tiny_config() {
  DqnConfig cfg;
  cfg.net.input = 3;
  cfg.net.hidden_layers = 1;
  cfg.net.hidden[0] = 3;
  cfg.net.output = 3;
  cfg.batch_size = 8;
  return cfg;
}

void set_identity_then(const MlpConfig& net, float* params, const int (&second_layer_column_of_row)[3]) {
  std::memset(params, 0, sizeof(float) * (size_t)mlp_param_count(net));
  float* w0 = params + mlp_weight_offset(net, 0);
  for (int i = 0; i < 3; ++i) w0[i * 3 + i] = 1.0f;
  float* w1 = params + mlp_weight_offset(net, 1);
  for (int row = 0; row < 3; ++row) w1[row * 3 + second_layer_column_of_row[row]] = 1.0f;
}

TEST(Dqn, ArgmaxTakesTheLowestIndexOnTies) {
  const float q0[3] = {1.0f, 1.0f, 0.0f};
  const float q1[3] = {0.0f, 2.0f, 2.0f};
  const float q2[3] = {-1.0f, -3.0f, -0.5f};
  const float q3[4] = {5.0f, 5.0f, 5.0f, 5.0f};
  EXPECT_EQ(argmax_action(q0, 3), 0);
  EXPECT_EQ(argmax_action(q1, 3), 1);
  EXPECT_EQ(argmax_action(q2, 3), 2);
  EXPECT_EQ(argmax_action(q3, 4), 0);
}

TEST(Dqn, LinearEpsilonRunsFromStartToEndOverTheEpisodes) {
  // v0 schedule of Appendix A.1 over 300 episodes.
  EXPECT_DOUBLE_EQ(linear_epsilon(0.7, 0.05, 0, 300), 0.7);
  EXPECT_DOUBLE_EQ(linear_epsilon(0.7, 0.05, 299, 300), 0.05);
  EXPECT_DOUBLE_EQ(linear_epsilon(0.7, 0.05, 400, 300), 0.05);
  // Episode 100 of 301 is a third of the way: 0.7 - 0.65 / 3.
  EXPECT_NEAR(linear_epsilon(0.7, 0.05, 100, 301), 0.7 - 0.65 / 3.0, 1e-12);
  EXPECT_NEAR(linear_epsilon(0.6, 0.05, 150, 301), 0.325, 1e-12);
  EXPECT_DOUBLE_EQ(linear_epsilon(0.6, 0.05, 0, 1), 0.6);
}

TEST(Dqn, InitCopiesOnlineToTargetAndZeroesTheOptimiser) {
  DqnFixture f(DqnConfig{}, 3);
  EXPECT_EQ(f.state.online_count, 227);
  EXPECT_EQ(f.online(), f.target());
  for (int64_t i = 0; i < f.state.adam_m_count; ++i) {
    EXPECT_EQ(f.state.adam_m[i], 0.0f);
    EXPECT_EQ(f.state.adam_v[i], 0.0f);
  }
  EXPECT_EQ(f.state.adam_step[0], 0);
  EXPECT_EQ(f.state.gradient_steps[0], 0);
  DqnFixture same(DqnConfig{}, 3);
  DqnFixture other(DqnConfig{}, 4);
  EXPECT_EQ(same.online(), f.online());
  EXPECT_NE(other.online(), f.online());
}

TEST(Dqn, WorkspaceInitRejectsBadConfigurationsAndSmallArenas) {
  DqnConfig cfg;
  cfg.target_sync_every = 0;
  Arena arena;
  ASSERT_TRUE(arena.init("bad", 1 << 20).is_ok());
  DqnWorkspace ws;
  Status status = dqn_workspace_init(cfg, arena, &ws);
  EXPECT_FALSE(status.is_ok());
  EXPECT_NE(std::string(status.message()).find("target sync"), std::string::npos) << status.message();

  DqnConfig good;
  Arena exact;
  ASSERT_TRUE(exact.init("exact", dqn_workspace_bytes(good)).is_ok());
  EXPECT_TRUE(dqn_workspace_init(good, exact, &ws).is_ok());
  // The plan rounds every buffer, the last one included, up to the arena alignment.
  EXPECT_LE(exact.used_bytes(), dqn_workspace_bytes(good));
  EXPECT_GT(exact.used_bytes(), dqn_workspace_bytes(good) - kArenaAlignment);
  Arena short_arena;
  ASSERT_TRUE(short_arena.init("short", dqn_workspace_bytes(good) - kArenaAlignment).is_ok());
  EXPECT_FALSE(dqn_workspace_init(good, short_arena, &ws).is_ok());
}

// The hand-made batch. Online: Q(s) = relu(s). Target: Q_t(s)[a] =
// relu(s)[(a + 1) mod 3]. So the online argmax and the target argmax
// differ, and Double DQN (online selects, target evaluates) gives another
// number than vanilla DQN (max of the target).
TEST(Dqn, DoubleDqnTargetsOnAHandMadeBatch) {
  DqnFixture f(tiny_config());
  set_identity_then(f.cfg.net, f.state.online, {0, 1, 2});
  set_identity_then(f.cfg.net, f.state.target, {1, 2, 0});

  const float gamma = 0.98f;
  BatchData b;
  b.state.assign(5 * 3, 0.0f);
  b.action = {0, 1, 2, 0, 1};
  // 0: terminal at the goal: y = r, whatever s' is worth.
  // 1: a full 2-step transition, discount gamma^2. s' = (1, 2, 0.5): online argmax 1,
  //    target values (2, 0.5, 1): Double DQN bootstraps 0.5, vanilla would take 2.
  // 2: a 1-step transition cut by the episode limit (truncation, not terminal), discount gamma.
  //    s' = (3, 1, 0.5): online argmax 0, target values (1, 0.5, 3): Double 1, vanilla 3.
  // 3: a tie in the online values, s' = (2, 2, 1): argmax 0 (lowest index), target (2, 1, 2): 2
  //    (choosing index 1 would give 1).
  // 4: negative inputs are clipped by the ReLU: s' = (-1, -2, -3): all zeros, y = r.
  b.reward = {3.528f, 0.25f, -0.005f, 0.0f, -1.0f};
  b.next_state = {1.0f, 2.0f, 0.5f, 1.0f, 2.0f, 0.5f, 3.0f, 1.0f, 0.5f, 2.0f, 2.0f, 1.0f, -1.0f, -2.0f, -3.0f};
  b.done = {1, 0, 0, 0, 0};
  b.discount = {gamma * gamma, gamma * gamma, gamma, gamma * gamma, gamma * gamma};
  float y[5];
  dqn_targets(f.cfg, f.state, f.workspace, b.view(), y);
  EXPECT_FLOAT_EQ(y[0], 3.528f);
  EXPECT_FLOAT_EQ(y[1], 0.25f + gamma * gamma * 0.5f);
  EXPECT_NE(y[1], 0.25f + gamma * gamma * 2.0f);  // vanilla DQN
  EXPECT_FLOAT_EQ(y[2], -0.005f + gamma * 1.0f);
  EXPECT_NE(y[2], -0.005f + gamma * 3.0f);  // vanilla DQN
  EXPECT_FLOAT_EQ(y[3], gamma * gamma * 2.0f);
  EXPECT_FLOAT_EQ(y[4], -1.0f);

  // Swapping the roles of the networks changes the targets: the online
  // network selects and the target network evaluates, not the reverse.
  set_identity_then(f.cfg.net, f.state.online, {1, 2, 0});
  set_identity_then(f.cfg.net, f.state.target, {0, 1, 2});
  dqn_targets(f.cfg, f.state, f.workspace, b.view(), y);
  // s' = (1, 2, 0.5): online (2, 0.5, 1) selects 0, target relu(s') evaluates 1.
  EXPECT_FLOAT_EQ(y[1], 0.25f + gamma * gamma * 1.0f);
}

// An independent double-precision reference of the loss: the documented
// layout, forward, and mean squared TD error against fixed targets.
double reference_loss(const DqnConfig& cfg, const std::vector<double>& p, const BatchData& b, const float* y) {
  const MlpConfig& net = cfg.net;
  const int32_t hidden = net.hidden[0];
  double sum = 0.0;
  for (size_t i = 0; i < b.action.size(); ++i) {
    std::vector<double> h((size_t)hidden);
    for (int32_t j = 0; j < hidden; ++j) {
      double z = p[(size_t)mlp_bias_offset(net, 0) + (size_t)j];
      for (int k = 0; k < 3; ++k) z += p[(size_t)j * 3 + (size_t)k] * (double)b.state[i * 3 + (size_t)k];
      h[(size_t)j] = z > 0.0 ? z : 0.0;
    }
    const int32_t a = b.action[i];
    double q = p[(size_t)mlp_bias_offset(net, 1) + (size_t)a];
    for (int32_t j = 0; j < hidden; ++j) q += p[(size_t)mlp_weight_offset(net, 1) + (size_t)a * hidden + (size_t)j] * h[(size_t)j];
    const double td = q - (double)y[i];
    sum += td * td;
  }
  return sum / (double)b.action.size();
}

// dL/dtheta from dqn_loss_gradient against central differences of the
// reference loss with the targets held fixed (they carry no gradient).
TEST(Dqn, LossGradientMatchesFiniteDifferencesOfMeanSquaredError) {
  DqnConfig cfg;
  cfg.batch_size = 32;
  DqnFixture f(cfg, 5);
  // Move the target network away from the online one so the targets are not trivial.
  Rng rng = Rng::from_stream(6, "target");
  mlp_init(cfg.net, f.state.target, rng);
  const BatchData b = random_batch(20, 7);  // a partial batch: the mean divides by 20, not 32
  std::vector<float> grad((size_t)f.state.online_count);
  const float loss = dqn_loss_gradient(cfg, f.state, f.workspace, b.view(), grad.data());
  std::vector<float> y(20);
  dqn_targets(cfg, f.state, f.workspace, b.view(), y.data());

  std::vector<double> theta(f.state.online, f.state.online + f.state.online_count);
  EXPECT_NEAR((double)loss, reference_loss(cfg, theta, b, y.data()), 1e-4 * (1.0 + (double)loss));
  const double h = 1e-6;
  double largest = 0.0;
  for (size_t i = 0; i < theta.size(); ++i) {
    const double saved = theta[i];
    theta[i] = saved + h;
    const double up = reference_loss(cfg, theta, b, y.data());
    theta[i] = saved - h;
    const double down = reference_loss(cfg, theta, b, y.data());
    theta[i] = saved;
    const double numeric = (up - down) / (2.0 * h);
    largest = std::fmax(largest, std::fabs(numeric));
    EXPECT_NEAR((double)grad[i], numeric, 2e-3 * (1.0 + std::fabs(numeric))) << "parameter " << i;
  }
  EXPECT_GT(largest, 0.1);
}

// Appendix A.1: hard target update every 1000 gradient steps, i.e. exactly
// after steps 1000, 2000, ... and at no other step.
TEST(Dqn, TargetIsCopiedExactlyEveryThousandGradientSteps) {
  DqnFixture f(DqnConfig{}, 8);
  const BatchData b = random_batch(32, 9);
  const std::vector<float> initial = f.online();
  for (int64_t step = 1; step <= 999; ++step) {
    const DqnStepStats stats = dqn_train_step(f.cfg, f.state, f.workspace, b.view());
    ASSERT_FALSE(stats.target_synced) << "step " << step;
  }
  EXPECT_EQ(f.state.gradient_steps[0], 999);
  EXPECT_EQ(f.state.adam_step[0], 999);
  EXPECT_EQ(f.target(), initial);  // untouched by 999 updates
  EXPECT_NE(f.online(), initial);

  const DqnStepStats at_1000 = dqn_train_step(f.cfg, f.state, f.workspace, b.view());
  EXPECT_TRUE(at_1000.target_synced);
  EXPECT_EQ(f.target(), f.online());
  const std::vector<float> synced = f.target();

  const DqnStepStats at_1001 = dqn_train_step(f.cfg, f.state, f.workspace, b.view());
  EXPECT_FALSE(at_1001.target_synced);
  EXPECT_EQ(f.target(), synced);
  EXPECT_NE(f.online(), f.target());

  int syncs = 0;
  for (int64_t step = 1002; step <= 2000; ++step) {
    const DqnStepStats stats = dqn_train_step(f.cfg, f.state, f.workspace, b.view());
    if (stats.target_synced) {
      ++syncs;
      EXPECT_EQ(step, 2000);
    }
  }
  EXPECT_EQ(syncs, 1);
  EXPECT_EQ(f.target(), f.online());
}

TEST(Dqn, GradientIsClippedToTheConfiguredNorm) {
  DqnConfig cfg;
  cfg.grad_clip_norm = 1.0f;
  DqnFixture f(cfg, 10);
  BatchData b = random_batch(32, 11);
  for (float& r : b.reward) r *= 100.0f;  // a large TD error, so the raw gradient norm is far above 1
  std::vector<float> raw((size_t)f.state.online_count);
  dqn_loss_gradient(cfg, f.state, f.workspace, b.view(), raw.data());
  double raw_norm = 0.0;
  for (float g : raw) raw_norm += (double)g * (double)g;
  raw_norm = std::sqrt(raw_norm);
  ASSERT_GT(raw_norm, 10.0);
  const DqnStepStats stats = dqn_train_step(cfg, f.state, f.workspace, b.view());
  EXPECT_NEAR((double)stats.grad_norm, raw_norm, 1e-4 * raw_norm);
  double clipped_norm = 0.0;
  for (int64_t i = 0; i < f.state.online_count; ++i) clipped_norm += (double)f.workspace.grads[i] * (double)f.workspace.grads[i];
  EXPECT_NEAR(std::sqrt(clipped_norm), 1.0, 1e-5);
  // The clipped gradient points the same way as the raw one.
  for (int64_t i = 0; i < f.state.online_count; ++i) {
    EXPECT_NEAR((double)f.workspace.grads[i], (double)raw[(size_t)i] / raw_norm, 1e-6);
  }
}

TEST(Dqn, TrainStepAndQValuesDoNotAllocate) {
  DqnFixture f(DqnConfig{}, 12);
  const BatchData b = random_batch(32, 13);
  const BatchData partial = random_batch(17, 14);
  const float s[3] = {-3.0f, 7.0f, 1.0f};
  float q[3];
  float checksum = 0.0f;
  HeapCounterScope scope;
  for (int i = 0; i < 1500; ++i) {  // crosses a target sync
    checksum += dqn_train_step(f.cfg, f.state, f.workspace, i % 3 == 0 ? partial.view() : b.view()).loss;
    dqn_q_values(f.cfg, f.state.online, f.workspace, s, q);
    checksum += q[argmax_action(q, 3)];
  }
  EXPECT_NO_HEAP_ALLOCATIONS(scope);
  EXPECT_TRUE(std::isfinite(checksum));
}

TEST(Dqn, QValuesOfOneStateMatchTheBatchForward) {
  DqnFixture f(DqnConfig{}, 15);
  const BatchData b = random_batch(32, 16);
  std::vector<float> batch_q(32 * 3);
  mlp_forward(f.cfg.net, f.state.online, b.state.data(), 32, f.workspace.train, batch_q.data());
  for (int i = 0; i < 32; ++i) {
    float q[3];
    dqn_q_values(f.cfg, f.state.online, f.workspace, b.state.data() + i * 3, q);
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(q[a], batch_q[(size_t)i * 3 + (size_t)a], 1e-5f);
  }
}

// A fixed batch of terminal transitions is plain regression onto r: a few
// hundred Adam steps must drive the squared error far down.
TEST(Dqn, TrainingReducesTheLossOnAFixedRegressionBatch) {
  DqnFixture f(DqnConfig{}, 17);
  BatchData b = random_batch(32, 18);
  for (size_t i = 0; i < b.done.size(); ++i) {
    b.done[i] = 1;
    b.reward[i] = 0.1f * b.state[i * 3] - 0.05f * b.state[i * 3 + 1] + 0.3f * (float)b.action[i];
  }
  const float first = dqn_train_step(f.cfg, f.state, f.workspace, b.view()).loss;
  float last = first;
  for (int i = 0; i < 500; ++i) last = dqn_train_step(f.cfg, f.state, f.workspace, b.view()).loss;
  EXPECT_LT(last, 0.1f * first) << "first " << first << " last " << last;
}

// Same state, same batch sequence: bit-identical parameters.
TEST(Dqn, TrainingIsDeterministic) {
  DqnFixture a(DqnConfig{}, 19);
  DqnFixture b(DqnConfig{}, 19);
  const BatchData batch = random_batch(32, 20);
  for (int i = 0; i < 50; ++i) {
    dqn_train_step(a.cfg, a.state, a.workspace, batch.view());
    dqn_train_step(b.cfg, b.state, b.workspace, batch.view());
  }
  EXPECT_EQ(0, std::memcmp(a.state.online, b.state.online, sizeof(float) * (size_t)a.state.online_count));
  EXPECT_EQ(0, std::memcmp(a.state.adam_v, b.state.adam_v, sizeof(float) * (size_t)a.state.adam_v_count));
}

}  // namespace
}  // namespace maorl
