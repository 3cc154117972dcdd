// The model cache (docs/decisions.md D88): a fit read from the cache is the
// fit bit for bit; an entry that is truncated, has a flipped byte, or holds
// another configuration's fit is refused and refitted, never used; the key
// follows the data, the [sngp] keys and the seed; a run and a sweep record
// and count where each model came from; and the cache folder is not part
// of the run's identity. `maorl model train` writes and reads the same
// entries as a run.
#include <gtest/gtest.h>

#include <cstdio>
#include <memory>
#include <string>

#include "core/hash.h"
#include "core/snapshot.h"
#include "harness/agents/learned_model.h"
#include "harness_test_util.h"

namespace maorl {
namespace {

using testing::CommandResult;
using testing::read_text;
using testing::run_maorl;
using testing::temp_dir;

// A short fit of a small model: what is checked is that the cache returns
// the fit's bits, not the quality of the model.
constexpr int kEpochs = 4;
constexpr int kFeatures = 128;
constexpr int kHidden = 32;
#define SMALL_FIT " --set sngp.epochs=4 --set sngp.features=128 --set sngp.hidden=32 --set env.max_steps=150 "

struct ModelHolder {
  Arena arena;
  LearnedModel model;
};

RunConfig cache_config(int64_t seed) {
  RunConfig config = testing::make_config("v1", "gradalign", seed, 1);
  config.sngp.epochs = kEpochs;
  config.sngp.features = kFeatures;
  config.sngp.hidden = kHidden;
  return config;
}

GridWorldConfig env_of(const RunConfig& config) {
  GridWorldConfig env;
  EXPECT_TRUE(load_layout(config.run.env, &env.layout).is_ok());
  env.reward = default_reward_config(config.run.env);
  return env;
}

// The model built and not yet fitted, as a run builds it before the cache.
std::unique_ptr<ModelHolder> unfitted(const RunConfig& config) {
  std::unique_ptr<ModelHolder> holder(new ModelHolder());
  const GridWorldConfig env = env_of(config);
  int64_t rows = 0;
  Status status = learned_model_data_rows(config, env, &rows);
  if (status.is_ok()) status = holder->arena.init("model", learned_model_plan_bytes(config, rows, false) + 16 * kArenaAlignment);
  if (status.is_ok()) status = learned_model_init(config, env, rows, false, false, holder->arena, &holder->model);
  EXPECT_TRUE(status.is_ok()) << status.message();
  return holder;
}

uint64_t sngp_hash(const LearnedModel& model) {
  Hasher hasher;
  hash_state(hasher, model.dynamics, "SngpDynamics");
  return hasher.digest();
}

// The model fitted through the cache in `dir`: its state hash and source.
struct CachedFit {
  uint64_t hash = 0;
  ModelSource source = ModelSource::None;
  std::string entry;
};

CachedFit fit_through(const RunConfig& config, const std::string& dir) {
  std::unique_ptr<ModelHolder> holder = unfitted(config);
  const Status status = learned_model_fit_cached(config, dir.c_str(), &holder->model);
  EXPECT_TRUE(status.is_ok()) << status.message();
  return {sngp_hash(holder->model), holder->model.source, learned_model_cache_path(config, dir.c_str(), holder->model)};
}

uint64_t fresh_fit(const RunConfig& config) {
  std::unique_ptr<ModelHolder> holder = unfitted(config);
  EXPECT_TRUE(learned_model_train(config, &holder->model).is_ok());
  EXPECT_EQ(holder->model.source, ModelSource::Fit);
  return sngp_hash(holder->model);
}

std::string file_bytes(const std::string& path) {
  const std::string bytes = read_text(path);
  EXPECT_FALSE(bytes.empty()) << path;
  return bytes;
}

void write_bytes(const std::string& path, const std::string& bytes) {
  FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr) << path;
  ASSERT_EQ(std::fwrite(bytes.data(), 1, bytes.size(), f), bytes.size());
  std::fclose(f);
}

// One fresh fit of seed 0 shared by the tests (the fit is the slow part).
class ModelCache : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { fresh_ = fresh_fit(cache_config(0)); }
  static uint64_t fresh_;
};
uint64_t ModelCache::fresh_ = 0;

