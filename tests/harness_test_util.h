// Helpers shared by the harness tests: build configurations and engines in
// process, and run the maorl binary.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <sys/wait.h>
#include <unistd.h>
#include <vector>

#include "harness/engine/engine.h"
#include "harness/engine/run_config.h"

namespace maorl::testing {

// CTest's run-wide model cache (tests/CMakeLists.txt, D90), or null when the
// test runs outside CTest.
inline const char* test_model_cache() {
  const char* cache = std::getenv("MAORL_TEST_MODEL_CACHE");
  return cache != nullptr && cache[0] != '\0' ? cache : nullptr;
}

inline RunConfig make_config(const char* env, const char* agent, int64_t seed, int32_t episodes) {
  RunConfig config;
  std::snprintf(config.run.env, sizeof(config.run.env), "%s", env);
  apply_layout_defaults(&config);
  std::snprintf(config.run.agent, sizeof(config.run.agent), "%s", agent);
  config.run.seed = seed;
  config.run.episodes = episodes;
  // CTest's run-wide model cache (tests/CMakeLists.txt, D90): a test that
  // fits the model another test of this run fitted reads that fit instead.
  // The folder is not part of the run's identity, so no hash moves.
  if (const char* cache = test_model_cache(); cache != nullptr) {
    std::snprintf(config.sngp.model_cache, sizeof(config.sngp.model_cache), "%s", cache);
  }
  return config;
}

inline std::unique_ptr<Engine> make_engine(const RunConfig& config) {
  std::unique_ptr<Engine> engine(new Engine());
  Status status = engine_init(config, true, engine.get());
  if (!status.is_ok()) {
    std::fprintf(stderr, "engine_init failed: %s\n", status.message());
    std::abort();
  }
  return engine;
}

inline std::string temp_dir(const char* tag) {
  std::string pattern = std::string("/tmp/maorl_") + tag + "_XXXXXX";
  char* dir = mkdtemp(pattern.data());
  if (dir == nullptr) std::abort();
  return dir;
}

struct CommandResult {
  int exit_code;
  std::string output;  // stdout and stderr together
};

inline CommandResult run_maorl(const std::string& args) {
  const std::string command = std::string(MAORL_BINARY_DIR) + "/harness/maorl " + args + " 2>&1";
  CommandResult result{-1, ""};
  FILE* pipe = popen(command.c_str(), "r");
  if (pipe == nullptr) return result;
  char buffer[4096];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof(buffer), pipe)) > 0) result.output.append(buffer, n);
  const int status = pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

inline std::string read_text(const std::string& path) {
  std::string text;
  FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return text;
  char buffer[4096];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof(buffer), f)) > 0) text.append(buffer, n);
  std::fclose(f);
  return text;
}

// metrics.csv without its last column (wall time), which tests ignore.
inline std::string metrics_without_wall_time(const std::string& text) {
  std::string out;
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    const std::string line = text.substr(start, end - start);
    const size_t comma = line.find_last_of(',');
    out += line.substr(0, comma) + "\n";
    start = end + 1;
  }
  return out;
}

// The state hash of every episode's metrics row, and the last state hash,
// of the run `config` from start to end in one engine.
inline std::vector<uint64_t> run_hashes(const RunConfig& config) {
  auto engine = make_engine(config);
  std::vector<uint64_t> hashes;
  EpisodeMetrics m{};
  while (!engine_finished(*engine)) {
    if (engine_step(*engine, &m)) hashes.push_back(m.state_hash);
  }
  hashes.push_back(engine_state_hash(*engine));
  return hashes;
}

// The state hash of every episode's metrics row, and the last state hash,
// of the run `config` cut at step `cut`: snapshot there, build a new engine
// from the snapshot's configuration, restore and run to the end. Empty when
// the run ends before the cut (nothing to resume).
inline std::vector<uint64_t> hashes_resumed_at(const RunConfig& config, int64_t cut, const std::string& snapshot_path) {
  auto engine = make_engine(config);
  std::vector<uint64_t> hashes;
  EpisodeMetrics m{};
  while (!engine_finished(*engine) && engine->run.global_step[0] < cut) {
    if (engine_step(*engine, &m)) hashes.push_back(m.state_hash);
  }
  if (engine_finished(*engine)) return {};
  if (!engine_write_snapshot(*engine, snapshot_path.c_str()).is_ok()) std::abort();
  engine.reset();
  RunConfig restored_config;
  if (!snapshot_read_config(snapshot_path.c_str(), &restored_config).is_ok()) std::abort();
  std::unique_ptr<Engine> resumed(new Engine());
  Status status = engine_init(restored_config, false, resumed.get());
  if (status.is_ok()) status = engine_restore_snapshot(*resumed, snapshot_path.c_str());
  if (!status.is_ok()) {
    std::fprintf(stderr, "resume failed: %s\n", status.message());
    std::abort();
  }
  while (!engine_finished(*resumed)) {
    if (engine_step(*resumed, &m)) hashes.push_back(m.state_hash);
  }
  hashes.push_back(engine_state_hash(*resumed));
  return hashes;
}

}  // namespace maorl::testing
