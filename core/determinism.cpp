#include "core/determinism.h"

#include <Eigen/Core>

namespace maorl {

void pin_numeric_environment() {
  // 32 KiB L1, 1 MiB L2, 8 MiB L3: a typical x86-64-v3 server core. Only the
  // blocking heuristics read these; a wrong guess costs speed, never bits.
  Eigen::setCpuCacheSizes(32 * 1024, 1024 * 1024, 8 * 1024 * 1024);
}

}  // namespace maorl
