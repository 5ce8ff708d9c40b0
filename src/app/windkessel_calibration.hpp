#pragma once
// The likelihood of one Bayesian calibration (paper section 3.2) that the SMC engine samples:
// a CalibrationProblem (app/calibration_problem.hpp) evaluated with the periodic-steady-state
// forward solve. Blood-specific glue between lpn (forward model) and smc (sampler).
//
// Likelihood: y_i ~ N(m_i(θ), σ_i²) independently, σ_i as given, or σ_i = |y_i|/√SNR;
// normalizing constant included; a failed forward solve is ℓ = −∞.
#include <atomic>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "app/calibration_problem.hpp"
#include "app/parameter_map.hpp"
#include "dist/distributed.hpp"
#include "io/svzerod_model.hpp"
#include "lpn/observables.hpp"
#include "lpn/periodic.hpp"
#include "smc/likelihood.hpp"
#include "smc/options.hpp"

namespace kessel::app {

// The calibration problem: model, parameterization, observations, likelihood. Immutable after
// construction and shared by all threads; what a solve writes lives in the workspace of the
// calling thread (make_workspace(): the forward model's lpn::Workspace and vectors).
class WindkesselCalibration final : public smc::LogLikelihood {
 public:
  // Computes synthetic data when from_model (throws io::InputError if the model cannot make them).
  explicit WindkesselCalibration(CalibrationProblem problem);
  // read_calibration_problem(), then the above.
  WindkesselCalibration(const nlohmann::json& config, const std::string& file, int threads);

  const CalibrationConfig& config() const { return config_; }
  const io::LoadedModel& model() const { return loaded_; }
  const ParameterMap& parameter_map() const { return *map_; }
  int dimension() const { return map_->dimension(); }
  std::vector<std::string> parameter_names() const;
  // θ at the model file's values.
  std::vector<double> file_theta() const;
  // θ that generated synthetic data (from_model): the model file's values, or those of the data
  // model file; empty for observed data.
  const std::vector<double>& truth() const { return truth_; }
  const std::vector<double>& sigma() const { return sigma_; }
  // The config with defaults and data filled in (recorded in the output; the run's identity).
  const nlohmann::json& resolved() const { return resolved_; }

  // The model's parameter vector for θ.
  void apply(const double* theta, std::vector<double>& params) const;
  // One thread's workspace for observe() and the evaluations (of ℓ and of the surrogate).
  std::unique_ptr<smc::Workspace> make_workspace() const override;
  // Observables at θ with the periodic-steady-state solver, in a workspace of this problem's;
  // false if the solve failed.
  bool observe(const double* theta, smc::Workspace& workspace, double* out,
               lpn::PeriodicSummary* summary = nullptr) const;
  // The same on the delayed-acceptance surrogate's grid (lpn::simulate_periodic_coarse), cold,
  // leaving its periodic state in transfer (lpn::transfer_size doubles).
  bool observe_coarse(const double* theta, smc::Workspace& workspace, double* out,
                      double* transfer) const;
  // ℓ of the observables out (Gaussian, normalizing constant included).
  double log_likelihood_of(const double* out) const;
  double evaluate(const double* theta, int d, smc::Workspace* workspace) const override;
  // Payloads (smc::BatchPayloads), kept per particle by the SMC engine:
  //   [1 if the observables are valid, the observables (m)] — those that gave the particle's ℓ,
  //   so the posterior predictive needs no second solve.
  int payload_size() const override;
  // The observables a payload holds, or null if it holds none.
  const double* stored_observables(const double* payload) const;
  // ℓ(θ), its observables into payload; with the surrogate's handoff (smc::LogLikelihood::
  // handoff_size, with smc.coarse_grid) the full solve of θ starts from the surrogate's coarse
  // state.
  double evaluate_with_payload(const double* theta, int d, smc::Workspace* workspace, double* payload,
                               const double* handoff) const override;
  // Each column's ℓ and payload are its evaluate_with_payload's, to the bit. With handoffs, each
  // thread takes the columns in chunks whose fine solves run together
  // (lpn::simulate_periodic_from_many: four at a time in lanes where they can).
  void evaluate_batch(const Eigen::Ref<const Eigen::MatrixXd>& theta,
                      Eigen::Ref<Eigen::VectorXd> loglik,
                      const smc::BatchContext& ctx) const override;
  // Delayed acceptance (smc/mcmc.hpp): the same likelihood on a grid of every k-th time step
  // (config().coarse_grid = k), or null when off.
  const smc::LogLikelihood* surrogate() const override { return coarse_.get(); }
  double surrogate_cost() const override;
  // The SMC runs' memory in bytes, estimated before anything is allocated (the constructor
  // refuses a config whose estimate exceeds 3/4 of what the process may use);
  // benchmarks/smc_memory checks it against the peak RSS of runs.
  double memory_estimate() const;
  // Full solves whose two-grid start did not converge and that were redone cold.
  long transfer_fallbacks() const { return transfer_fallbacks_; }
  // Time steps of full solves taken four at a time in lanes (evaluate_batch, lpn/lanes.hpp).
  long lane_steps() const { return lane_steps_; }
  // The model file's JSON with every calibrated value for θ (a ready-to-run svZeroDSolver input).
  nlohmann::json model_json(const double* theta) const;
  // The whole problem as text that needs no file (the config as read with the data as used, the
  // model's document, --threads), from which calibration_copy() builds the same likelihood on
  // another rank (dist/distributed.hpp).
  std::string description() const;

