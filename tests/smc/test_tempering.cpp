#include <doctest/doctest.h>

#include <boost/random/normal_distribution.hpp>
#include <cmath>
#include <limits>

#include "smc/rng.hpp"
#include "smc/tempering.hpp"
#include "smc/weights.hpp"

using namespace kessel::smc;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// ℓ_i = −½ χ²-like spread, as a Gaussian likelihood gives on prior draws.
Eigen::VectorXd spread_loglik(int n, double scale, std::uint64_t seed) {
  StreamEngine rng(seed);
  boost::random::normal_distribution<double> normal;
  Eigen::VectorXd l(n);
  for (int i = 0; i < n; ++i) {
    double q = 0.0;
    for (int k = 0; k < 5; ++k) {
      const double z = normal(rng) * scale;
      q += z * z;
    }
    l[i] = -0.5 * q - 3.0;
  }
  return l;
}

// ESS of W_i exp(δ ℓ_i), computed independently of tempering.cpp.
double ess_after(const Eigen::VectorXd& W, const Eigen::VectorXd& l, double delta) {
  Eigen::VectorXd log_w(W.size());
  for (Eigen::Index i = 0; i < W.size(); ++i) {
    log_w[i] = W[i] > 0.0 ? std::log(W[i]) + delta * l[i] : -kInf;
  }
  return effective_sample_size_log(log_w);
}

}  // namespace

TEST_CASE("the achieved ESS equals the target alpha N") {
  constexpr int n = 5000;
  for (double alpha : {0.1, 0.3, 0.5, 0.9}) {
    for (double scale : {10.0, 30.0, 1000.0}) {
      CAPTURE(alpha);
      CAPTURE(scale);
      const Eigen::VectorXd l = spread_loglik(n, scale, 3);
      const Eigen::VectorXd W = Eigen::VectorXd::Constant(n, 1.0 / n);
      const TemperingStep step = next_tempering_step(W, l, 1.0, alpha);
      REQUIRE(step.ok);
      CHECK_FALSE(step.reached_max);
      CHECK(step.delta > 0.0);
      CHECK(step.delta < 1.0);
      CHECK(step.cess_fraction == doctest::Approx(alpha).epsilon(1e-6));
      CHECK(ess_after(W, l, step.delta) / n == doctest::Approx(alpha).epsilon(1e-6));
      CHECK(step.iterations <= 6);
      // Log-evidence increment: log of the mean incremental weight.
      double mean = 0.0;
      for (int i = 0; i < n; ++i) mean += std::exp(step.delta * l[i]) / n;
      CHECK(step.log_increment == doctest::Approx(std::log(mean)).epsilon(1e-12));
    }
  }
}

TEST_CASE("conditional ESS with unequal weights hits the target") {
  constexpr int n = 3000;
  const Eigen::VectorXd l = spread_loglik(n, 10.0, 5);
  Eigen::VectorXd W(n);
  StreamEngine rng(9);
  for (int i = 0; i < n; ++i) W[i] = 0.5 + uniform01(rng);
  W /= W.sum();
  Eigen::VectorXd W_next;
  const TemperingStep step = next_tempering_step(W, l, 1.0, 0.5, &W_next);
  REQUIRE(step.ok);
  // The reweighted normalized weights equal normalize(log W + δ ℓ).
  Eigen::VectorXd log_w(n), expected(n);
  for (int i = 0; i < n; ++i) log_w[i] = std::log(W[i]) + step.delta * l[i];
  normalize_log_weights(log_w, expected);
  CHECK((W_next - expected).cwiseAbs().maxCoeff() < 1e-15);
  CHECK(W_next.sum() == doctest::Approx(1.0).epsilon(1e-14));
  // CESS = N (Σ W u)² / Σ W u², computed here directly.
  double a = 0.0, b = 0.0;
  for (int i = 0; i < n; ++i) {
    const double u = std::exp(step.delta * l[i]);
    a += W[i] * u;
    b += W[i] * u * u;
  }
  CHECK(a * a / b == doctest::Approx(0.5).epsilon(1e-6));
  CHECK(step.cess_fraction == doctest::Approx(0.5).epsilon(1e-6));
}

TEST_CASE("a step that keeps the ESS above target jumps straight to the end") {
  constexpr int n = 1000;
  const Eigen::VectorXd l = spread_loglik(n, 0.01, 4);  // nearly flat likelihood
  const Eigen::VectorXd W = Eigen::VectorXd::Constant(n, 1.0 / n);
  const TemperingStep step = next_tempering_step(W, l, 0.75, 0.5);
  REQUIRE(step.ok);
  CHECK(step.reached_max);
  CHECK(step.delta == 0.75);
  CHECK(step.cess_fraction > 0.5);
  // A constant likelihood (zero variance) too.
  const TemperingStep flat = next_tempering_step(W, Eigen::VectorXd::Constant(n, -2.0), 1.0, 0.5);
  CHECK(flat.reached_max);
  CHECK(flat.log_increment == doctest::Approx(-2.0));
}

TEST_CASE("failed particles: the target applies to the surviving weight") {
  constexpr int n = 4000;
  Eigen::VectorXd l = spread_loglik(n, 5.0, 6);
  for (int i = 0; i < n; i += 10) l[i] = -kInf;  // 10 % failed...
  for (int i = 1; i < n; i += 10) l[i] = -kInf;  // ...20 % failed
  const Eigen::VectorXd W = Eigen::VectorXd::Constant(n, 1.0 / n);
  Eigen::VectorXd W_next;
  const TemperingStep step = next_tempering_step(W, l, 1.0, 0.5, &W_next);
  REQUIRE(step.ok);
  CHECK(step.cess_fraction == doctest::Approx(0.5 * 0.8).epsilon(1e-6));
  for (int i = 0; i < n; i += 10) CHECK(W_next[i] == 0.0);  // failed particles lose their weight
  CHECK(ess_after(W, l, step.delta) / n == doctest::Approx(0.4).epsilon(1e-6));
  // The increment counts the failures as zero likelihood.
  double mean = 0.0;
  for (int i = 0; i < n; ++i) mean += std::isfinite(l[i]) ? std::exp(step.delta * l[i]) / n : 0.0;
  CHECK(step.log_increment == doctest::Approx(std::log(mean)).epsilon(1e-12));
}

TEST_CASE("no surviving particle is reported, not hidden") {
  const Eigen::VectorXd W = Eigen::VectorXd::Constant(10, 0.1);
  const TemperingStep step = next_tempering_step(W, Eigen::VectorXd::Constant(10, -kInf), 1.0, 0.5);
  CHECK_FALSE(step.ok);
}
