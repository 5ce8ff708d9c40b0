#pragma once
// The posterior file of `kessel calibrate`: one netCDF4-compatible HDF5 file in
// ArviZ's InferenceData layout, so that every group opens directly with
//   xr.open_dataset(path, group="posterior", engine="h5netcdf")
// (or az.from_netcdf(path); smc_stages and smc_particles are kessel's own groups).
//
// Layout, for d parameters, K chains (independent SMC runs) of n draws each, m observables, S
// stages (the longest run's) and N particles per run (groups in this order; every dimension has a
// coordinate variable of its name, see io/netcdf_h5.hpp):
//   /                      attributes config (the resolved config as JSON text), kessel_version,
//                          warnings (strings), seed (int64), log_evidence (log of the runs'
//                          mean Ẑ), log_evidence_se (its standard error: the spread of the runs'
//                          log Ẑ / √K, or for K = 1 the genealogy's), then
//                          PosteriorData::attributes in key order
//   /posterior             theta (chain, draw, parameter)
//   /sample_stats          log_likelihood (chain, draw), log_prior (chain, draw)
//   /diagnostics           rhat, ess_bulk, ess_tail, mcse_mean, mean, sd (parameter);
//                          log_evidence, log_evidence_sd (genealogy), eves (int64) (chain);
//                          genealogy_mcse_mean (chain, parameter) — smc/diagnostics.hpp
//   /smc_stages            zeta, beta, ess, acceptance_rate, log_evidence_increment, mcmc_steps,
//                          evaluations, failed_evaluations, surrogate_evaluations, screened, all
//                          (chain, stage) doubles, NaN after a shorter run's last stage
//   /smc_particles         theta (chain, particle, parameter), log_weight, log_likelihood,
//                          log_prior (chain, particle): each run's final weighted cloud
//   /observed_data         y (observable), sigma (observable); per waveform w (its samples are
//                          also entries of `observable`): waveform_w, waveform_w_sigma (time_w),
//                          attribute variable
//   /posterior_predictive  y (chain, draw, observable); waveform_w (chain, draw, time_w)
// Coordinates: time_w = the waveform's sample times (s from the cycle's start);
// chain = 0…K−1, draw = 0…n−1, stage = 0…S−1, particle = 0…N−1 (int64); parameter and observable
// are the names (strings).
//
// Array layout: the matrices are Eigen's column-major with one column per draw or particle,
// chain after chain (d × Kn, m × Kn, d × KN; column k·n + j = draw j of chain k), i.e.
// smc::ParticleCloud::theta's layout; its memory is then exactly the row-major (chain, draw,
// parameter) / (chain, particle, parameter) array the file stores, so nothing is transposed.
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

// Convergence diagnostics and Monte-Carlo errors (smc/diagnostics.hpp).
struct PosteriorDiagnostics {
  Eigen::VectorXd rhat, ess_bulk, ess_tail, mcse_mean, mean, sd;  // d each, over all chains
  Eigen::VectorXd chain_log_evidence;     // K, log Ẑ of each run
  Eigen::VectorXd chain_log_evidence_sd;  // K, its sd from the run's genealogy
  std::vector<std::int64_t> chain_eves;   // K, distinct eves left in each run
  Eigen::MatrixXd genealogy_mcse_mean;    // d × K, sd of each run's posterior mean (genealogy)
  double log_evidence_se = 0.0;           // the standard error of log_evidence
};

struct PosteriorData {
  std::vector<std::string> parameter_names;   // d, unique (e.g. "RCR_0", "RCR_0+RCR_1")
  std::vector<std::string> observable_names;  // m, unique

  int chains = 1;                       // K: draws, predictive and particles are K equal blocks
  Eigen::MatrixXd draws;                // d × Kn: column k·n + j = draw j of chain k, ζ = 1
  Eigen::VectorXd draw_log_likelihood;  // Kn
  Eigen::VectorXd draw_log_prior;       // Kn
  Eigen::MatrixXd predictive;           // m × Kn: the observables of each draw

  Eigen::VectorXd observed;  // m, y
  Eigen::VectorXd sigma;     // m, the likelihood's standard deviations
  std::vector<PosteriorWaveform> waveforms;  // also written over their own time dimension

  std::vector<std::vector<PosteriorStage>> stages;  // K runs' stages, in order
  Eigen::MatrixXd particle_theta;           // d × KN, each run's final weighted cloud
  Eigen::VectorXd particle_log_weight;      // KN, unnormalized (−∞ = zero weight)
  Eigen::VectorXd particle_log_likelihood;  // KN (−∞ = failed evaluation)
  Eigen::VectorXd particle_log_prior;       // KN (their sum's largest is the MAP)
  PosteriorDiagnostics diagnostics;

  std::string config;  // the resolved config, JSON text
  std::string kessel_version = KESSEL_VERSION;
  std::string warnings;  // one warning per line, empty if none
  std::int64_t seed = 0;
  double log_evidence = 0.0;
  // More root attributes (e.g. "snr"); names must differ from the fixed ones above.
  std::map<std::string, netcdf::Attribute> attributes;

  // False, with the offending field and sizes in *why, if the sizes or names do not fit together.
  bool validate(std::string* why) const;
};

// Writes data to path atomically. Throws std::invalid_argument if !data.validate() (nothing is
// written), io::InputError if path (or path.tmp) cannot be created or renamed into place, and
// netcdf::Hdf5Error if HDF5 fails while writing.
void write_posterior_file(const std::string& path, const PosteriorData& data);

}  // namespace kessel::io
