// Acceptance benchmark of the SMC engine: prior U[−3, 3]⁵, Gaussian
// likelihood N(θ; μ, Σ), so the posterior is N(μ, Σ) (the box holds all but ~1e−11 of it) and
// log Z = −5 ln 6. Runs the sampler for K seeds and prints a table, then, as the last line, one
// JSON object with the same figures. Each run's single-run error estimates from its genealogy
// (smc/diagnostics.hpp: sd of log Ẑ, sd of each posterior mean) are set against the spread of
// those estimates over the K independent runs.
//
// Overhead = wall time of a run − time spent inside the likelihood batch calls (timed by the
// engine around each evaluate_batch()). Runs single-threaded by default so that the overhead is
// the sampler's own cost, not thread start-up noise.
//
//   smc_gaussian [--seeds K] [--first-seed S] [--threads T] [--particles N] [--kernel K]
//                [--mcmc-steps M] [--decorrelation D] [--final-decorrelation D]
//                [--imh-inflation H] [--ess-target A] [--resampling R] [--waste-free P]
//                [--verbose]
//
// Accuracy per evaluation: the mean squared error (of the posterior means in units of the sd,
// and of log Z) times the evaluations of a run, so that samplers of different cost compare
// (lower is better). With --waste-free P the sd of each posterior mean is also estimated from the
// final stage's chains (smc/diagnostics.hpp, chain_mean_variance) and set against the spread.

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <ctime>
#include <vector>

#include "smc/diagnostics.hpp"
#include "smc/likelihood.hpp"
#include "smc/options.hpp"
#include "smc/prior.hpp"
#include "smc/sampler.hpp"

#include "timing.hpp"

namespace {

using kessel::smc::SmcOptions;

constexpr int kDim = 5;

struct Target {
  Eigen::VectorXd mu{kDim};
  Eigen::VectorXd sd{kDim};
  Eigen::MatrixXd inv_chol;  // L⁻¹ with L Lᵀ = Σ
  double log_norm = 0.0;     // −½ log det(2πΣ)

  Target() {
    mu << 0.5, -1.0, 0.0, 0.8, -0.3;
    sd << 0.05, 0.1, 0.2, 0.3, 0.4;
    Eigen::MatrixXd corr = Eigen::MatrixXd::Identity(kDim, kDim);
    corr(0, 1) = corr(1, 0) = 0.6;
    corr(2, 3) = corr(3, 2) = -0.4;
    corr(1, 4) = corr(4, 1) = 0.3;
    const Eigen::MatrixXd sigma = sd.asDiagonal() * corr * sd.asDiagonal();
    const Eigen::MatrixXd L = sigma.llt().matrixL();
    inv_chol = L.triangularView<Eigen::Lower>().solve(Eigen::MatrixXd::Identity(kDim, kDim));
    log_norm = -0.5 * kDim * std::log(2.0 * M_PI) - L.diagonal().array().log().sum();
  }
};

// Thread-safe: only reads the immutable target.
class GaussianLogLikelihood final : public kessel::smc::LogLikelihood {
 public:
  explicit GaussianLogLikelihood(const Target& t) : t_(t) {}
  double evaluate(const double* theta, int d, kessel::smc::Workspace* /*workspace*/) const override {
    double q = 0.0;
    double r[kDim];
    for (int a = 0; a < d; ++a) r[a] = theta[a] - t_.mu[a];
    for (int a = 0; a < d; ++a) {
      double y = 0.0;
      for (int b = 0; b <= a; ++b) y += t_.inv_chol(a, b) * r[b];
      q += y * y;
    }
    return t_.log_norm - 0.5 * q;
  }

