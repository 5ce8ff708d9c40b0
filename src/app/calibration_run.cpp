#include "app/calibration_run.hpp"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <limits>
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
#include "smc/diagnostics.hpp"
#include "smc/runs.hpp"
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

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The observables of the particles some draw takes: those of the evaluation that gave its ℓ (kept
// in the particle's payload), else solved again (deterministic per draw); NaN where that fails.
Eigen::MatrixXd particle_observables(const WindkesselCalibration& problem, const smc::ParticleCloud& cloud,
                                     const std::vector<int>& ancestors) {
  const auto m = static_cast<int>(problem.config().values.size());
  Eigen::MatrixXd out = Eigen::MatrixXd::Constant(m, cloud.size(), NAN);
  std::vector<char> needed(static_cast<std::size_t>(cloud.size()), 0);
  for (int a : ancestors) needed[static_cast<std::size_t>(a)] = 1;
  const bool kept = cloud.payload.rows() == problem.payload_size() && problem.payload_size() > 0;
  const int n_threads = smc::resolve_threads(problem.config().smc.threads);
  smc::WorkspacePool workspaces(n_threads);
#pragma omp parallel for schedule(dynamic, 16) num_threads(n_threads)
  for (int i = 0; i < cloud.size(); ++i) {
    if (!needed[static_cast<std::size_t>(i)]) continue;
    const double* stored = kept ? problem.stored_observables(cloud.payload.col(i).data()) : nullptr;
    if (stored != nullptr) {
      std::copy(stored, stored + m, out.col(i).data());
    } else if (!problem.observe(cloud.theta.col(i).data(), *workspaces.get(problem, omp_get_thread_num()),
                                out.col(i).data())) {
      out.col(i).setConstant(NAN);
    }
  }
  return out;
}

std::vector<io::PosteriorStage> stages_of(const smc::SmcState& state) {
  std::vector<io::PosteriorStage> out;
  for (const auto& r : state.records)
    out.push_back({r.zeta, r.ess, r.acceptance_rate, r.mcmc_steps, r.evaluations, r.failed_evaluations,
                   r.log_evidence_increment, r.surrogate_evaluations, r.screened, r.beta});
  return out;
}

// Chain k's equal-weight draws (with their ℓ, log prior and observables) and final cloud, written
// into column block k of the file's arrays.
void add_chain(const WindkesselCalibration& problem, const smc::SmcState& state, int k, io::PosteriorData& out) {
  const smc::ParticleCloud& cloud = state.particles;
  const std::vector<int> ancestors = posterior_ancestors(cloud, state.seed);
  const Eigen::MatrixXd observables = particle_observables(problem, cloud, ancestors);
  const int n = static_cast<int>(ancestors.size()), N = cloud.size();
  for (int j = 0; j < n; ++j) {
    const int a = ancestors[static_cast<std::size_t>(j)], col = k * n + j;
    out.draws.col(col) = cloud.theta.col(a);
    out.draw_log_likelihood(col) = cloud.log_likelihood(a);
    out.draw_log_prior(col) = cloud.log_prior(a);
    out.predictive.col(col) = observables.col(a);
  }
  out.particle_theta.middleCols(k * N, N) = cloud.theta;
  out.particle_log_weight.segment(k * N, N) = cloud.log_weight;
  out.particle_log_likelihood.segment(k * N, N) = cloud.log_likelihood;
  out.particle_log_prior.segment(k * N, N) = cloud.log_prior;
  out.stages.push_back(stages_of(state));
}

// The posterior file's contents: every run's equal-weight draws as a chain, their predictive
// observables, the stages and final clouds.
io::PosteriorData posterior_data(const WindkesselCalibration& problem, const std::vector<smc::SmcState>& states) {
  const auto& cfg = problem.config();
  const int K = static_cast<int>(states.size()), n = states[0].particles.size();
  const int d = problem.dimension(), m = static_cast<int>(cfg.values.size());
  io::PosteriorData out;
  out.parameter_names = problem.parameter_names();
  out.observable_names = cfg.observable_names;
  for (const auto& q : cfg.quantities)
    if (q.stat == "waveform") out.waveforms.push_back({q.variable, q.times, q.first});
  out.chains = K;
  out.draws.resize(d, K * n);
  out.draw_log_likelihood.resize(K * n);
  out.draw_log_prior.resize(K * n);
  out.predictive.resize(m, K * n);
  out.particle_theta.resize(d, K * n);
  out.particle_log_weight.resize(K * n);
  out.particle_log_likelihood.resize(K * n);
  out.particle_log_prior.resize(K * n);
  for (int k = 0; k < K; ++k) add_chain(problem, states[static_cast<std::size_t>(k)], k, out);
  out.observed = Eigen::Map<const Eigen::VectorXd>(cfg.values.data(), m);
  out.sigma = Eigen::Map<const Eigen::VectorXd>(problem.sigma().data(), m);
  out.config = problem.resolved().dump();
  out.seed = static_cast<std::int64_t>(cfg.smc.seed);
  out.attributes["snr"] = cfg.snr;
  out.attributes["synthetic_data"] = std::string(cfg.from_model ? "true" : "false");
  // θ behind synthetic data, as JSON text (null where the data model has no value), for plots.
  if (cfg.from_model) out.attributes["truth"] = nlohmann::json(problem.truth()).dump();
  return out;
}

// R̂ above this: the runs have not converged to one posterior (Vehtari et al. 2021).
constexpr double kRhatLimit = 1.01;

// Fewer distinct eves than this make the genealogy's estimates meaningless (diagnostics.hpp).
constexpr int kMinEves = 10;

// Per run: log Ẑ, its genealogy sd (NaN unless `multinomial`: only that resampling's is
// calibrated, diagnostics.hpp), the eves, the genealogy sd of each posterior mean.
void chain_diagnostics(const std::vector<smc::SmcState>& states, io::PosteriorDiagnostics& x, int d,
                       bool multinomial) {
  const int K = static_cast<int>(states.size());
  x.chain_log_evidence.resize(K);
  x.chain_log_evidence_sd.resize(K);
  x.chain_eves.resize(static_cast<std::size_t>(K));
  x.genealogy_mcse_mean.resize(d, K);
  for (int k = 0; k < K; ++k) {
    const smc::SmcState& s = states[static_cast<std::size_t>(k)];
    const Eigen::VectorXd W = s.particles.normalized_weights();
    const auto& eve = s.particles.eve;
    const int resamplings = static_cast<int>(std::count_if(s.records.begin(), s.records.end(),
                                                           [](const smc::StageRecord& r) { return r.resampled; }));
    const int eves = eve.size() == static_cast<std::size_t>(W.size()) ? smc::genealogy_eves(eve, W) : 0;
    const bool usable = eves >= kMinEves;
    x.chain_log_evidence(k) = s.log_evidence;
    x.chain_eves[static_cast<std::size_t>(k)] = eves;
    x.chain_log_evidence_sd(k) = usable && multinomial ? std::sqrt(smc::genealogy_log_evidence_variance(eve, W, resamplings)) : NAN;
    for (int p = 0; p < d; ++p)
      x.genealogy_mcse_mean(p, k) =
          usable ? std::sqrt(smc::genealogy_mean_variance(eve, W, s.particles.theta.row(p).transpose())) : NAN;
  }
}

// R̂, ESS and MCSE per parameter over the chains; log Z's mean over the runs and its error.
void diagnose(const std::vector<smc::SmcState>& states, bool multinomial, io::PosteriorData& out) {
  io::PosteriorDiagnostics& x = out.diagnostics;
  const int d = static_cast<int>(out.draws.rows()), K = out.chains;
  const Eigen::Index n = out.draws.cols() / K;
  for (Eigen::VectorXd* v : {&x.rhat, &x.ess_bulk, &x.ess_tail, &x.mcse_mean, &x.mean, &x.sd}) v->resize(d);
  for (int p = 0; p < d; ++p) {
    const Eigen::VectorXd row = out.draws.row(p).transpose();
    const Eigen::Map<const Eigen::MatrixXd> chains(row.data(), n, K);  // n × K, a chain per column
    x.rhat(p) = smc::split_rhat(chains);
    x.ess_bulk(p) = smc::ess_bulk(chains);
    x.ess_tail(p) = smc::ess_tail(chains);
    x.mcse_mean(p) = smc::mcse_mean(chains);
    x.mean(p) = row.mean();
    x.sd(p) = std::sqrt((row.array() - x.mean(p)).square().sum() / static_cast<double>(std::max<Eigen::Index>(row.size() - 1, 1)));
  }
  chain_diagnostics(states, x, d, multinomial);
  // log of the runs' mean Ẑ (each Ẑ_k is consistent for Z; the mean of the logs would keep a
  // −σ²/2 Jensen bias that does not shrink with K); its standard error from the logs' spread.
  const Eigen::VectorXd& z = x.chain_log_evidence;
  out.log_evidence = z.maxCoeff() + std::log((z.array() - z.maxCoeff()).exp().mean());
  x.log_evidence_se = K > 1 ? std::sqrt((z.array() - z.mean()).square().sum() / (K - 1) / K)
                            : x.chain_log_evidence_sd(0);
}

// The runs whose log Ẑ lies beyond 3 standard errors from the others' (smc/diagnostics.hpp), as
// warning lines; the genealogies' errors only where they are calibrated (multinomial resampling).
std::string evidence_warning(const io::PosteriorDiagnostics& x, bool genealogy) {
  std::ostringstream out;
  const bool use_sd = genealogy && x.chain_log_evidence_sd.allFinite();
  for (const smc::EvidenceOutlier& o : smc::log_evidence_outliers(x.chain_log_evidence, x.chain_log_evidence_sd, use_sd))
    out << "run " << o.run << ": log Z " << x.chain_log_evidence(o.run) << " lies " << o.distance
        << " standard errors from the other runs' " << o.others << "\n";
  return out.str();
}

// The particle with the highest p(θ) L(θ) over every run's final cloud (the MAP model's θ);
// −1 if every evaluation failed.
Eigen::Index map_column(const io::PosteriorData& out) {
  return smc::map_index(out.particle_log_likelihood, out.particle_log_prior);
}

// The per-parameter table (mean, sd, 5/50/95 %, MAP, truth, R̂, ESS, MCSE) and the prior-bound
// and convergence warnings.
void summarize(const WindkesselCalibration& problem, io::PosteriorData& out, Log& log) {
  const auto& cfg = problem.config();
  const int d = problem.dimension();
  const Eigen::Index n = out.draws.cols(), map = map_column(out);
  const auto& truth = problem.truth();
  const io::PosteriorDiagnostics& x = out.diagnostics;
  std::string warnings, rhat_warnings, undefined;
  log.print("\n%-24s %9s %9s %9s %9s %9s %9s%s %6s %7s %7s %8s\n", "parameter", "mean", "sd", "5%", "50%",
            "95%", "MAP", truth.empty() ? "" : "     truth", "R-hat", "ESS", "ESStail", "MCSE");
  for (int k = 0; k < d; ++k) {
    std::vector<double> v(static_cast<std::size_t>(n));
    for (Eigen::Index j = 0; j < n; ++j) v[static_cast<std::size_t>(j)] = out.draws(k, j);
    const std::string& name = out.parameter_names[static_cast<std::size_t>(k)];
    log.print("%-24s %9.4f %9.4f %9.4f %9.4f %9.4f %9.4f", name.c_str(), x.mean(k), x.sd(k), smc::quantile(v, 0.05),
              smc::quantile(v, 0.5), smc::quantile(v, 0.95), map >= 0 ? out.particle_theta(k, map) : NAN);
    if (!truth.empty()) log.print(" %9.4f", truth[static_cast<std::size_t>(k)]);
    log.print(" %6.3f %7.0f %7.0f %8.2g\n", x.rhat(k), x.ess_bulk(k), x.ess_tail(k), x.mcse_mean(k));
    const std::string w = bound_warning(cfg.parameters[static_cast<std::size_t>(k)], v);
    if (!w.empty()) warnings += w + "\n";
    if (x.rhat(k) > kRhatLimit) rhat_warnings += name + ": R-hat " + std::to_string(x.rhat(k)) + "\n";
    if (!std::isfinite(x.rhat(k)) || !std::isfinite(x.ess_bulk(k)) || !std::isfinite(x.ess_tail(k)) ||
        !std::isfinite(x.mcse_mean(k)))
      undefined += name + ": R-hat, ESS or MCSE undefined\n";
  }
  if (!warnings.empty()) log.warn("kessel: warning: posterior piles up against the prior box:\n%s", warnings.c_str());
  if (!rhat_warnings.empty()) {
    log.warn("kessel: warning: R-hat above %.2f, the runs (chains) disagree; raise smc.particles:\n%s", kRhatLimit,
             rhat_warnings.c_str());
    warnings += rhat_warnings;
  }
  if (!undefined.empty()) {
    log.warn("kessel: warning: convergence not checked (too few particles per run, or draws without spread):\n%s",
             undefined.c_str());
    warnings += undefined;
  }
  const std::string evidence =
      evidence_warning(out.diagnostics, cfg.smc.resampling == smc::ResamplingScheme::kMultinomial);
  if (!evidence.empty()) {
    log.warn("kessel: warning: the runs' log-evidences disagree:\n%s", evidence.c_str());
    warnings += evidence;
  }
  out.warnings = warnings;
}

std::string number_or_na(double v, const char* format) {
  if (!std::isfinite(v)) return "n/a";
  char text[32];
  std::snprintf(text, sizeof text, format, v);
  return text;
}

// "log-evidence −39.61 ± 0.02 (runs −39.60 (sd 0.03, 412 eves), …)".
void print_evidence(const io::PosteriorData& out, Log& log) {
  const io::PosteriorDiagnostics& x = out.diagnostics;
  log.print("log-evidence %.4f ± %s", out.log_evidence, number_or_na(x.log_evidence_se, "%.4f").c_str());
  const Eigen::Index K = x.chain_log_evidence.size();
  log.print(" (%s", K > 1 ? "runs" : "run");
  for (Eigen::Index k = 0; k < K; ++k)
    log.print("%s %.4f (sd %s, %lld eves)", k > 0 ? "," : "", x.chain_log_evidence(k),
              number_or_na(x.chain_log_evidence_sd(k), "%.3f").c_str(),
              static_cast<long long>(x.chain_eves[static_cast<std::size_t>(k)]));
  log.print(")\n");
}

// The checkpointed states to continue from (one per run), or none.
std::vector<smc::SmcState> initial_states(const CalibrationRunOptions& options, const CalibrationConfig& cfg,
                                          Log& log) {
  if (options.checkpoint.empty()) return {};
  std::optional<io::SmcCheckpoint> checkpoint;
  std::error_code exists_ec;
  if (std::filesystem::exists(options.checkpoint, exists_ec) && !io::is_smc_checkpoint(options.checkpoint))
    throw io::InputError(options.checkpoint, "",
                         "exists and is not a kessel SMC checkpoint: refusing to overwrite it (remove it or give "
                         "--checkpoint another file)");
  try {
    checkpoint = io::read_smc_checkpoint(options.checkpoint);
  } catch (const io::InputError& e) {  // a checkpoint is a cache: set a damaged one aside
    std::error_code ec;
    std::filesystem::rename(options.checkpoint, options.checkpoint + ".corrupt", ec);
    log.warn("kessel: warning: %s; moved to %s.corrupt, starting afresh\n", e.what(), options.checkpoint.c_str());
    return {};
  }
  if (!checkpoint) return {};
  bool same = checkpoint->identity == options.identity && static_cast<int>(checkpoint->states.size()) == cfg.runs;
  for (int k = 0; same && k < cfg.runs; ++k) {
    const smc::SmcState& s = checkpoint->states[static_cast<std::size_t>(k)];
    same = s.stage < 0 || s.seed == smc::run_seed(cfg.smc.seed, k);
  }
  if (!same) {
    log.print("  checkpoint %s belongs to other inputs: starting afresh\n", options.checkpoint.c_str());
    return {};
  }
  for (int k = 0; k < cfg.runs; ++k) {
    const smc::SmcState& s = checkpoint->states[static_cast<std::size_t>(k)];
    if (s.stage >= 0)
      log.print("  resuming from checkpoint %s (run %d: stage %d, zeta %.4f, beta %.4f%s)\n",
                options.checkpoint.c_str(), k, s.stage, s.zeta, s.beta, s.finished() ? ", finished" : "");
  }
  return std::move(checkpoint->states);
}

}  // namespace

