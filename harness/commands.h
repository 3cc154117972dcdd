// The table of maorl subcommands.
#pragma once

#include "harness/cmd_align.h"
#include "harness/cmd_env.h"
#include "harness/cmd_run.h"

namespace maorl {

struct Command {
  const char* name;
  int (*run)(int argc, char** argv);
};

inline constexpr Command kCommands[] = {
    {"run", cmd_run},
    {"resume", cmd_resume},
    {"verify", cmd_verify},
    {"plan", cmd_plan},
    {"config", cmd_config},
    {"env", cmd_env},
    {"dataset", cmd_dataset},
    {"align", cmd_align},
};

}  // namespace maorl