TEST_F(ModelCache, TheSecondFitIsReadAndEqualsTheFitBitForBit) {
  const std::string dir = temp_dir("model_cache_hit") + "/cache";
  const CachedFit first = fit_through(cache_config(0), dir);
  EXPECT_EQ(first.source, ModelSource::Fit);
  EXPECT_EQ(first.hash, fresh_);
  const CachedFit second = fit_through(cache_config(0), dir);
  EXPECT_EQ(second.source, ModelSource::Cache);
  EXPECT_EQ(second.hash, fresh_);
  EXPECT_EQ(second.entry, first.entry);
}

TEST_F(ModelCache, TheKeyFollowsTheSeedAndTheSngpKeysButNotOtherTables) {
  const std::string dir = temp_dir("model_cache_keys") + "/cache";
  const CachedFit base = fit_through(cache_config(0), dir);
  const CachedFit other_seed = fit_through(cache_config(1), dir);
  EXPECT_NE(other_seed.entry, base.entry);
  EXPECT_EQ(other_seed.source, ModelSource::Fit);
  EXPECT_NE(other_seed.hash, base.hash);
  RunConfig ridge = cache_config(0);
  ridge.sngp.ridge *= 2.0;
  EXPECT_NE(fit_through(ridge, dir).entry, base.entry);
  // Keys the fit does not read (the agent's, the aligner's) share the entry.
  RunConfig aligner = cache_config(0);
  aligner.align.lengthscale *= 2.0;
  const CachedFit shared = fit_through(aligner, dir);
  EXPECT_EQ(shared.entry, base.entry);
  EXPECT_EQ(shared.source, ModelSource::Cache);
  EXPECT_EQ(shared.hash, fresh_);
}

// A damaged or foreign entry under this key's name: refused, refitted, and
// the entry written again whole, so the next run reads it.
void expect_refitted(const std::string& dir, const std::string& entry, uint64_t fresh) {
  const CachedFit refit = fit_through(cache_config(0), dir);
  EXPECT_EQ(refit.source, ModelSource::Fit);
  EXPECT_EQ(refit.hash, fresh);
  const CachedFit again = fit_through(cache_config(0), dir);
  EXPECT_EQ(again.source, ModelSource::Cache);
  EXPECT_EQ(again.hash, fresh);
  EXPECT_EQ(again.entry, entry);
}

TEST_F(ModelCache, ATruncatedEntryIsRefittedNotUsed) {
  const std::string dir = temp_dir("model_cache_truncated") + "/cache";
  const CachedFit first = fit_through(cache_config(0), dir);
  const std::string bytes = file_bytes(first.entry);
  write_bytes(first.entry, bytes.substr(0, bytes.size() / 2));
  expect_refitted(dir, first.entry, fresh_);
}

TEST_F(ModelCache, AFlippedByteIsRefittedNotUsed) {
  const std::string dir = temp_dir("model_cache_flipped") + "/cache";
  const CachedFit first = fit_through(cache_config(0), dir);
  std::string bytes = file_bytes(first.entry);
  // A byte inside the SNGP parameters, far from the header and the identity text.
  bytes[bytes.size() / 2] = (char)(bytes[bytes.size() / 2] ^ 0x10);
  write_bytes(first.entry, bytes);
  expect_refitted(dir, first.entry, fresh_);
}

TEST_F(ModelCache, AnotherConfigurationsEntryIsRefittedNotUsed) {
  const std::string dir = temp_dir("model_cache_foreign") + "/cache";
  const CachedFit other = fit_through(cache_config(1), dir);
  std::unique_ptr<ModelHolder> holder = unfitted(cache_config(0));
  const std::string entry = learned_model_cache_path(cache_config(0), dir.c_str(), holder->model);
  write_bytes(entry, file_bytes(other.entry));
  expect_refitted(dir, entry, fresh_);
}

TEST(ModelCacheRuns, TheFolderIsNotPartOfTheRunsIdentity) {
  RunConfig with_cache = cache_config(0);
  std::snprintf(with_cache.sngp.model_cache, sizeof(with_cache.sngp.model_cache), "%s", "somewhere/else");
  EXPECT_EQ(run_config_hash(with_cache), run_config_hash(cache_config(0)));
}

