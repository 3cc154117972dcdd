// Pins the parts of the numeric environment that would otherwise depend on
// the machine rather than on the binary:
//  - Eigen's blocked matrix products choose their block sizes from the CPU
//    cache sizes it queries at run time; a different blocking sums in a
//    different order and changes the last bits. We fix the sizes it assumes.
//  - Vectorised reductions peel a number of leading elements that depends
//    on the address's alignment; engine buffers therefore all come from
//    64-byte aligned arenas (never the stack) before Eigen sees them.
// Called once by engine_init; harmless to call again.
#pragma once

#include "core/status.h"

namespace maorl {

void pin_numeric_environment();

// The -march level this binary was built for (CMake's MAORL_ISA, with
// "auto" resolved at configure time), e.g. "x86-64-v4". Golden state hashes
// are pinned per level.
const char* build_isa_name();

// Fails with a one-line message when the CPU running the binary lacks the
// instruction-set level it was built for, so a build moved to an older
// machine stops with an explanation instead of an illegal instruction.
// "native" and unknown names are not checked.
Status check_cpu_supports_build_isa();

}  // namespace maorl
