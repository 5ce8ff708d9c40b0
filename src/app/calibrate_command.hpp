#pragma once
// `kessel calibrate CONFIG.json [--threads N]`: one SMC calibration of Windkessel parameters
// (paper section 3.2) writing a reproducible posterior HDF5 file plus the MAP and posterior-mean
// models as svZeroDSolver inputs (<output stem>_map.json, <output stem>_mean.json).
namespace kessel::app {

int calibrate_command(int argc, char** argv);

}  // namespace kessel::app
