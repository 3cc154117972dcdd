// The table of maorl subcommands.
#pragma once

#include "harness/cli/cmd_align.h"
#include "harness/cli/cmd_env.h"
#include "harness/report/cmd_figures.h"
#include "harness/cli/cmd_model.h"
#include "harness/cli/cmd_profile.h"
#include "harness/cli/cmd_run.h"
#include "harness/sweep/cmd_sweep.h"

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
    {"model", cmd_model},
    {"sweep", cmd_sweep},
    {"align", cmd_align},
    {"figures", cmd_figures},
    {"profile", cmd_profile},
};

}  // namespace maorl