 private:
  class Coarse;
  struct Scratch final : smc::Workspace {
    std::unique_ptr<lpn::Workspace> ws;
    std::vector<double> params, out, transfer;  // transfer: the surrogate's, when nothing takes it
    // A chunk's solves in evaluate_batch, one per column (made on first use).
    std::vector<std::unique_ptr<lpn::Workspace>> chunk_ws;
    std::vector<std::vector<double>> chunk_params, chunk_out;
  };
  // The solves of a batch's columns [j0, j1) (evaluate_batch), set up in a scratch: the
  // parameter vectors, workspaces and outputs, the handoffs (set by the caller), the results.
  struct Chunk {
    std::size_t size = 0;
    std::vector<const double*> params, transfer_in;
    std::vector<double*> out;
    std::vector<lpn::Workspace*> ws;
    std::vector<lpn::PeriodicSummary> results;
  };
  Chunk chunk(const Eigen::Ref<const Eigen::MatrixXd>& theta, Eigen::Index j0, Eigen::Index j1,
              Scratch& s) const;
  // The end of an evaluation: the fallbacks counted, the payload, ℓ.
  double conclude(const lpn::PeriodicSummary& result, const double* out, double* payload) const;
  // The workspace given, or (null) a new one kept in `local`.
  Scratch& scratch(smc::Workspace* workspace, std::unique_ptr<smc::Workspace>& local) const;
  CalibrationConfig config_;
  io::LoadedModel loaded_;
  std::unique_ptr<ParameterMap> map_;
  const std::vector<lpn::Observable>& observables_ = config_.observables;
  std::vector<double> sigma_;
  double log_normalizer_ = 0.0;  // −Σ ln(σ_i √(2π))
  lpn::PeriodicOptions periodic_;
  std::vector<double> truth_;
  int handoff_size_ =
      0;  // lpn::transfer_size with a surrogate (it always hands its coarse state on)
  mutable std::atomic<long> transfer_fallbacks_{0}, lane_steps_{0};
  std::unique_ptr<smc::LogLikelihood> coarse_;  // the delayed-acceptance surrogate, or null
  nlohmann::json resolved_;
  void synthesize();
  void synthesize_from();
  void set_noise();
  void check_memory() const;
  // Writes [1, out (m)] (or zeros if !ok) to payload's observables part, if payload is not null.
  void store_observables(bool ok, const double* out, double* payload) const;
  void set_coarse_grids();
  std::vector<int> written_entries() const;
};

// The likelihood of a description() with the threads it resolves to on this rank.
dist::LocalCopy calibration_copy(const std::string& description);

}  // namespace kessel::app
