// The command line's one error convention (README "Exit status"): a single
// "maorl: error: ..." line on stderr and the exit code, 1 for a runtime error
// and 2 for a usage error. Every command reports through these two functions.
#pragma once

#include "core/status.h"

namespace maorl {

inline constexpr int kExitRuntime = 1;
inline constexpr int kExitUsage = 2;

// Prints the status's message as the error line; returns exit_code.
int cli_error(int exit_code, const Status& status);
// The same from a format string.
[[gnu::format(printf, 2, 3)]] int cli_errorf(int exit_code, const char* format, ...);

}  // namespace maorl