std::string map_model_path(const std::string& output) { return stem_of(output) + "_map.json"; }
std::string mean_model_path(const std::string& output) { return stem_of(output) + "_mean.json"; }

namespace {

// No output may be one of the run's inputs (the config, the model, the data model or file) or
// another output: refused before anything is written, naming the key.
void check_outputs_apart(const CalibrationConfig& cfg, const std::string& checkpoint) {
  const auto same = [](const std::string& a, const std::string& b) {
    std::error_code ec;
    return !a.empty() && !b.empty() && std::filesystem::weakly_canonical(a, ec) == std::filesystem::weakly_canonical(b, ec);
  };
  const std::string data = cfg.data_file_written.empty() ? "" : resolve_path(cfg.file, cfg.data_file_written);
  const std::pair<std::string, std::string> inputs[] = {
      {"the config", cfg.file}, {"model", cfg.model_path}, {"observations.from_model", cfg.data_model_path},
      {"observations.data", data}};
  const std::pair<std::string, std::string> outputs[] = {
      {"output", cfg.output}, {"output's MAP model", map_model_path(cfg.output)},
      {"output's posterior-mean model", mean_model_path(cfg.output)}, {"--checkpoint", checkpoint}};
  for (std::size_t o = 0; o < std::size(outputs); ++o) {
    const bool option = o + 1 == std::size(outputs);  // --checkpoint: named by the command line
    for (const auto& [name, path] : inputs)
      if (same(outputs[o].second, path))
        throw io::InputError(option ? checkpoint : cfg.file, option ? "" : "output",
                             (option ? "--checkpoint" : "the " + outputs[o].first + " " + outputs[o].second) + " is " + name +
                                 ": an output must not overwrite an input");
    for (std::size_t q = 0; q < o; ++q)
      if (same(outputs[o].second, outputs[q].second))
        throw io::InputError(cfg.file, "output", "the " + outputs[o].first + " and the " + outputs[q].first +
                                                     " are one file, " + outputs[o].second);
  }
}

smc::RunsCallbacks runs_callbacks(const CalibrationConfig& cfg, const CalibrationRunOptions& options, Log& log,
                                  std::chrono::steady_clock::time_point t0) {
  smc::RunsCallbacks callbacks;
  callbacks.progress = [&cfg, &log, t0](int k, const smc::StageRecord& r) {
    if (cfg.runs > 1) log.print("  run %d", k);
    log.print("  stage %3d  zeta %.4f", r.stage, r.zeta);
    if (cfg.surrogate_tempering) log.print("  beta %.4f", r.beta);
    log.print("  ESS %7.0f  acceptance %.2f  steps %2d  evaluations %7ld (failed %ld)", r.ess,
              r.acceptance_rate, r.mcmc_steps, r.evaluations, r.failed_evaluations);
    if (r.surrogate_evaluations > 0)
      log.print("  surrogate %7ld (screened out %ld)", r.surrogate_evaluations, r.screened);
    log.print("  %7.1f s\n", seconds_since(t0));
  };
  callbacks.stage = [&options](const std::vector<const smc::SmcState*>& states) {
    if (!options.checkpoint.empty()) io::write_smc_checkpoint(options.checkpoint, states, options.identity);
    return stop_requested() == 0;
  };
  return callbacks;
}

// The evaluation counts, the surrogate's and transfer's, and the threads' utilization.
void print_costs(const WindkesselCalibration& problem, const std::vector<smc::SmcState>& states,
                 double wall, double cpu, int threads, Log& log) {
  const auto& cfg = problem.config();
  long evaluations = 0, failed = 0, surrogate = 0, screened_out = 0;
  for (const auto& s : states) {
    evaluations += s.evaluations();
    failed += s.failed_evaluations();
    surrogate += s.surrogate_evaluations();
    for (const auto& r : s.records) screened_out += r.screened;
  }
  log.print("%ld likelihood evaluations (%ld failed), %.1f s, %d thread(s) busy %.0f %% of the time\n", evaluations,
            failed, wall, threads, 100.0 * cpu / (wall * threads));
  if (cfg.coarse_grid > 0) {
    log.print("delayed acceptance: %ld surrogate evaluations on every %d-th time step screened out %ld proposals\n",
              surrogate, cfg.coarse_grid, screened_out);
    log.print("two-grid starts: full solves from the periodic state on every %d-th time step, %ld redone cold\n",
              cfg.coarse_grid, problem.transfer_fallbacks());
  }
}

// "R rank(s) × T thread(s)", or "T thread(s)" on one rank.
std::string placement(int threads) {
  const std::string t = std::to_string(threads) + " thread(s)";
  return dist::ranks() > 1 ? std::to_string(dist::ranks()) + " ranks × " + t : t;
}

// On several ranks: the other ranks build their copies of the problem; else null.
std::unique_ptr<dist::DistributedLikelihood> spread_over_ranks(const WindkesselCalibration& problem, int threads,
                                                               Log& log) {
  if (dist::ranks() <= 1) return nullptr;
  auto spread = std::make_unique<dist::DistributedLikelihood>(
      problem, problem.description(), dist::DistributedLikelihood::Options{threads, 3, request_stop});
  for (const std::string& w : spread->warnings()) log.warn("kessel: warning: %s\n", w.c_str());
  return spread;
}

// Each rank's share of the evaluations and of the time it spent idle.
void print_ranks(const dist::SpreadStats& s, Log& log) {
  log.print("ranks: %ld batches in %.1f s, %ld chunks sent; rank 0 served the queue %.2f s between its columns and "
            "waited %.2f s for the last chunks\n", s.batches, s.batch_seconds, s.chunks, s.service_seconds,
            s.tail_seconds);
  for (std::size_t r = 0; r < s.loads.size(); ++r) {
    const dist::RankLoad& l = s.loads[r];
    log.print("  rank %zu (%s): %d thread(s), %ld evaluations, idle %.0f %% of %.1f s\n", r, l.node.c_str(),
              l.threads, l.evaluations, 100.0 * l.idle_fraction(s.seconds), s.seconds);
  }
}

// The posterior file, the MAP and posterior-mean models.
void write_outputs(const WindkesselCalibration& problem, const io::PosteriorData& out, CalibrationRunResult& run,
                   Log& log) {
  const auto& cfg = problem.config();
  io::write_posterior_file(cfg.output, out);
  const Eigen::Index map = map_column(out);
  run.map_model = map_model_path(cfg.output);
  run.mean_model = mean_model_path(cfg.output);
  if (map >= 0)
    io::write_file_atomically(run.map_model, problem.model_json(out.particle_theta.col(map).data()).dump(4) + "\n");
  io::write_file_atomically(run.mean_model, problem.model_json(out.diagnostics.mean.data()).dump(4) + "\n");
  log.print("wrote %s, %s, %s\n", cfg.output.c_str(), run.map_model.c_str(), run.mean_model.c_str());
}

}  // namespace

