#pragma once
// `kessel calibrate CONFIG.json [--threads N] [--checkpoint FILE]`: one SMC calibration of
// Windkessel parameters (paper section 3.2) writing a reproducible posterior HDF5 file plus the
// MAP and posterior-mean models as svZeroDSolver inputs (<output stem>_map.json,
// <output stem>_mean.json). calibrate_help(): the text of `kessel calibrate --help`.
#include <string>

namespace kessel::app {

int calibrate_command(int argc, char** argv);
std::string calibrate_help();

}  // namespace kessel::app