 private:
  const Target& t_;
};

[[noreturn]] void usage(const char* why) {
  std::fprintf(stderr,
               "smc_gaussian: %s\nusage: smc_gaussian [--seeds K] [--first-seed S] [--threads T] "
               "[--particles N] [--kernel rw|independent|mixture] [--mcmc-steps M] "
               "[--decorrelation D] [--final-decorrelation D] [--imh-inflation H] "
               "[--ess-target A] [--resampling R] [--waste-free P] [--verbose]\n",
               why);
  std::exit(2);
}

using kessel::bench::thread_cpu_seconds;

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

int main(int argc, char** argv) {
  int seeds = 30;
  unsigned long first_seed = 1;
  bool verbose = false;
  SmcOptions options;
  options.threads = 1;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> const char* {
      if (i + 1 >= argc) usage(("missing value after " + arg).c_str());
      return argv[++i];
    };
    if (arg == "--seeds") {
      seeds = std::atoi(value());
    } else if (arg == "--first-seed") {
      first_seed = std::strtoul(value(), nullptr, 10);
    } else if (arg == "--threads") {
      options.threads = std::atoi(value());
    } else if (arg == "--particles") {
      options.particles = std::atoi(value());
    } else if (arg == "--mcmc-steps") {
      options.mcmc_steps = std::atoi(value());
    } else if (arg == "--decorrelation") {
      options.decorrelation_target = std::atof(value());
    } else if (arg == "--final-decorrelation") {
      options.final_decorrelation_target = std::atof(value());
    } else if (arg == "--imh-inflation") {
      options.imh_inflation = std::atof(value());
    } else if (arg == "--ess-target") {
      options.ess_target = std::atof(value());
    } else if (arg == "--waste-free") {
      options.waste_free = std::atoi(value());
    } else if (arg == "--kernel") {
      if (!kessel::smc::parse_kernel_type(value(), &options.kernel)) usage("unknown kernel");
    } else if (arg == "--resampling") {
      if (!kessel::smc::parse_resampling_scheme(value(), &options.resampling)) {
        usage("unknown resampling scheme");
      }
    } else if (arg == "--verbose") {
      verbose = true;
    } else {
      usage(("unknown argument " + arg).c_str());
    }
  }
  if (seeds < 1) usage("--seeds must be positive");
  std::string why;
  if (!options.validate(&why)) usage(why.c_str());

  const Target target;
  const GaussianLogLikelihood loglik(target);
  const kessel::smc::UniformBoxPrior prior(Eigen::VectorXd::Constant(kDim, -3.0),
                                           Eigen::VectorXd::Constant(kDim, 3.0));
  const double log_z_true = -kDim * std::log(6.0);

  std::printf("smc_gaussian: N = %d, kernel = %s, mcmc_steps = %s, ess_target = %.2f, "
              "resampling = %s, threads = %d, seeds %lu..%lu\n",
              options.particles, std::string(kessel::smc::to_string(options.kernel)).c_str(),
              options.mcmc_steps > 0 ? std::to_string(options.mcmc_steps).c_str() : "adaptive",
              options.ess_target,
              std::string(kessel::smc::to_string(options.resampling)).c_str(),
              kessel::smc::resolve_threads(options.threads), first_seed,
              first_seed + static_cast<unsigned long>(seeds) - 1);
  std::printf("%6s %7s %9s %11s %11s %10s %6s %9s %10s %9s\n", "seed", "stages", "evals",
              "max|dmu|/sd", "max|dsd|/sd", "logZ err", "moves", "total s", "overhead s",
              "cpu s");

