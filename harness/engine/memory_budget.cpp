#include "harness/engine/memory_budget.h"

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <unistd.h>

namespace maorl {
namespace {

constexpr int64_t kMiB = 1 << 20;

// Which keys size each arena of the plan (harness/engine/engine.cpp engine_plan,
// harness/agents*.cpp agents_plan), so the refusal says what to lower.
const char* keys_sizing(const char* component) {
  struct Entry {
    const char* component;
    const char* keys;
  };
  static const Entry kEntries[] = {
      {"run", "dqn.batch_size, env.max_steps or dqn.replay_capacity"},
      {"env", "env.max_steps"},
      {"dataset", "dataset.n_step"},
      {"dqn", "dqn.hidden, dqn.hidden_layers or dqn.batch_size"},
      {"replay", "dqn.replay_capacity"},
      {"model", "sngp.features, sngp.hidden or sngp.batch_size"},
      {"align", "align.ring_capacity, align.ood_capacity, align.lengthscale, align.truncation or nsa.queue_capacity"},
  };
  for (const Entry& e : kEntries) {
    if (std::strcmp(e.component, component) == 0) return e.keys;
  }
  return "the settings of that component";
}

}  // namespace

Status memory_limit(MemoryLimit* out) {
  const char* text = std::getenv(kMemoryLimitVariable);
  if (text != nullptr && text[0] != '\0') {
    errno = 0;
    char* end = nullptr;
    const long long mib = std::strtoll(text, &end, 10);
    if (errno != 0 || end == text || *end != '\0' || mib < 1 || mib > (INT64_MAX / kMiB)) {
      return Status::error("%s = '%s' is not a positive whole number of MiB", kMemoryLimitVariable, text);
    }
    out->bytes = (int64_t)mib * kMiB;
    out->source = "set by --memory-limit or " "MAORL_MEMORY_LIMIT_MB";
    return Status::ok();
  }
  // Half the machine: a sweep runs several jobs at once and the OS, the
  // build and the other jobs need the rest (docs/decisions.md).
  const long pages = sysconf(_SC_PHYS_PAGES);
  const long page_bytes = sysconf(_SC_PAGESIZE);
  out->bytes = pages > 0 && page_bytes > 0 ? (int64_t)pages * page_bytes / 2 : INT64_MAX;
  out->source = "half the physical memory";
  return Status::ok();
}

Status check_memory_budget(const MemoryPlan& plan) {
  MemoryLimit limit;
  MAORL_TRY(memory_limit(&limit));
  const int64_t total = plan.total_bytes();
  if (total <= limit.bytes) return Status::ok();
  int largest = 0;
  for (int i = 1; i < plan.count(); ++i) {
    if (plan.entry(i).bytes > plan.entry(largest).bytes) largest = i;
  }
  const MemoryPlanEntry& entry = plan.entry(largest);
  return Status::error(
      "the memory plan needs %.1f MiB, above the limit of %.1f MiB (%s; raise it with --memory-limit MIB); its "
      "largest component is '%s' with %.1f MiB: lower %s",
      (double)total / kMiB, (double)limit.bytes / kMiB, limit.source, entry.component,
      (double)entry.bytes / kMiB, keys_sizing(entry.component));
}

}  // namespace maorl
