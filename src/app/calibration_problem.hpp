#pragma once
// The `kessel calibrate` config as a typed calibration problem (paper section 3.2): which model
// parameters θ moves and how (app/parameter_map.hpp), their prior, the observables and the data
// with their σ, and the SMC settings. read_calibration_problem() parses and checks everything
// (io::InputError naming the file and the JSON path) and loads the model; nothing is simulated.
//
// "parameters" is either the paper's object form {"kind", "groups", "prior"} — kind
// "log_total_resistance" (θ = ln(Rp + Rd) per RCR outlet, default prior U(7, 13)) or "log_scale"
// (one θ per group of RCR outlets, R = R_file·e^θ, default U(−1, 1)); Rd/Rp and Rd·C held — or a
// list of {"block" | "blocks", "name", "transform", "prior"} entries, one per θ_k.
// "observations": "quantities" [{variable, stat, value | values, sigma, times}] or "data" (a
// CSV file, io/measurements.hpp), and "values", "snr", "from_model" as before; a quantity
// without sigma has σ = |y|/√SNR.
#include <cmath>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "app/parameter_map.hpp"
#include "io/svzerod_model.hpp"
#include "lpn/observables.hpp"
#include "smc/options.hpp"
#include "smc/prior.hpp"

namespace kessel::app {

// σ's floor, given or |y|/√SNR: (y − ŷ)/σ stays far from overflow for any |y − ŷ| up to 1e50, so
// a tiny σ gives a small likelihood, never a −∞ that reads as a failed forward solve.
inline constexpr double kMinSigma = 1e-100;

// The keys of each config section (the one list of each).
inline const std::set<std::string> kCalibrateKeys = {"model", "parameters", "observations", "smc",
                                                     "output"};
inline const std::set<std::string> kParameterObjectKeys = {"kind", "groups", "prior"};
inline const std::set<std::string> kParameterKeys = {"block", "blocks", "name", "transform",
                                                     "prior"};
inline const std::set<std::string> kObservationKeys = {"quantities", "data", "values", "from_model",
                                                       "snr"};
inline const std::set<std::string> kQuantityKeys = {"variable", "stat",  "value",
                                                    "values",   "sigma", "times"};
inline const std::set<std::string> kSmcKeys = {
    "particles", "ess_target",  "resampling",         "kernel",   "mcmc_steps", "seed",
    "threads",   "coarse_grid", "delayed_acceptance", "two_grid", "surrogate_tempering",
    "runs",      "particles_per_run", "waste_free"};
// The old names of smc.coarse_grid, still accepted (giving two that differ is an error).
inline const std::vector<std::string> kCoarseGridAliases = {"delayed_acceptance", "two_grid"};

// One θ_k.
struct CalibrationParameter {
  std::string name;  // in the posterior: "RCR_0.Rp", "RCR_1+RCR_2.Rd"; object form "RCR_0"
  std::vector<std::string> blocks;
  std::string
      element_parameter;  // as the model file spells it ("Rp", "R_poiseuille[1]"), or "Rp+Rd"
  std::string transform;  // "identity" | "log" | "log_scale"
  smc::Marginal prior;
};

// One observed quantity: a statistic of a variable over the last cycle, or its waveform.
struct ObservationSpec {
  std::string variable;
  std::string stat;           // "min" | "max" | "amplitude" | "mean" | "waveform"
  std::vector<double> times;  // waveform: seconds from the cycle's start, increasing, in [0, T]
  bool sigma_given = false;   // else σ = |y|/√SNR
  int first = 0;              // its first entry in the flat observable list
  int size() const { return stat == "waveform" ? static_cast<int>(times.size()) : 1; }
};

struct CalibrationConfig {
  std::string file;                // the config file (for messages and relative paths)
  nlohmann::json source;           // the config as read
  int threads_requested = 0;       // --threads as given (0: smc.threads, else all cores)
  std::string model_path;          // resolved
  std::string model_written;       // as written in the config (recorded in the output)
  std::string data_model_path;     // from_model given as a model file: resolved; else empty
  std::string data_model_written;  // ... as written
  std::string data_file_written;   // observations.data as written, or empty
  std::string kind = "log_total_resistance";  // the object form's kind, or "list"
  std::vector<CalibrationParameter> parameters;
  std::vector<ObservationSpec> quantities;
  std::vector<lpn::Observable> observables;   // flat: one per observed value
  std::vector<std::string> observable_names;  // flat: "max:pressure:…", "waveform:flow:…@0.25"
  std::vector<double> values;  // observed y, flat (given, or from the model when from_model)
  std::vector<double> sigma;   // flat; NaN where σ = |y|/√SNR (filled in with the data)
  bool from_model = false;
  double snr = 100.0;
  smc::SmcOptions smc;  // smc.particles here is per run
  // smc.runs: K independent SMC runs (smc/runs.hpp), the chains of the diagnostics; default 4.
  // smc.particles (default 10000) is their total, N/K each, or smc.particles_per_run each.
  int runs = 4;
  // smc.coarse_grid (aliases smc.delayed_acceptance, smc.two_grid): the delayed-acceptance
  // surrogate ℓ̃ solves on every k-th time step of the file's grid and hands its periodic state
  // to the full solve of the same θ, whose every solve starts from the periodic state on that
  // grid (lpn::PeriodicOptions::two_grid); 0 = off. "auto" or true (default): k = min(16, steps
  // per cycle / 50), off below 2.
  int coarse_grid = 0;
  // smc.surrogate_tempering (default: on with delayed acceptance): ζ tempers ℓ̃ alone, then β
  // bridges to ℓ at ζ = 1 (smc/sampler.hpp, multifidelity tempering).
  bool surrogate_tempering = false;
  std::string output = "posterior.h5";  // resolved
  std::string output_written;           // as written (or the default)
};

struct CalibrationProblem {
  CalibrationConfig config;
  io::LoadedModel loaded;
  std::vector<ParameterTarget> targets;  // one per parameter, for ParameterMap
};

// Parses and checks a config and loads its model (threads: --threads, 0 = from the config), or
// takes the model's document as given (model: not null; then config.model names it only).
CalibrationProblem read_calibration_problem(const nlohmann::json& config, const std::string& file,
                                            int threads, const nlohmann::json* model = nullptr);

// The product prior of the parameters' marginals.
smc::IndependentPrior make_prior(const CalibrationConfig& config);

// The config with every default filled in and the observed values as used (synthetic ones
// included), recorded in the output for reproducibility.
nlohmann::json resolved_config(const CalibrationConfig& config);

// A path as written in a config file, resolved against the config's folder.
std::string resolve_path(const std::string& config_file, const std::string& path);

}  // namespace kessel::app
