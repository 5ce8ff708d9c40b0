#pragma once
// Helpers of the calibration-problem tests: config entries, an SMC run's weighted posterior
// mean and sd, and the check that a synthetic truth is recovered.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "app/windkessel_calibration.hpp"
#include "smc/sampler.hpp"

namespace kessel::test {

using nlohmann::json;

inline json uniform(double lo, double hi) {
  return {{"type", "uniform"}, {"lower", lo}, {"upper", hi}};
}
inline json normal(double mean, double sd) {
  return {{"type", "normal"}, {"mean", mean}, {"sd", sd}};
}

inline json entry(const std::string& block, const std::string& name, const std::string& transform,
                  const json& prior) {
  return {{"block", block}, {"name", name}, {"transform", transform}, {"prior", prior}};
}

inline json config_for(const std::filesystem::path& model, const json& parameters,
                       const json& observations) {
  return {{"model", model.string()},
          {"parameters", parameters},
          {"observations", observations},
          {"smc", {{"particles", 400}, {"seed", 5}, {"threads", 1}}}};
}

struct Posterior {
  std::vector<double> mean, sd;
};

inline Posterior posterior_of(const app::WindkesselCalibration& problem,
                              const smc::SmcResult& result) {
  REQUIRE(result.converged());
  const auto& cloud = result.particles();
  const Eigen::VectorXd W = cloud.normalized_weights();
  Posterior p;
  for (int k = 0; k < problem.dimension(); ++k) {
    const double mu = (cloud.theta.row(k).transpose().array() * W.array()).sum();
    const double var = ((cloud.theta.row(k).transpose().array() - mu).square() * W.array()).sum();
    p.mean.push_back(mu);
    p.sd.push_back(std::sqrt(var));
  }
  return p;
}

inline Posterior sample(const app::WindkesselCalibration& problem) {
  return posterior_of(problem,
                      smc::run(app::make_prior(problem.config()), problem, problem.config().smc));
}

// The synthetic truth within one posterior sd, and the data informative (sd below half the
// prior's).
inline void check_recovers(const app::WindkesselCalibration& problem, const Posterior& post,
                           const std::vector<double>& prior_sd) {
  const auto& truth = problem.truth();
  REQUIRE(truth.size() == post.mean.size());
  for (std::size_t k = 0; k < truth.size(); ++k) {
    CAPTURE(problem.parameter_names()[k]);
    MESSAGE(problem.parameter_names()[k] << ": mean " << post.mean[k] << " sd " << post.sd[k]
                                         << " truth " << truth[k]);
    CHECK(std::fabs(post.mean[k] - truth[k]) < post.sd[k]);
    CHECK(post.sd[k] < 0.5 * prior_sd[k]);
  }
}

inline void check_recovers(const app::WindkesselCalibration& problem,
                           const std::vector<double>& prior_sd) {
  check_recovers(problem, sample(problem), prior_sd);
}

// The same particles and weights, bit for bit, when the run of `config` (result `a`, 1 thread)
// is repeated on 2 threads.
inline void check_same_on_two_threads(const json& config, const smc::SmcResult& a) {
  json two = config;
  two["smc"]["threads"] = 2;
  const app::WindkesselCalibration on_two(two, "t.json", 2);
  const smc::SmcResult b = smc::run(app::make_prior(on_two.config()), on_two, on_two.config().smc);
  REQUIRE(a.particles().theta.size() == b.particles().theta.size());
  CHECK(a.particles().theta == b.particles().theta);
  CHECK(a.particles().normalized_weights() == b.particles().normalized_weights());
}

}  // namespace kessel::test
