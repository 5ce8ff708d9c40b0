#pragma once
// One SMC calibration run with its outputs (paper section 3.2): the sampler on a
// WindkesselCalibration, a progress line per tempering stage, the posterior HDF5 file, the MAP
// and posterior-mean models, and the summary table. Shared by `kessel calibrate` and the two SMC
// stages of `kessel pipeline`. Root attributes of the file besides io/posterior_file.hpp's: snr,
// synthetic_data ("true" | "false"), truth (synthetic data only: θ behind the data as a JSON
// array, null where the data model has no value), then CalibrationRunOptions::attributes.
//
// Runs: CalibrationConfig::runs independent SMC runs (smc/runs.hpp), the file's chains, with
// R̂, ESS and MCSE per parameter and log Z with its standard error (smc/diagnostics.hpp) in the
// table, the file's diagnostics group, and warnings (R̂ > 1.01, a run's log Z beyond 3 standard
// errors from the others').
//
// Checkpoints: with a checkpoint path, every run's state is written after every completed stage
// (io/smc_checkpoint.hpp); an existing checkpoint of the same identity is resumed, one of
// another identity is ignored and overwritten. A stop signal (app/signals.hpp) ends the run at
// the next stage boundary with RunStatus::kStopped; resuming then gives the same bytes as an
// uninterrupted run. The checkpoint is kept after success (a rerun then only rewrites outputs).
#include <cstdint>
#include <map>
#include <string>

#include "app/log.hpp"
#include "app/windkessel_calibration.hpp"
#include "io/netcdf_h5.hpp"

namespace kessel::app {

struct CalibrationRunOptions {
  std::string checkpoint;     // empty: no checkpoints
  std::uint64_t identity = 0; // hash of everything the run depends on
  std::map<std::string, io::netcdf::Attribute> attributes;  // more root attributes of the file
};

enum class RunStatus { kDone, kStopped, kFailed };

struct CalibrationRunResult {
  RunStatus status = RunStatus::kFailed;
  std::string message;     // why, unless done
  std::string map_model;   // paths written (done only)
  std::string mean_model;
  bool resumed = false;    // continued from a checkpoint
  int resumed_stage = -1;  // the checkpoint's last completed stage
  long evaluations = 0;
  double log_evidence = 0.0;     // the runs' mean log Ẑ (done only)
  double log_evidence_se = 0.0;  // its standard error
};

CalibrationRunResult run_calibration(const WindkesselCalibration& problem,
                                     const CalibrationRunOptions& options, Log& log);

// The MAP model path that run_calibration writes for an output file ("x/posterior.h5" →
// "x/posterior_map.json"), and the posterior-mean one.
std::string map_model_path(const std::string& output);
std::string mean_model_path(const std::string& output);

}  // namespace kessel::app
