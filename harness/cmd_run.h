// Subcommands of the maorl binary that run the engine. Each takes argv with
// argv[0] = the subcommand name and returns the process exit status
// (0 success, 1 runtime error, 2 usage error).
#pragma once

namespace maorl {

int cmd_run(int argc, char** argv);
int cmd_resume(int argc, char** argv);
int cmd_verify(int argc, char** argv);
int cmd_plan(int argc, char** argv);
// Prints the resolved configuration (TOML), or with --reference the key table.
int cmd_config(int argc, char** argv);

}  // namespace maorl
