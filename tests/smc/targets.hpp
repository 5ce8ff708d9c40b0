#pragma once
// Targets shared by the SMC tests: log-likelihoods with known posteriors and evidences.

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <atomic>
#include <cmath>

#include "smc/likelihood.hpp"
#include "smc/prior.hpp"

namespace kessel::smc::test {

// The acceptance target of benchmarks/smc_gaussian: N(μ, Σ) on the prior U[−3, 3]⁵, so the
// posterior is N(μ, Σ) (up to ~1e−11 of mass outside the box) and log Z = −5 ln 6.
struct Gaussian5 final : LogLikelihood {
  Eigen::VectorXd mu{5};
  Eigen::VectorXd sd{5};
  Eigen::MatrixXd inv_chol;
  double log_norm = 0.0;
  UniformBoxPrior prior{Eigen::VectorXd::Constant(5, -3.0), Eigen::VectorXd::Constant(5, 3.0)};
  double log_z = -5.0 * std::log(6.0);

  Gaussian5() {
    mu << 0.5, -1.0, 0.0, 0.8, -0.3;
    sd << 0.05, 0.1, 0.2, 0.3, 0.4;
    Eigen::MatrixXd corr = Eigen::MatrixXd::Identity(5, 5);
    corr(0, 1) = corr(1, 0) = 0.6;
    corr(2, 3) = corr(3, 2) = -0.4;
    corr(1, 4) = corr(4, 1) = 0.3;
    const Eigen::MatrixXd sigma = sd.asDiagonal() * corr * sd.asDiagonal();
    const Eigen::MatrixXd L = sigma.llt().matrixL();
    inv_chol = L.triangularView<Eigen::Lower>().solve(Eigen::MatrixXd::Identity(5, 5));
    log_norm = -2.5 * std::log(2.0 * M_PI) - L.diagonal().array().log().sum();
  }
  double evaluate(const double* theta, int d, int) const override {
    const Eigen::Map<const Eigen::VectorXd> x(theta, d);
    return log_norm - 0.5 * (inv_chol * (x - mu)).squaredNorm();
  }
};

// 0.3·N(−3·1, I) + 0.7·N(3·1, I) in 2-D on U[−10, 10]²: mode weights 0.3 / 0.7, log Z = −ln 400.
struct Bimodal2 final : LogLikelihood {
  UniformBoxPrior prior{Eigen::VectorXd::Constant(2, -10.0), Eigen::VectorXd::Constant(2, 10.0)};
  double log_z = -std::log(400.0);
  double evaluate(const double* theta, int, int) const override {
    auto log_n = [&](double c) {
      const double a = theta[0] - c, b = theta[1] - c;
      return -std::log(2.0 * M_PI) - 0.5 * (a * a + b * b);
    };
    const double l1 = std::log(0.3) + log_n(-3.0);
    const double l2 = std::log(0.7) + log_n(3.0);
    const double m = std::max(l1, l2);
    return m + std::log(std::exp(l1 - m) + std::exp(l2 - m));
  }
};

// N(0, I₂) on U[−5, 5]² whose evaluation fails for θ₀ > 0 in three ways: NaN on (0, 1], −∞ on
// (1, 2], an exception beyond 2. The posterior is N(0, I) restricted to θ₀ ≤ 0: θ₀ is minus a
// half-normal (mean −√(2/π), variance 1 − 2/π), θ₁ ~ N(0, 1), and log Z = ln(1/2 · 1/100).
struct FailingHalf final : LogLikelihood {
  UniformBoxPrior prior{Eigen::VectorXd::Constant(2, -5.0), Eigen::VectorXd::Constant(2, 5.0)};
  double log_z = std::log(0.5 / 100.0);
  double evaluate(const double* theta, int, int) const override {
    if (theta[0] > 2.0) throw std::runtime_error("solver diverged");
    if (theta[0] > 1.0) return -std::numeric_limits<double>::infinity();
    if (theta[0] > 0.0) return std::numeric_limits<double>::quiet_NaN();
    return -std::log(2.0 * M_PI) - 0.5 * (theta[0] * theta[0] + theta[1] * theta[1]);
  }
};

}  // namespace kessel::smc::test