CalibrationRunResult run_calibration(const WindkesselCalibration& problem,
                                     const CalibrationRunOptions& options, Log& log) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::clock_t cpu0 = std::clock();
  const auto& cfg = problem.config();
  const smc::IndependentPrior prior = make_prior(cfg);
  const int threads = smc::resolve_threads(cfg.smc.threads);
  log.print("kessel calibrate: %s, %d parameter(s), %zu observable(s), SNR %g, %d run(s) × %d particles, %s\n",
            cfg.model_path.c_str(), problem.dimension(), cfg.values.size(), cfg.snr, cfg.runs, cfg.smc.particles,
            placement(threads).c_str());
  check_outputs_apart(cfg, options.checkpoint);
  io::check_writable(cfg.output);  // before hours of sampling, not after
  if (!options.checkpoint.empty()) io::check_writable(options.checkpoint);
  std::vector<smc::SmcState> start = initial_states(options, cfg, log);
  CalibrationRunResult run;
  for (const auto& s : start)  // the last started run's stage
    if (s.stage >= 0) run.resumed = true, run.resumed_stage = s.stage;
  const std::unique_ptr<dist::DistributedLikelihood> spread = spread_over_ranks(problem, threads, log);
  const smc::RunsResult result =
      smc::run_independent(prior, spread != nullptr ? spread->likelihood() : problem, cfg.smc, cfg.runs,
                           std::move(start), runs_callbacks(cfg, options, log, t0));
  if (spread != nullptr) print_ranks(spread->stats(), log);
  for (const auto& s : result.states) run.evaluations += s.evaluations();
  if (result.status == smc::SmcStatus::kStopped) {
    run.status = RunStatus::kStopped;
    run.message = "stopped by signal " + std::to_string(stop_requested()) +
                  (options.checkpoint.empty() ? " (no checkpoint)" : "; checkpoint " + options.checkpoint);
    return run;
  }
  if (!result.converged()) {
    run.message = "SMC did not finish: " + result.message;
    return run;
  }
  io::PosteriorData out = posterior_data(problem, result.states);
  for (const auto& [key, value] : options.attributes) out.attributes[key] = value;
  // The genealogy's log Z variance is calibrated for standard stages with multinomial resampling only.
  const bool multinomial = cfg.smc.resampling == smc::ResamplingScheme::kMultinomial && cfg.smc.waste_free == 0;
  diagnose(result.states, multinomial, out);
  summarize(problem, out, log);
  print_evidence(out, log);
  const double cpu = static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC;
  print_costs(problem, result.states, seconds_since(t0), cpu, threads, log);
  write_outputs(problem, out, run, log);
  run.log_evidence = out.log_evidence;
  run.log_evidence_se = out.diagnostics.log_evidence_se;
  run.status = RunStatus::kDone;
  return run;
}

}  // namespace kessel::app
