#pragma once
// One Bayesian Windkessel calibration (paper section 3.2): the `kessel calibrate` config, the
// parameterization θ of the RCR outlets, the observables and the Gaussian likelihood that the
// SMC engine samples. Blood-specific glue between lpn (forward model) and smc (sampler).
//
// θ per group (section 3.2.1): kind "log_total_resistance": θ = ln(Rp + Rd) of the group's one
// outlet; kind "log_scale": R_k = R_k,file·e^θ for every outlet k of the group. Either way the
// ratio Rd/Rp and the time constant τ = Rd·C stay at the file's values.
// Likelihood: y_i ~ N(m_i(θ), σ_i²) independently, σ_i = |y_i|/√SNR (SNR_i = y_i²/σ_i²),
// normalizing constant included; a failed forward solve is ℓ = −∞.
#include <atomic>
#include <memory>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "io/svzerod_model.hpp"
#include "lpn/observables.hpp"
#include "lpn/periodic.hpp"
#include "smc/likelihood.hpp"
#include "smc/options.hpp"

namespace kessel::app {

// The keys of a config's "smc" object.
inline const std::set<std::string> kSmcKeys = {"particles", "ess_target", "resampling", "kernel",
                                               "mcmc_steps", "seed", "threads", "warm_start",
                                               "delayed_acceptance", "two_grid",
                                               "surrogate_tempering"};

struct ParameterGroup {
  std::string name;          // "RCR_0" or "RCR_0+RCR_1"
  std::vector<int> outlets;  // indices into ForwardModel::windkessels()
  double lower = 0.0, upper = 0.0;
};

struct ObservableSpec {
  std::string variable;
  std::string stat;  // "min" | "max" | "mean"
  lpn::Observable observable;
};

struct CalibrationConfig {
  std::string file;        // the config file (for messages and relative paths)
  std::string model_path;  // resolved
  std::string model_written;       // as written in the config (recorded in the output)
  std::string data_model_path;     // from_model given as a model file: resolved; else empty
  std::string data_model_written;  // ... as written
  std::string kind = "log_total_resistance";
  std::vector<ParameterGroup> groups;
  std::vector<ObservableSpec> quantities;
  std::vector<double> values;  // observed y (given, or from the model when from_model)
  bool from_model = false;
  double snr = 100.0;
  smc::SmcOptions smc;
  bool warm_start = false;  // smc.warm_start: MCMC proposals start from their parent's periodic state
  // smc.delayed_acceptance: the surrogate ℓ̃ takes every k-th time step of the file's grid; 0 =
  // off. "auto" or true (default): k = min(16, steps per cycle / 50), off below 2.
  int delayed_acceptance = 0;
  // smc.two_grid (same values): every full solve starts from the periodic state on every k-th
  // time step (lpn::PeriodicOptions::two_grid); 0 = off. Not with warm_start's payloads.
  int two_grid = 0;
  // smc.surrogate_tempering (default: on with delayed acceptance): ζ tempers ℓ̃ alone, then β
  // bridges to ℓ at ζ = 1 (smc/sampler.hpp, multifidelity tempering).
  bool surrogate_tempering = false;
  std::string output = "posterior.h5";  // resolved
  std::string output_written;            // as written (or the default)
  nlohmann::json resolved;               // the config with every default filled in
};

// The calibration problem: model, parameterization, observations, likelihood. Immutable after
// construction and shared by all threads; per-thread scratch lives in `scratch_`.
class WindkesselCalibration final : public smc::LogLikelihood {
 public:
  // Parses and validates the config (throws io::InputError naming file and key), loads the
  // model, and computes synthetic data when from_model.
  WindkesselCalibration(const nlohmann::json& config, const std::string& file, int threads);

  const CalibrationConfig& config() const { return config_; }
  const io::LoadedModel& model() const { return loaded_; }
  int dimension() const { return static_cast<int>(config_.groups.size()); }
  std::vector<std::string> parameter_names() const;
  // θ at the model file's values.
  std::vector<double> file_theta() const;
  // θ that generated synthetic data (from_model): the model file's values, or those of the data
  // model file; empty for observed data.
  const std::vector<double>& truth() const { return truth_; }
  const std::vector<double>& sigma() const { return sigma_; }