  double sum_mean_err2 = 0.0, max_mean_err = 0.0, sum_sd_err2 = 0.0;
  std::vector<double> logz_err, seconds, overhead, evals, cpu, genealogy_logz_var;
  std::vector<Eigen::VectorXd> means, genealogy_mean_var, chain_mean_var;
  std::vector<int> eves;
  for (int k = 0; k < seeds; ++k) {
    options.seed = first_seed + static_cast<unsigned long>(k);
    const double cpu_start = thread_cpu_seconds();
    const auto start = std::chrono::steady_clock::now();
    const kessel::smc::SmcResult result = kessel::smc::run(prior, loglik, options);
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    cpu.push_back(thread_cpu_seconds() - cpu_start);
    if (!result.converged()) {
      std::fprintf(stderr, "seed %lu: %s\n", options.seed, result.brief_report().c_str());
      return 1;
    }
    if (verbose) {
      for (const auto& r : result.stages()) {
        std::printf("  %s\n", kessel::smc::SmcResult::stage_line(r).c_str());
      }
    }
    const Eigen::VectorXd mean = result.particles().mean();
    const Eigen::VectorXd sd = result.particles().covariance().diagonal().cwiseSqrt();
    const Eigen::ArrayXd em = (mean - target.mu).array() / target.sd.array();
    const Eigen::ArrayXd es = sd.array() / target.sd.array() - 1.0;
    sum_mean_err2 += em.square().sum();
    sum_sd_err2 += es.square().sum();
    const double run_max_mean = em.abs().maxCoeff();
    const double run_max_sd = es.abs().maxCoeff();
    max_mean_err = std::max(max_mean_err, run_max_mean);
    int moves = 0;
    for (const auto& r : result.stages()) moves += r.mcmc_steps;
    logz_err.push_back(result.log_evidence() - log_z_true);
    const kessel::smc::ParticleCloud& cloud = result.particles();
    const Eigen::VectorXd W = cloud.normalized_weights();
    int resamplings = 0;
    for (const auto& r : result.stages()) resamplings += r.resampled ? 1 : 0;
    eves.push_back(kessel::smc::genealogy_eves(cloud.eve, W));
    genealogy_logz_var.push_back(kessel::smc::genealogy_log_evidence_variance(cloud.eve, W, resamplings));
    means.push_back(mean);
    Eigen::VectorXd gv(kDim);
    for (int j = 0; j < kDim; ++j)
      gv[j] = kessel::smc::genealogy_mean_variance(cloud.eve, W, cloud.theta.row(j).transpose());
    genealogy_mean_var.push_back(gv);
    Eigen::VectorXd cv(kDim);
    for (int j = 0; j < kDim; ++j)
      cv[j] = kessel::smc::chain_mean_variance(W, cloud.theta.row(j).transpose(), options.waste_free);
    chain_mean_var.push_back(cv);
    seconds.push_back(wall);
    overhead.push_back(wall - result.state.likelihood_seconds());
    evals.push_back(static_cast<double>(result.state.evaluations()));
    std::printf("%6lu %7d %9ld %11.4f %11.4f %+10.4f %6d %9.4f %10.4f %9.4f\n", options.seed,
                result.state.stage, result.state.evaluations(), run_max_mean, run_max_sd,
                logz_err.back(), moves, wall, overhead.back(), cpu.back());
  }

