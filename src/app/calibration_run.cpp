#include "app/calibration_run.hpp"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <optional>
#include <sstream>

#include <nlohmann/json.hpp>

#include "app/signals.hpp"
#include "io/csv_output.hpp"
#include "io/input_error.hpp"
#include "io/posterior_file.hpp"
#include "io/smc_checkpoint.hpp"
#include "smc/prior.hpp"
#include "smc/resampling.hpp"
#include "smc/rng.hpp"
#include "smc/sampler.hpp"

namespace kessel::app {

namespace {

// Stage of the final equal-weight resampling in the stream tuple (after every SMC stage).
constexpr std::uint64_t kFinalDrawStage = 1u << 30;

// Equal-weight draws at ζ = 1: the final cloud itself if its weights are equal, otherwise a
// systematic resample with a stream of its own (reproducible).
std::vector<int> posterior_ancestors(const smc::ParticleCloud& cloud, std::uint64_t seed) {
  const Eigen::VectorXd W = cloud.normalized_weights();
  const int n = static_cast<int>(W.size());
  std::vector<int> ancestors(static_cast<std::size_t>(n));
  if ((W.array() == W(0)).all()) {
    for (int i = 0; i < n; ++i) ancestors[static_cast<std::size_t>(i)] = i;
    return ancestors;
  }
  smc::Rng rng(seed, smc::StreamPurpose::kResample, kFinalDrawStage, 0, 0);
  std::vector<int> counts;
  smc::systematic_offspring(W, n, smc::uniform01(rng), counts);
  smc::offspring_to_ancestors(counts, ancestors);
  return ancestors;
}

double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const auto hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

// More than 5 % of the draws within 2 % of the prior's central 99.9 % range from a bound of its
// support: the posterior is shaped by the prior bound, not by the data (e.g. an outlet whose flow
// vanishes as R grows).
std::string bound_warning(const CalibrationParameter& p, const std::vector<double>& x) {
  const double lo = p.prior.support_lower(), hi = p.prior.support_upper();
  const double width = std::isfinite(lo) && std::isfinite(hi) ? hi - lo : 6.6 * p.prior.sd;
  const double band = 0.02 * width;
  std::size_t low = 0, high = 0;
  for (double v : x) {
    low += v < lo + band;
    high += v > hi - band;
  }
  const double n = static_cast<double>(x.size());
  std::ostringstream out;
  if (low > 0.05 * n) out << p.name << ": " << 100.0 * low / n << " % of draws at the lower prior bound " << lo;
  if (high > 0.05 * n) out << p.name << ": " << 100.0 * high / n << " % of draws at the upper prior bound " << hi;
  return out.str();
}

std::string stem_of(const std::string& output) {
  const std::filesystem::path p(output);
  return (p.parent_path() / p.stem()).string();
}

long screened(const smc::SmcResult& result) {
  long n = 0;
  for (const auto& r : result.stages()) n += r.screened;
  return n;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The posterior file's contents: equal-weight draws, their predictive observables, the stages.
io::PosteriorData posterior_data(const WindkesselCalibration& problem, const smc::SmcResult& result) {
  const auto& cfg = problem.config();
  const smc::ParticleCloud& cloud = result.particles();
  const std::vector<int> ancestors = posterior_ancestors(cloud, cfg.smc.seed);
  const int n = static_cast<int>(ancestors.size());
  const auto m = cfg.values.size();
  // Posterior predictive: the observables of every distinct draw, those of the evaluation that gave
  // its ℓ (kept in the particle's payload), else solved again (deterministic per draw).
  Eigen::MatrixXd predictive_particle = Eigen::MatrixXd::Constant(static_cast<int>(m), cloud.size(), NAN);
  std::vector<char> needed(static_cast<std::size_t>(cloud.size()), 0);
  for (int a : ancestors) needed[static_cast<std::size_t>(a)] = 1;
  const bool kept = cloud.payload.rows() == problem.payload_size() && problem.payload_size() > 0;
  const int n_threads = smc::resolve_threads(cfg.smc.threads);
#pragma omp parallel for schedule(dynamic, 16) num_threads(n_threads)
  for (int i = 0; i < cloud.size(); ++i) {
    if (!needed[static_cast<std::size_t>(i)]) continue;
    const double* stored = kept ? problem.stored_observables(cloud.payload.col(i).data()) : nullptr;
    if (stored != nullptr) {
      std::copy(stored, stored + m, predictive_particle.col(i).data());
    } else if (!problem.observe(cloud.theta.col(i).data(), omp_get_thread_num(),
                                predictive_particle.col(i).data())) {
      predictive_particle.col(i).setConstant(NAN);
    }
  }
  io::PosteriorData out;
  out.parameter_names = problem.parameter_names();
  out.observable_names = cfg.observable_names;
  for (const auto& q : cfg.quantities)
    if (q.stat == "waveform") out.waveforms.push_back({q.variable, q.times, q.first});
  out.draws.resize(problem.dimension(), n);
  out.draw_log_likelihood.resize(n);
  out.draw_log_prior.resize(n);
  out.predictive.resize(static_cast<int>(m), n);
  for (int j = 0; j < n; ++j) {
    const int a = ancestors[static_cast<std::size_t>(j)];
    out.draws.col(j) = cloud.theta.col(a);
    out.draw_log_likelihood(j) = cloud.log_likelihood(a);
    out.draw_log_prior(j) = cloud.log_prior(a);
    out.predictive.col(j) = predictive_particle.col(a);
  }
  out.observed = Eigen::Map<const Eigen::VectorXd>(cfg.values.data(), static_cast<int>(m));
  out.sigma = Eigen::Map<const Eigen::VectorXd>(problem.sigma().data(), static_cast<int>(m));
  for (const auto& r : result.stages())
    out.stages.push_back({r.zeta, r.ess, r.acceptance_rate, r.mcmc_steps, r.evaluations,
                          r.failed_evaluations, r.log_evidence_increment, r.surrogate_evaluations,
                          r.screened, r.beta});
  out.particle_theta = cloud.theta;
  out.particle_log_weight = cloud.log_weight;
  out.particle_log_likelihood = cloud.log_likelihood;
  out.particle_log_prior = cloud.log_prior;
  out.config = problem.resolved().dump();
  out.seed = static_cast<std::int64_t>(cfg.smc.seed);
  out.log_evidence = result.log_evidence();
  out.attributes["snr"] = cfg.snr;
  out.attributes["synthetic_data"] = std::string(cfg.from_model ? "true" : "false");
  // θ behind synthetic data, as JSON text (null where the data model has no value), for plots.
  if (cfg.from_model) out.attributes["truth"] = nlohmann::json(problem.truth()).dump();
  return out;
}

// The per-parameter table (mean, sd, 5/50/95 %, MAP, truth) and the prior-bound warnings;
// returns the posterior mean.
std::vector<double> summarize(const WindkesselCalibration& problem, const smc::ParticleCloud& cloud,
                              io::PosteriorData& out, Log& log) {
  const auto& cfg = problem.config();
  const int d = problem.dimension(), n = static_cast<int>(out.draws.cols());
  const int map = cloud.map_index();
  const auto& truth = problem.truth();
  std::vector<double> mean(static_cast<std::size_t>(d));
  std::string warnings;
  log.print("\n%-24s %9s %9s %9s %9s %9s %9s%s\n", "parameter", "mean", "sd", "5%", "50%", "95%",
            "MAP", truth.empty() ? "" : "     truth");
  for (int k = 0; k < d; ++k) {
    std::vector<double> x(static_cast<std::size_t>(n));
    for (int j = 0; j < n; ++j) x[static_cast<std::size_t>(j)] = out.draws(k, j);
    double s = 0.0, ss = 0.0;
    for (double v : x) s += v;
    const double mu = s / n;
    for (double v : x) ss += (v - mu) * (v - mu);
    mean[static_cast<std::size_t>(k)] = mu;
    log.print("%-24s %9.4f %9.4f %9.4f %9.4f %9.4f %9.4f", out.parameter_names[static_cast<std::size_t>(k)].c_str(),
              mu, std::sqrt(ss / std::max(n - 1, 1)), quantile(x, 0.05), quantile(x, 0.5),
              quantile(x, 0.95), map >= 0 ? cloud.theta(k, map) : NAN);
    if (!truth.empty()) log.print(" %9.4f", truth[static_cast<std::size_t>(k)]);
    log.print("\n");
    const std::string w = bound_warning(cfg.parameters[static_cast<std::size_t>(k)], x);
    if (!w.empty()) warnings += w + "\n";
  }
  if (!warnings.empty()) log.warn("kessel: warning: posterior piles up against the prior box:\n%s", warnings.c_str());
  out.warnings = warnings;
  return mean;
}

// The checkpointed state to continue from, or an empty state.
smc::SmcState initial_state(const CalibrationRunOptions& options, const smc::SmcOptions& smc_options,
                            Log& log) {
  if (options.checkpoint.empty()) return {};
  std::optional<io::SmcCheckpoint> checkpoint;
  try {
    checkpoint = io::read_smc_checkpoint(options.checkpoint);
  } catch (const io::InputError& e) {  // a checkpoint is a cache: set a damaged one aside
    std::error_code ec;
    std::filesystem::rename(options.checkpoint, options.checkpoint + ".corrupt", ec);
    log.warn("kessel: warning: %s; moved to %s.corrupt, starting afresh\n", e.what(), options.checkpoint.c_str());
    return {};
  }
  if (!checkpoint) return {};
  if (checkpoint->identity != options.identity || checkpoint->state.seed != smc_options.seed) {
    log.print("  checkpoint %s belongs to other inputs: starting afresh\n", options.checkpoint.c_str());
    return {};
  }
  log.print("  resuming from checkpoint %s (stage %d, zeta %.4f, beta %.4f)\n", options.checkpoint.c_str(),
            checkpoint->state.stage, checkpoint->state.zeta, checkpoint->state.beta);
  return std::move(checkpoint->state);
}

}  // namespace

std::string map_model_path(const std::string& output) { return stem_of(output) + "_map.json"; }
std::string mean_model_path(const std::string& output) { return stem_of(output) + "_mean.json"; }

CalibrationRunResult run_calibration(const WindkesselCalibration& problem,
                                     const CalibrationRunOptions& options, Log& log) {
  const auto t0 = std::chrono::steady_clock::now();
  const auto& cfg = problem.config();
  const smc::IndependentPrior prior = make_prior(cfg);
  log.print("kessel calibrate: %s, %d parameter(s), %zu observable(s), SNR %g, %d particles, %d thread(s)\n",
            cfg.model_path.c_str(), problem.dimension(), cfg.values.size(), cfg.snr,
            cfg.smc.particles, smc::resolve_threads(cfg.smc.threads));
  smc::SmcState start = initial_state(options, cfg.smc, log);
  CalibrationRunResult run;
  run.resumed = start.stage >= 0;
  run.resumed_stage = start.stage;
  smc::SmcCallbacks callbacks;
  callbacks.progress = [&](const smc::StageRecord& r) {
    log.print("  stage %3d  zeta %.4f", r.stage, r.zeta);
    if (cfg.surrogate_tempering) log.print("  beta %.4f", r.beta);
    log.print("  ESS %7.0f  acceptance %.2f  steps %2d  evaluations %7ld (failed %ld)", r.ess,
              r.acceptance_rate, r.mcmc_steps, r.evaluations, r.failed_evaluations);
    if (r.surrogate_evaluations > 0)
      log.print("  surrogate %7ld (screened out %ld)", r.surrogate_evaluations, r.screened);
    log.print("  %7.1f s\n", seconds_since(t0));
  };
  callbacks.stage = [&](const smc::SmcState& state) {
    if (!options.checkpoint.empty()) io::write_smc_checkpoint(options.checkpoint, state, options.identity);
    return stop_requested() == 0;
  };
  const smc::SmcResult result = run.resumed ? smc::resume(start, prior, problem, cfg.smc, callbacks)
                                            : smc::run(prior, problem, cfg.smc, callbacks);
  for (const auto& r : result.stages()) run.evaluations += r.evaluations;
  if (result.status == smc::SmcStatus::kStopped) {
    run.status = RunStatus::kStopped;
    run.message = "stopped by signal " + std::to_string(stop_requested()) + " after stage " +
                  std::to_string(result.state.stage) +
                  (options.checkpoint.empty() ? " (no checkpoint)" : "; checkpoint " + options.checkpoint);
    return run;
  }
  if (!result.converged()) {
    run.message = "SMC did not finish: " + result.message;
    return run;
  }
  io::PosteriorData out = posterior_data(problem, result);
  for (const auto& [key, value] : options.attributes) out.attributes[key] = value;
  const std::vector<double> mean = summarize(problem, result.particles(), out, log);
  log.print("log-evidence %.4f, %ld likelihood evaluations (%ld failed), %.1f s\n", result.log_evidence(),
            run.evaluations, result.state.failed_evaluations(), seconds_since(t0));
  if (cfg.coarse_grid > 0) {
    log.print("delayed acceptance: %ld surrogate evaluations on every %d-th time step screened out %ld proposals\n",
              result.state.surrogate_evaluations(), cfg.coarse_grid, screened(result));
    log.print("two-grid starts: full solves from the periodic state on every %d-th time step, %ld redone cold\n",
              cfg.coarse_grid, problem.transfer_fallbacks());
  }
  io::write_posterior_file(cfg.output, out);
  const int map = result.particles().map_index();
  run.map_model = map_model_path(cfg.output);
  run.mean_model = mean_model_path(cfg.output);
  if (map >= 0)
    io::write_file_atomically(run.map_model, problem.model_json(result.particles().theta.col(map).data()).dump(4) + "\n");
  io::write_file_atomically(run.mean_model, problem.model_json(mean.data()).dump(4) + "\n");
  log.print("wrote %s, %s, %s\n", cfg.output.c_str(), run.map_model.c_str(), run.mean_model.c_str());
  run.status = RunStatus::kDone;
  return run;
}

}  // namespace kessel::app
