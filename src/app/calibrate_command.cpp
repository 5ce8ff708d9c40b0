#include "app/calibrate_command.hpp"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <sstream>

#include "app/cli.hpp"
#include "app/windkessel_calibration.hpp"
#include "io/csv_output.hpp"
#include "io/input_error.hpp"
#include "io/posterior_file.hpp"
#include "smc/prior.hpp"
#include "smc/resampling.hpp"
#include "smc/rng.hpp"
#include "smc/sampler.hpp"

namespace kessel::app {

namespace {

using nlohmann::json;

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

// More than 5 % of the draws within 2 % of the box width from a bound: the posterior is shaped
// by the prior box, not by the data (e.g. an outlet whose flow vanishes as R grows).
std::string bound_warning(const ParameterGroup& g, const std::vector<double>& x) {
  const double band = 0.02 * (g.upper - g.lower);
  std::size_t low = 0, high = 0;
  for (double v : x) {
    low += v < g.lower + band;
    high += v > g.upper - band;
  }
  const double n = static_cast<double>(x.size());
  std::ostringstream out;
  if (low > 0.05 * n) out << g.name << ": " << 100.0 * low / n << " % of draws at the lower prior bound " << g.lower;
  if (high > 0.05 * n) out << g.name << ": " << 100.0 * high / n << " % of draws at the upper prior bound " << g.upper;
  return out.str();
}

std::string stem_of(const std::string& output) {
  const std::filesystem::path p(output);
  return (p.parent_path() / p.stem()).string();
}

}  // namespace

int calibrate_command(int argc, char** argv) {
  int threads = 0;
  std::string config_file;
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--threads" && i + 1 < argc) threads = std::atoi(argv[++i]);
    else if (config_file.empty()) config_file = a;
    else throw io::InputError(a, "", "unexpected argument (usage: kessel calibrate CONFIG.json [--threads N])");
  }
  if (config_file.empty()) {
    std::cerr << "usage: kessel calibrate CONFIG.json [--threads N]\n";
    return kExitBadInput;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const WindkesselCalibration problem(io::read_json_file(config_file), config_file, threads);
  const auto& cfg = problem.config();
  const int d = problem.dimension();
  Eigen::VectorXd lower(d), upper(d);
  for (int k = 0; k < d; ++k) {
    lower(k) = cfg.groups[static_cast<std::size_t>(k)].lower;
    upper(k) = cfg.groups[static_cast<std::size_t>(k)].upper;
  }
  const smc::UniformBoxPrior prior(lower, upper);
  std::printf("kessel calibrate: %s, %d parameter(s), %zu observable(s), SNR %g, %d particles, %d thread(s)\n",
              cfg.model_path.c_str(), d, cfg.values.size(), cfg.snr, cfg.smc.particles,
              smc::resolve_threads(cfg.smc.threads));
  smc::SmcCallbacks callbacks;
  callbacks.progress = [&](const smc::StageRecord& r) {
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("  stage zeta %.4f  ESS %7.0f  acceptance %.2f  steps %2d  evaluations %7ld (failed %ld)  %7.1f s\n",
                r.zeta, r.ess, r.acceptance_rate, r.mcmc_steps, r.evaluations, r.failed_evaluations, elapsed);
    std::fflush(stdout);
  };
  const smc::SmcResult result = smc::run(prior, problem, cfg.smc, callbacks);
  if (!result.converged()) {
    std::cerr << "kessel: " << config_file << ": SMC did not finish: " << result.message << "\n";
    return kExitNumerical;
  }
  const smc::ParticleCloud& cloud = result.particles();
  const std::vector<int> ancestors = posterior_ancestors(cloud, cfg.smc.seed);
  const int n = static_cast<int>(ancestors.size());
  const auto m = cfg.values.size();

  // Posterior predictive: the observables of every distinct draw (deterministic per draw).
  Eigen::MatrixXd predictive_particle = Eigen::MatrixXd::Constant(static_cast<int>(m), cloud.theta.cols(), NAN);
  std::vector<char> needed(static_cast<std::size_t>(cloud.theta.cols()), 0);
  for (int a : ancestors) needed[static_cast<std::size_t>(a)] = 1;
  const int n_threads = smc::resolve_threads(cfg.smc.threads);
#pragma omp parallel for schedule(static) num_threads(n_threads)
  for (int i = 0; i < static_cast<int>(cloud.theta.cols()); ++i) {
    if (!needed[static_cast<std::size_t>(i)]) continue;
    if (!problem.observe(cloud.theta.col(i).data(), omp_get_thread_num(), predictive_particle.col(i).data()))
      predictive_particle.col(i).setConstant(NAN);
  }

  io::PosteriorData out;
  out.parameter_names = problem.parameter_names();
  for (std::size_t k = 0; k < m; ++k)
    out.observable_names.push_back(cfg.quantities[k].stat + ":" + cfg.quantities[k].variable);
  out.draws.resize(d, n);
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
                          r.failed_evaluations, r.log_evidence_increment});
  out.particle_theta = cloud.theta;
  out.particle_log_weight = cloud.log_weight;
  out.particle_log_likelihood = cloud.log_likelihood;
  out.config = cfg.resolved.dump();
  out.seed = static_cast<std::int64_t>(cfg.smc.seed);
  out.log_evidence = result.log_evidence();
  out.attributes["snr"] = cfg.snr;
  out.attributes["synthetic_data"] = std::string(cfg.from_model ? "true" : "false");

  // Summary table, warnings, MAP and posterior-mean models.
  const int map = cloud.map_index();
  const auto truth = problem.file_theta();
  std::vector<double> mean(static_cast<std::size_t>(d));
  std::string warnings;
  std::printf("\n%-24s %9s %9s %9s %9s %9s %9s%s\n", "parameter", "mean", "sd", "5%", "50%", "95%",
              "MAP", cfg.from_model ? "     truth" : "");
  for (int k = 0; k < d; ++k) {
    std::vector<double> x(static_cast<std::size_t>(n));
    for (int j = 0; j < n; ++j) x[static_cast<std::size_t>(j)] = out.draws(k, j);
    double s = 0.0, ss = 0.0;
    for (double v : x) s += v;
    const double mu = s / n;
    for (double v : x) ss += (v - mu) * (v - mu);
    mean[static_cast<std::size_t>(k)] = mu;
    std::printf("%-24s %9.4f %9.4f %9.4f %9.4f %9.4f %9.4f", out.parameter_names[static_cast<std::size_t>(k)].c_str(),
                mu, std::sqrt(ss / std::max(n - 1, 1)), quantile(x, 0.05), quantile(x, 0.5),
                quantile(x, 0.95), map >= 0 ? cloud.theta(k, map) : NAN);
    if (cfg.from_model) std::printf(" %9.4f", truth[static_cast<std::size_t>(k)]);
    std::printf("\n");
    const std::string w = bound_warning(cfg.groups[static_cast<std::size_t>(k)], x);
    if (!w.empty()) warnings += w + "\n";
  }
  if (!warnings.empty()) std::cerr << "kessel: warning: posterior piles up against the prior box:\n" << warnings;
  out.warnings = warnings;
  std::printf("log-evidence %.4f, %ld likelihood evaluations (%ld failed), %.1f s\n", result.log_evidence(),
              [&] { long e = 0; for (const auto& r : result.stages()) e += r.evaluations; return e; }(),
              [&] { long f = 0; for (const auto& r : result.stages()) f += r.failed_evaluations; return f; }(),
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  io::write_posterior_file(cfg.output, out);
  const std::string stem = stem_of(cfg.output);
  if (map >= 0) io::write_file_atomically(stem + "_map.json", problem.model_json(cloud.theta.col(map).data()).dump(4) + "\n");
  io::write_file_atomically(stem + "_mean.json", problem.model_json(mean.data()).dump(4) + "\n");
  std::printf("wrote %s, %s_map.json, %s_mean.json\n", cfg.output.c_str(), stem.c_str(), stem.c_str());
  return kExitOk;
}

}  // namespace kessel::app