  // The model's parameter vector for θ.
  void apply(const double* theta, std::vector<double>& params) const;
  // Observables at θ with the periodic-steady-state solver; false if the solve failed.
  bool observe(const double* theta, int thread_id, double* out,
               const lpn::PeriodicStart& start = {}, lpn::PeriodicSummary* summary = nullptr) const;
  // The same on the delayed-acceptance surrogate's grid and periodic tolerance, cold; with
  // transfer (lpn::transfer_size doubles) at the full tolerance, leaving its periodic state there.
  bool observe_coarse(const double* theta, int thread_id, double* out, double* transfer = nullptr) const;
  // ℓ of the observables out (Gaussian, normalizing constant included).
  double log_likelihood_of(const double* out) const;
  double evaluate(const double* theta, int d, int thread_id) const override;
  // Payloads (smc::BatchPayloads), kept per particle by the SMC engine:
  //   [1 if the observables are valid, the observables (m)] — those that gave the particle's ℓ,
  //   so the posterior predictive needs no second solve — then, with warm starts,
  //   [1 if valid, θ_ref (d), lpn payload], θ_ref where the payload's G and M were computed; a
  //   parent within kWarmReach of θ_ref in every θ_k starts the solve (lpn::PeriodicStart), else
  //   it starts cold.
  int payload_size() const override;
  // The observables a payload holds, or null if it holds none.
  const double* stored_observables(const double* payload) const;
  bool warm_starts() const { return lpn_payload_ > 0; }
  double evaluate_warm(const double* theta, int d, int thread_id, const double* parent,
                       double* payload) const override;
  // Delayed acceptance (smc/mcmc.hpp): the same likelihood on a grid of every k-th time step
  // (config().delayed_acceptance = k), or null when off.
  const smc::LogLikelihood* surrogate() const override { return coarse_.get(); }
  // The surrogate's handoff (smc::LogLikelihood::handoff_size): when delayed acceptance and
  // two-grid starts share the grid, the full solve of θ starts from the surrogate's coarse state.
  double evaluate_handoff(const double* theta, int d, int thread_id, const double* parent,
                          double* payload, const double* handoff) const override;
  double surrogate_cost() const override;
  // Evaluations so far that started warm, and of those the ones that fell back to a cold start.
  long warm_evaluations() const { return warm_evaluations_; }
  long warm_fallbacks() const { return warm_fallbacks_; }
  // Full solves whose two-grid start did not converge and that were redone cold.
  long transfer_fallbacks() const { return transfer_fallbacks_; }
  static constexpr double kWarmReach = 1.0;
  // The model file's JSON with the Windkessel values for θ (a ready-to-run svZeroDSolver input).
  nlohmann::json model_json(const double* theta) const;

 private:
  class Coarse;
  struct Scratch {
    std::unique_ptr<lpn::Workspace> ws;
    std::vector<double> params, out, transfer;  // transfer: the surrogate's, when nothing takes it
  };
  CalibrationConfig config_;
  io::LoadedModel loaded_;
  std::unique_ptr<lpn::ForwardModel> forward_;
  std::vector<lpn::Observable> observables_;
  std::vector<double> sigma_;
  double log_normalizer_ = 0.0;  // −Σ ln(σ_i √(2π))
  lpn::PeriodicOptions periodic_;
  std::vector<double> truth_;
  mutable std::vector<Scratch> scratch_;
  int lpn_payload_ = 0;  // lpn::payload_size, 0 if warm starts are off
  int handoff_size_ = 0;  // lpn::transfer_size when the surrogate hands its coarse state on, else 0
  mutable std::atomic<long> warm_evaluations_{0}, warm_fallbacks_{0}, transfer_fallbacks_{0};
  std::unique_ptr<smc::LogLikelihood> coarse_;  // the delayed-acceptance surrogate, or null
  lpn::SimulationSettings coarse_settings_;
  lpn::PeriodicOptions coarse_periodic_;  // periodic_ with the tolerance 1e-3
  void synthesize_from();
  int warm_offset() const;  // where a payload's warm-start part begins
  // Writes [1, out (m)] (or zeros if !ok) to payload's observables part, if payload is not null.
  void store_observables(bool ok, const double* out, double* payload) const;
  void read_coarse_grids(const nlohmann::json& smc_config);
  int read_grid_factor(const nlohmann::json& smc_config, const std::string& key) const;
};

}  // namespace kessel::app
