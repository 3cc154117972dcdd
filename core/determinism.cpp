#include "core/determinism.h"

#include <Eigen/Core>
#include <cstring>

namespace maorl {

void pin_numeric_environment() {
  // 32 KiB L1, 1 MiB L2, 8 MiB L3: a typical x86-64-v3 server core. Only the
  // blocking heuristics read these; a wrong guess costs speed, never bits.
  Eigen::setCpuCacheSizes(32 * 1024, 1024 * 1024, 8 * 1024 * 1024);
}

const char* build_isa_name() { return MAORL_ISA_NAME; }

// Compiled for the baseline ISA so the check itself cannot fault on the CPU
// it is checking. Feature by feature rather than by level name: GCC 12
// knows __builtin_cpu_supports("x86-64-v4"), clang 14 does not.
__attribute__((target("arch=x86-64"))) Status check_cpu_supports_build_isa() {
  const char* isa = MAORL_ISA_NAME;
  __builtin_cpu_init();
  const bool v2 = __builtin_cpu_supports("sse4.2") && __builtin_cpu_supports("ssse3") &&
                  __builtin_cpu_supports("popcnt");
  const bool v3 = v2 && __builtin_cpu_supports("avx") && __builtin_cpu_supports("avx2") &&
                  __builtin_cpu_supports("fma") && __builtin_cpu_supports("bmi") && __builtin_cpu_supports("bmi2");
  const bool v4 = v3 && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                  __builtin_cpu_supports("avx512cd") && __builtin_cpu_supports("avx512dq") &&
                  __builtin_cpu_supports("avx512vl");
  bool supported = true;
  if (std::strcmp(isa, "x86-64-v4") == 0) {
    supported = v4;
  } else if (std::strcmp(isa, "x86-64-v3") == 0) {
    supported = v3;
  } else if (std::strcmp(isa, "x86-64-v2") == 0) {
    supported = v2;
  }
  if (!supported) {
    return Status::error("this maorl was built for %s, which this CPU does not support; rebuild in a fresh build "
                         "directory (MAORL_ISA=auto picks the level of the configuring CPU, or pass "
                         "-DMAORL_ISA=x86-64-v3)",
                         isa);
  }
  return Status::ok();
}

}  // namespace maorl
