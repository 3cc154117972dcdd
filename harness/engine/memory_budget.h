// The memory budget (docs/decisions.md, issue 16): a run whose memory plan
// (engine_plan, what `maorl plan` prints) exceeds the limit is refused
// before any arena is allocated, naming the plan's largest component and the
// keys that size it. The limit is MAORL_MEMORY_LIMIT_MB (MiB) when set, else
// half of the machine's physical memory. `--memory-limit MIB` of run, plan
// and profile sets that variable for the process and the ones it starts.
#pragma once

#include <cstdint>

#include "alloc/arena.h"
#include "core/status.h"

namespace maorl {

inline constexpr const char* kMemoryLimitVariable = "MAORL_MEMORY_LIMIT_MB";

struct MemoryLimit {
  int64_t bytes = 0;
  const char* source = "";  // where the limit came from, for messages
};

// The limit in force; an error if MAORL_MEMORY_LIMIT_MB is not a positive integer.
Status memory_limit(MemoryLimit* out);

// Ok when plan.total_bytes() fits the limit in force.
Status check_memory_budget(const MemoryPlan& plan);

}  // namespace maorl