// The run level: the same state hash with and without the cache, the
// source and key in summary.json, and a sweep counting one fit per seed over
// two variants.
TEST(ModelCacheRuns, ARunReadsTheFitAndEndsOnTheSameStateHash) {
  const std::string dir = temp_dir("model_cache_run");
  const std::string common = " --env v1 --agent gradalign --seed 3 --episodes 2" SMALL_FIT;
  const CommandResult plain = run_maorl("run" + common + " --out " + dir + "/plain");
  ASSERT_EQ(plain.exit_code, 0) << plain.output;
  const CommandResult first = run_maorl("run" + common + " --model-cache " + dir + "/cache --out " + dir + "/first");
  ASSERT_EQ(first.exit_code, 0) << first.output;
  const CommandResult second = run_maorl("run" + common + " --model-cache " + dir + "/cache --out " + dir + "/second");
  ASSERT_EQ(second.exit_code, 0) << second.output;
  const std::string hash_line = plain.output.substr(plain.output.find("state_hash="));
  EXPECT_NE(first.output.find(hash_line), std::string::npos) << first.output;
  EXPECT_NE(second.output.find(hash_line), std::string::npos) << second.output;
  EXPECT_NE(read_text(dir + "/plain/summary.json").find("\"source\": \"fit\""), std::string::npos);
  EXPECT_EQ(read_text(dir + "/plain/summary.json").find("cache_key"), std::string::npos);
  EXPECT_NE(read_text(dir + "/first/summary.json").find("\"source\": \"fit\""), std::string::npos);
  const std::string summary = read_text(dir + "/second/summary.json");
  EXPECT_NE(summary.find("\"source\": \"cache\""), std::string::npos) << summary;
  EXPECT_NE(summary.find("\"cache_key\": \""), std::string::npos) << summary;
}

TEST(ModelCacheRuns, ModelTrainWritesTheEntryARunThenReads) {
  const std::string dir = temp_dir("model_cache_train");
  const CommandResult train = run_maorl("model train --env v1 --seed 3" SMALL_FIT "--model-cache " + dir + "/cache --out " + dir + "/model");
  ASSERT_EQ(train.exit_code, 0) << train.output;
  EXPECT_NE(train.output.find("model cache: wrote entry " + dir + "/cache/"), std::string::npos) << train.output;
  const CommandResult again = run_maorl("model train --env v1 --seed 3" SMALL_FIT "--model-cache " + dir + "/cache --out " + dir + "/model2");
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("model cache: read entry " + dir + "/cache/"), std::string::npos) << again.output;
  const CommandResult run = run_maorl("run --env v1 --agent gradalign --seed 3 --episodes 1" SMALL_FIT "--model-cache " + dir +
                                      "/cache --out " + dir + "/run");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(read_text(dir + "/run/summary.json").find("\"source\": \"cache\""), std::string::npos);
}

TEST(ModelCacheRuns, ASweepFitsEachSeedOnceOverItsVariants) {
  const std::string dir = temp_dir("model_cache_sweep");
  const std::string variants = dir + "/variants.toml";
  write_bytes(variants, "[variant.plain]\n[variant.every2]\nalign.every = 2\n[variant.every4]\nalign.every = 4\n");
  const CommandResult sweep = run_maorl("sweep --envs v1 --agents gradalign --seeds 0-1 --episodes 2 --jobs 2" SMALL_FIT
                                        "--variants " + variants + " --out " + dir + "/sweep");
  ASSERT_EQ(sweep.exit_code, 0) << sweep.output;
  EXPECT_NE(sweep.output.find("model_fits=2\nmodel_cache_reads=4\n"), std::string::npos) << sweep.output;
  const CommandResult none = run_maorl("sweep --envs v1 --agents gradalign --seeds 0 --episodes 2" SMALL_FIT
                                       "--model-cache none --out " + dir + "/none");
  ASSERT_EQ(none.exit_code, 0) << none.output;
  EXPECT_NE(none.output.find("model_fits=1\nmodel_cache_reads=0\n"), std::string::npos) << none.output;
}

}  // namespace
}  // namespace maorl
