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

namespace maorl {

void pin_numeric_environment();

}  // namespace maorl
