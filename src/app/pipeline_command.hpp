#pragma once
// `kessel pipeline CONFIG.json --workdir DIR [--threads N]`: the paper's method end to end
// (Figure 2, bottom), one folder of DIR per stage, each with its inputs, outputs and log.txt:
//   1-smc-geometric/   SMC on the geometric 0D model → posterior.h5, posterior_map.json
//   2-high-fidelity/   the evaluation at the MAP: map_model.json, rcrt.dat, windkessel.json;
//                      results.json (calibrator y/dy) from a 3D job (external: exit 75 until it
//                      exists; command: a user command writes it, used only after exit 0:
//                      app/command_process.hpp) or from a surrogate model
//   3-optimization/    Levenberg–Marquardt of the 0D parameters to results.json →
//                      optimized_model.json; errors.json (ε_P,max, ε_Q,max before and after)
//   4-smc-optimized/   SMC on the optimized model → the final posterior.h5
//   report.html, report/  the report of the folder (kessel report WORKDIR), written at the end;
//                      redone when a stage's output is newer than it; without Python or
//                      matplotlib a note, not a failure
// Every stage records the hash of its inputs and config (stage.json) and is skipped on a rerun
// when they are unchanged; SMC stages checkpoint after every tempering stage and resume.
// DIR/kessel-pipeline.json names the config that owns the workdir; another config is refused.
// DIR/kessel-pipeline.lock (app/workdir_lock.hpp) is locked before anything else in DIR is
// read or written: a second run at the same time is refused.
// Exit codes: 0 done, 1 numerical failure, 2 bad input, 75 stopped and resumable (waiting for
// high-fidelity results, or stopped by SIGTERM/SIGUSR1/SIGINT with a checkpoint written).

#include <string>

namespace kessel::app {

int pipeline_command(int argc, char** argv);
std::string pipeline_help();  // the text of `kessel pipeline --help`

}  // namespace kessel::app
