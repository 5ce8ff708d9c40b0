#include "app/calibrate_command.hpp"

#include <cstdlib>
#include <iostream>

#include "app/calibration_run.hpp"
#include "app/cli.hpp"
#include "app/help.hpp"
#include "app/signals.hpp"
#include "app/windkessel_calibration.hpp"
#include "io/hash.hpp"
#include "io/input_error.hpp"
#include "io/svzerod_model.hpp"

namespace kessel::app {

namespace {

constexpr const char* kCalibrateUsage =
    "usage: kessel calibrate CONFIG.json [--threads N] [--checkpoint FILE]";

}  // namespace

std::string calibrate_help() {
  return std::string(kCalibrateUsage) +
         "\n\n"
         "One SMC calibration (paper section 3.2): the posterior file (\"output\", default\n"
         "posterior.h5) and beside it the MAP and posterior-mean models (<stem>_map.json,\n"
         "<stem>_mean.json). Paths in the config are relative to the config file.\n\n"
         "options:\n"
         "  --threads N        worker threads, 0 = all cores (default: smc.threads)\n"
         "  --checkpoint FILE  the SMC state after every stage; the same command resumes from it\n\n"
         "CONFIG.json keys (every key but model has a default; an unknown key is refused):\n" +
         calibrate_keys_help() + kExitCodesHelp +
         "reference: docs/calibrate.md; plots of the result: kessel report POSTERIOR.h5 (docs/report.md)\n";
}

int calibrate_command(int argc, char** argv) {
  const Arguments args = parse_arguments(argc, argv, {"--threads", "--checkpoint"}, 1, kCalibrateUsage);
  const int threads = args.options.count("--threads") ? parse_threads(args.option("--threads")) : 0;
  const std::string checkpoint = args.option("--checkpoint");
  if (args.options.count("--checkpoint") && checkpoint.empty())
    throw io::InputError("--checkpoint", "", "needs a file name");
  const std::string config_file = args.positional.empty() ? "" : args.positional[0];
  if (config_file.empty()) {
    std::cerr << kCalibrateUsage << "\n";
    return kExitBadInput;
  }
  const WindkesselCalibration problem(io::read_json_file(config_file), config_file, threads);
  CalibrationRunOptions options;
  options.checkpoint = checkpoint;
  // The checkpoint belongs to this config with these data and this model file.
  options.identity = io::fnv1a(problem.resolved().dump(),
                               io::hash_file(problem.config().model_path));
  install_stop_handlers();
  Log log;
  const CalibrationRunResult run = run_calibration(problem, options, log);
  if (run.status == RunStatus::kStopped) {  // resumable only from a checkpoint
    std::cerr << "kessel: " << config_file << ": " << run.message
              << (checkpoint.empty() ? "; not resumable: run with --checkpoint FILE to resume a stopped run"
                                     : "; rerun the same command to resume")
              << "\n";
    return checkpoint.empty() ? kExitNumerical : kExitResumable;
  }
  if (run.status != RunStatus::kDone) {
    std::cerr << "kessel: " << config_file << ": " << run.message << "\n";
    return kExitNumerical;
  }
  return kExitOk;
}

}  // namespace kessel::app
