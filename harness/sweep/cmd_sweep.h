// maorl sweep: every (env, agent, seed) of a grid as its own `maorl run`
// process, J at a time, resumable, aggregated into the report's
// final-performance table (§6.1.3) with its spread over seeds; or, with
// --emit slurm, the same grid as a Slurm job array (docs/scaling.md).
#pragma once

namespace maorl {

// argv[0] is "sweep". Exit status: 0 every run finished and the table was
// written, 1 a run failed or a file could not be read or written, 2 usage.
int cmd_sweep(int argc, char** argv);

}  // namespace maorl
