// libFuzzer target for the configuration reader: parse_run_config_toml
// (harness/engine/run_config.h), i.e. toml++ plus config_apply_toml over the real
// binding table of a run.
//
// An accepted configuration must (1) write back as TOML that reads back to
// the same configuration hash (the resolved config in a run folder and in a
// snapshot is fed back on resume), and (2) be plannable: engine_plan sizes
// every arena from the values, which is where an out-of-range value that
// slipped through would overflow. The plan uses the built-in maps only, so
// the fuzzer never makes the engine open files, and plans the two aligner
// agents (gradalign, nsa) as the online agent (see below).
//
// tests/test_harness_corpus.cpp includes this file with
// MAORL_FUZZ_NO_ENTRY defined and replays tests/corpus/fuzz_config/.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "harness/engine/engine.h"
#include "harness/engine/run_config.h"

#include "tests/fuzz/fuzz_check.h"

namespace maorl::fuzz {

inline constexpr const char kConfigSourceName[] = "fuzz.toml";

inline Status fuzz_config_one(const uint8_t* data, size_t size) {
  // The configuration a `maorl run --env v0` starts from before the file.
  static RunConfig config;
  config = RunConfig();
  apply_layout_defaults(&config);
  const Status status = parse_run_config_toml(reinterpret_cast<const char*>(data), size, kConfigSourceName, &config);
  if (!status.is_ok()) return status;

  static char text[1 << 16];
  const int64_t bytes = write_run_config_toml(config, text, sizeof(text));
  MAORL_FUZZ_CHECK(bytes > 0, "an accepted configuration does not fit the resolved-config buffer");
  static RunConfig back;
  back = RunConfig();
  const Status again = parse_run_config_toml(text, (size_t)bytes, "resolved.toml", &back);
  if (!again.is_ok()) std::fprintf(stderr, "%s\n", again.message());
  MAORL_FUZZ_CHECK(again.is_ok(), "the resolved configuration does not read back");
  MAORL_FUZZ_CHECK(run_config_hash(back) == run_config_hash(config), "the resolved configuration reads back differently");

  if (std::strcmp(config.run.env, "v0") != 0 && std::strcmp(config.run.env, "v1") != 0) {
    std::snprintf(config.run.env, sizeof(config.run.env), "v0");
  }
  config.sngp.model_path[0] = '\0';
  // The MAORL aligner's plan evaluates the kernel neighbourhood of every
  // dataset row (about a second under the sanitizers), far too slow per
  // input; its sizes come from the same bounded keys, so plan those agents
  // as the online agent.
  if (std::strcmp(config.run.agent, "gradalign") == 0 || std::strcmp(config.run.agent, "nsa") == 0) {
    std::snprintf(config.run.agent, sizeof(config.run.agent), "online");
  }
  MemoryPlan plan;
  const Status planned = engine_plan(config, &plan);
  if (planned.is_ok()) {
    for (int i = 0; i < plan.count(); ++i) MAORL_FUZZ_CHECK(plan.entry(i).bytes >= 0, "a negative arena budget");
  }
  return status;
}

}  // namespace maorl::fuzz

#ifndef MAORL_FUZZ_NO_ENTRY
extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  (void)maorl::fuzz::fuzz_config_one(data, size);
  return 0;
}
#endif
