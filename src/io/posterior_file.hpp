#pragma once
// The posterior file of `kessel calibrate`: one netCDF4-compatible HDF5 file in
// ArviZ's InferenceData layout, so that every group opens directly with
//   xr.open_dataset(path, group="posterior", engine="h5netcdf")
// (or az.from_netcdf(path); smc_stages and smc_particles are kessel's own groups).
//
// Layout, for d parameters, n draws, m observables, S stages and N particles (groups in this
// order; every dimension has a coordinate variable of its name, see io/netcdf_h5.hpp):
//   /                      attributes config (the resolved config as JSON text), kessel_version,
//                          warnings (strings), seed (int64), log_evidence (double), then
//                          PosteriorData::attributes in key order
//   /posterior             theta (chain, draw, parameter)
//   /sample_stats          log_likelihood (chain, draw), log_prior (chain, draw)
//   /smc_stages            zeta, beta, ess, acceptance_rate, log_evidence_increment (double),
//                          mcmc_steps, evaluations, failed_evaluations, surrogate_evaluations,
//                          screened (int64), all (stage)
//   /smc_particles         theta (particle, parameter), log_weight (particle),
//                          log_likelihood (particle), log_prior (particle)
//   /observed_data         y (observable), sigma (observable); per waveform w (its samples are
//                          also entries of `observable`): waveform_w, waveform_w_sigma (time_w),
//                          attribute variable
//   /posterior_predictive  y (chain, draw, observable); waveform_w (chain, draw, time_w)
// Coordinates: time_w = the waveform's sample times (s from the cycle's start);
// chain = [0] (SMC gives one chain of equal-weight draws), draw = 0…n−1,
// stage = 0…S−1, particle = 0…N−1 (int64); parameter and observable are the names (strings).
//
// Array layout: the matrices are Eigen's column-major with one column per draw or particle
// (d × n, m × n, d × N), i.e. smc::ParticleCloud::theta's layout; its memory is then exactly the
// row-major (draw, parameter) / (particle, parameter) array the file stores, so nothing is
// transposed.
//
// Reproducible: the same PosteriorData gives a byte-identical file (no timestamps, pinned HDF5
// format, fixed order). Atomic: written to path + ".tmp" and renamed; on any error nothing is left
// behind. Thread safety: write_posterior_file may be called from any thread; calls are
// serialized (Debian's HDF5 is not thread-safe). PosteriorData is a plain value.
#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "io/netcdf_h5.hpp"

namespace kessel::io {

// One tempering stage (stage 0 = the draw from the prior).
struct PosteriorStage {
  double zeta = 0.0;             // ζ after the stage's reweighting
  double ess = 0.0;              // effective sample size after reweighting
  double acceptance_rate = 0.0;  // accepted / proposed over the stage's MCMC moves
  std::int64_t mcmc_steps = 0;
  std::int64_t evaluations = 0;         // likelihood calls
  std::int64_t failed_evaluations = 0;  // of which failed
  double log_evidence_increment = 0.0;
  std::int64_t surrogate_evaluations = 0;  // delayed acceptance: calls of the surrogate ℓ̃
  std::int64_t screened = 0;               // ... proposals it rejected
  double beta = 1.0;  // fidelity exponent after the stage (multifidelity tempering; else 1)
};

// A waveform observation: entries [first, first + times.size()) of the observables.
struct PosteriorWaveform {
  std::string variable;  // e.g. "pressure:INFLOW:branch0_seg0"
  std::vector<double> times;
  int first = 0;
};

struct PosteriorData {
  std::vector<std::string> parameter_names;   // d, unique (e.g. "RCR_0", "RCR_0+RCR_1")
  std::vector<std::string> observable_names;  // m, unique

  Eigen::MatrixXd draws;                // d × n: column k = draw k, equally weighted, ζ = 1
  Eigen::VectorXd draw_log_likelihood;  // n
  Eigen::VectorXd draw_log_prior;       // n
  Eigen::MatrixXd predictive;           // m × n: column k = observables of draw k

  Eigen::VectorXd observed;  // m, y
  Eigen::VectorXd sigma;     // m, the likelihood's standard deviations
  std::vector<PosteriorWaveform> waveforms;  // also written over their own time dimension

  std::vector<PosteriorStage> stages;       // S, in order
  Eigen::MatrixXd particle_theta;           // d × N, the final weighted cloud
  Eigen::VectorXd particle_log_weight;      // N, unnormalized (−∞ = zero weight)
  Eigen::VectorXd particle_log_likelihood;  // N (−∞ = failed evaluation)
  Eigen::VectorXd particle_log_prior;       // N (their sum's largest is the MAP)

  std::string config;  // the resolved config, JSON text
  std::string kessel_version = KESSEL_VERSION;
  std::string warnings;  // one warning per line, empty if none
  std::int64_t seed = 0;
  double log_evidence = 0.0;
  // More root attributes (e.g. "snr"); names must differ from the five above.
  std::map<std::string, netcdf::Attribute> attributes;

  // False, with the offending field and sizes in *why, if the sizes or names do not fit together.
  bool validate(std::string* why) const;
};

// Writes data to path atomically. Throws std::invalid_argument if !data.validate() (nothing is
// written), io::InputError if path (or path.tmp) cannot be created or renamed into place, and
// netcdf::Hdf5Error if HDF5 fails while writing.
void write_posterior_file(const std::string& path, const PosteriorData& data);

}  // namespace kessel::io
