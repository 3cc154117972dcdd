// One set of defaults per setting (issue 14, docs/decisions.md D72): the
// run's binding table (harness/engine/run_config.cpp) holds every setting's
// default; the component structs of env/, models/ and align/ keep defaults of
// their own only so that they can be used alone, and those must equal the
// run's, so a component built from a default run configuration is the
// component's default. A default changed in one place and not the other
// fails here, naming the field.
#include <gtest/gtest.h>

#include "harness/agents/agents_baselines.h"
#include "harness/agents/agents_maorl.h"
#include "harness/agents/learned_model.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

#define EXPECT_SAME_DEFAULT(component, from_run, field) \
  EXPECT_EQ((component).field, (from_run).field) << #field " differs between the component and the run's binding table"

TEST(Defaults, AlignerAndNsaDefaultsAreTheRuns) {
  const RunConfig run;
  const AlignConfig a = align_config_from(run, 100);
  const AlignConfig own;
  EXPECT_SAME_DEFAULT(own, a, ood_capacity);
  EXPECT_SAME_DEFAULT(own, a, ring_capacity);
  EXPECT_SAME_DEFAULT(own, a, lengthscale);
  EXPECT_SAME_DEFAULT(own, a, truncation);
  EXPECT_SAME_DEFAULT(own, a, iterations);
  EXPECT_SAME_DEFAULT(own, a, tolerance);
  EXPECT_SAME_DEFAULT(own, a, reward_boost);
  EXPECT_SAME_DEFAULT(own, a, gamma_dup);
  EXPECT_SAME_DEFAULT(own, a, optimizer);
  EXPECT_SAME_DEFAULT(own, a, solve_iterations_max);
  EXPECT_SAME_DEFAULT(own, a, rollout_mass_match);
  const NsaConfig n = nsa_config_from(run, 100);
  const NsaConfig own_nsa;
  EXPECT_SAME_DEFAULT(own_nsa, n, queue_capacity);
  EXPECT_SAME_DEFAULT(own_nsa, n, tolerance);
}

TEST(Defaults, DynamicsModelAndLearnedMdpDefaultsAreTheRuns) {
  const RunConfig run;
  const SngpConfig s = dynamics_config_from(run);
  const SngpConfig own;
  EXPECT_SAME_DEFAULT(own, s, hidden);
  EXPECT_SAME_DEFAULT(own, s, features);
  EXPECT_SAME_DEFAULT(own, s, lr);
  EXPECT_SAME_DEFAULT(own, s, batch_size);
  EXPECT_SAME_DEFAULT(own, s, epochs);
  EXPECT_SAME_DEFAULT(own, s, ridge);
  EXPECT_SAME_DEFAULT(own, s, input_scale);
  EXPECT_SAME_DEFAULT(own, s, refit_beta);
  EXPECT_SAME_DEFAULT(own, s, variance_normaliser_quantile);
  EXPECT_SAME_DEFAULT(own, s, normalise_input_layer);
  EXPECT_SAME_DEFAULT(own, s, spectral_c);
  EXPECT_SAME_DEFAULT(own, s, train_input_layer);
  const LearnedMdpConfig m = learned_mdp_config_from(run);
  const LearnedMdpConfig own_mdp;
  EXPECT_SAME_DEFAULT(own_mdp, m, halt_threshold);
  EXPECT_SAME_DEFAULT(own_mdp, m, snap_to_lattice);
  EXPECT_SAME_DEFAULT(own_mdp, m, halt_penalty);
}

TEST(Defaults, DqnDatasetAndBehaviourCloningDefaultsAreTheRuns) {
  // The engine derives the DQN and dataset settings; an offline run builds
  // no model, so its init is cheap.
  RunConfig run;
  std::snprintf(run.run.agent, sizeof(run.run.agent), "%s", "offline");
  auto engine = testing::make_engine(run);
  const DqnConfig own;
  const DqnConfig& d = engine->dqn_cfg;
  // The engine hands the DQN its learning rate as a float (dqn.lr).
  EXPECT_EQ((float)own.adam.lr, (float)d.adam.lr) << "adam.lr differs between the component and the run's binding table";
  EXPECT_SAME_DEFAULT(own, d, batch_size);
  EXPECT_SAME_DEFAULT(own, d, gamma);
  EXPECT_SAME_DEFAULT(own, d, n_step);
  EXPECT_SAME_DEFAULT(own, d, grad_clip_norm);
  EXPECT_SAME_DEFAULT(own, d, target_sync_every);
  EXPECT_SAME_DEFAULT(own, d, net.hidden_layers);
  EXPECT_SAME_DEFAULT(own, d, net.hidden[0]);
  const DatasetConfig own_dataset;
  const DatasetConfig& ds = engine->dataset_cfg;
  EXPECT_SAME_DEFAULT(own_dataset, ds, n_step);
  EXPECT_SAME_DEFAULT(own_dataset, ds, deduplicate);
  EXPECT_SAME_DEFAULT(own_dataset, ds, exclude_lava_neighbours);
  EXPECT_SAME_DEFAULT(own_dataset, ds, gamma);
  EXPECT_SAME_DEFAULT(own_dataset, ds, goal_start_rows);
  EXPECT_SAME_DEFAULT(own_dataset, ds, bootstrap_last_step);
  const BcConfig bc = baselines_bc_config(run, engine->dqn_cfg);
  const BcConfig own_bc;
  EXPECT_SAME_DEFAULT(own_bc, bc, batch_size);
  EXPECT_SAME_DEFAULT(own_bc, bc, beta);
  EXPECT_SAME_DEFAULT(own_bc, bc, grad_clip_norm);
}

}  // namespace
}  // namespace maorl