  const double n = seeds;
  double bias = 0.0;
  for (double e : logz_err) bias += e / n;
  double var = 0.0;
  for (double e : logz_err) var += (e - bias) * (e - bias);
  const double logz_sd = seeds > 1 ? std::sqrt(var / (n - 1.0)) : 0.0;
  double mean_seconds = 0.0, mean_overhead = 0.0, mean_evals = 0.0;
  for (int k = 0; k < seeds; ++k) {
    mean_seconds += seconds[k] / n;
    mean_overhead += overhead[k] / n;
    mean_evals += evals[k] / n;
  }
  const double rms_mean = std::sqrt(sum_mean_err2 / (n * kDim));
  // Genealogy against the spread over runs: sd of log Ẑ, and per coordinate the sd of the mean.
  double gen_logz = 0.0, mean_eves = 0.0;
  Eigen::VectorXd mean_of_means = Eigen::VectorXd::Zero(kDim), gen_mean = Eigen::VectorXd::Zero(kDim);
  Eigen::VectorXd chain_mean = Eigen::VectorXd::Zero(kDim);
  for (int k = 0; k < seeds; ++k) {
    gen_logz += genealogy_logz_var[static_cast<std::size_t>(k)] / n;
    mean_eves += eves[static_cast<std::size_t>(k)] / n;
    mean_of_means += means[static_cast<std::size_t>(k)] / n;
    gen_mean += genealogy_mean_var[static_cast<std::size_t>(k)] / n;
    chain_mean += chain_mean_var[static_cast<std::size_t>(k)] / n;
  }
  Eigen::VectorXd spread_mean = Eigen::VectorXd::Zero(kDim);
  for (int k = 0; k < seeds && seeds > 1; ++k)
    spread_mean += (means[static_cast<std::size_t>(k)] - mean_of_means).array().square().matrix() / (n - 1.0);
  const Eigen::ArrayXd mean_ratio = gen_mean.array().sqrt() / spread_mean.array().sqrt();
  const Eigen::ArrayXd chain_ratio = chain_mean.array().sqrt() / spread_mean.array().sqrt();
  std::printf("\ngenealogy vs spread over the %d runs (%.0f distinct eves per run on average):\n"
              "  sd of log Z: genealogy %.4f (rms over runs), runs %.4f\n"
              "  sd of the posterior means, genealogy / runs per coordinate:", seeds, mean_eves,
              std::sqrt(gen_logz), logz_sd);
  for (int j = 0; j < kDim; ++j) std::printf(" %.2f", mean_ratio[j]);
  std::printf("\n");
  if (options.waste_free > 0) {
    std::printf("  sd of the posterior means, final chains / runs per coordinate:");
    for (int j = 0; j < kDim; ++j) std::printf(" %.2f", chain_ratio[j]);
    std::printf("\n");
  }
  // Accuracy per evaluation: mean squared error × evaluations per run.
  const double mse_mean = sum_mean_err2 / (n * kDim);
  double mse_logz = 0.0;
  for (double e : logz_err) mse_logz += e * e / n;
  std::printf("  MSE x evaluations: posterior means %.2f sd^2, log Z %.2f\n", mse_mean * mean_evals,
              mse_logz * mean_evals);
  const double rms_sd = std::sqrt(sum_sd_err2 / (n * kDim));
  std::printf("\nRMS mean error %.4f sd (max %.4f), RMS sd rel. error %.4f, log Z bias %+.4f "
              "sd %.4f, %.0f evaluations/run\n"
              "wall %.4f s/run (median %.4f, min %.4f), overhead %.4f s/run (median %.4f, min "
              "%.4f), thread CPU %.4f s/run (median %.4f)\n",
              rms_mean, max_mean_err, rms_sd, bias, logz_sd, mean_evals, mean_seconds,
              median(seconds), *std::min_element(seconds.begin(), seconds.end()), mean_overhead,
              median(overhead), *std::min_element(overhead.begin(), overhead.end()),
              [&] {
                double m = 0.0;
                for (double c : cpu) m += c / n;
                return m;
              }(),
              median(cpu));
  std::printf("{\"rms_mean_err_sigma\": %.6f, \"max_mean_err_sigma\": %.6f, \"rms_sd_rel_err\": "
              "%.6f, \"logz_bias\": %.6f, \"logz_sd\": %.6f, \"evals_per_run\": %.1f, "
              "\"seconds_per_run\": %.6f, \"overhead_seconds_per_run\": %.6f, \"seeds\": %d, "
              "\"genealogy_logz_sd\": %.6f, \"genealogy_mean_sd_ratio\": %.4f, \"eves_per_run\": %.1f, "
              "\"waste_free\": %d, \"chain_mean_sd_ratio\": %.4f, \"mse_mean_x_evals\": %.4f, "
              "\"mse_logz_x_evals\": %.4f}\n",
              rms_mean, max_mean_err, rms_sd, bias, logz_sd, mean_evals, mean_seconds,
              mean_overhead, seeds, std::sqrt(gen_logz), mean_ratio.mean(), mean_eves,
              options.waste_free, options.waste_free > 0 ? chain_ratio.mean() : 0.0, mse_mean * mean_evals,
              mse_logz * mean_evals);
  return 0;
}
