#pragma once
// Targets shared by the SMC tests: log-likelihoods with known posteriors and evidences.

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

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
  double evaluate(const double* theta, int d, Workspace*) const override {
    const Eigen::Map<const Eigen::VectorXd> x(theta, d);
    return log_norm - 0.5 * (inv_chol * (x - mu)).squaredNorm();
  }
};

// 0.3·N(−3·1, I) + 0.7·N(3·1, I) in 2-D on U[−10, 10]²: mode weights 0.3 / 0.7, log Z = −ln 400.
struct Bimodal2 final : LogLikelihood {
  UniformBoxPrior prior{Eigen::VectorXd::Constant(2, -10.0), Eigen::VectorXd::Constant(2, 10.0)};
  double log_z = -std::log(400.0);
  double evaluate(const double* theta, int, Workspace*) const override {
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
  double evaluate(const double* theta, int, Workspace*) const override {
    if (theta[0] > 2.0) throw std::runtime_error("solver diverged");
    if (theta[0] > 1.0) return -std::numeric_limits<double>::infinity();
    if (theta[0] > 0.0) return std::numeric_limits<double>::quiet_NaN();
    return -std::log(2.0 * M_PI) - 0.5 * (theta[0] * theta[0] + theta[1] * theta[1]);
  }
};


// Gaussian5 with a surrogate for delayed acceptance: `kind` 0 the exact ℓ (ℓ̃ = ℓ), 1 a
// deliberately wrong one (mean shifted by half an sd, sds inflated by 30 %, offset 3), 2 that
// wrong one failing (NaN) for θ₀ > 0.5.
struct Surrogate5 final : LogLikelihood {
  const Gaussian5& exact;
  int kind;
  mutable std::atomic<long> calls{0};
  Surrogate5(const Gaussian5& g, int k) : exact(g), kind(k) {}
  double evaluate(const double* theta, int d, Workspace* t) const override {
    ++calls;
    if (kind == 0) return exact.evaluate(theta, d, t);
    if (kind == 2 && theta[0] > 0.5) return std::numeric_limits<double>::quiet_NaN();
    const Eigen::Map<const Eigen::VectorXd> x(theta, d);
    return 3.0 + exact.log_norm -
           0.5 * (exact.inv_chol * (x - exact.mu - 0.5 * exact.sd)).squaredNorm() / (1.3 * 1.3);
  }
};

struct DelayedGaussian5 final : LogLikelihood {
  Gaussian5 base;
  Surrogate5 approx;
  mutable std::atomic<long> calls{0};
  // Batches of ℓ outside the moves (move −1): (stage, columns), in call order.
  mutable std::vector<std::pair<int, long>> unmoved_batches;
  explicit DelayedGaussian5(int kind) : approx(base, kind) {}
  double evaluate(const double* theta, int d, Workspace* t) const override {
    ++calls;
    return base.evaluate(theta, d, t);
  }
  void evaluate_batch(const Eigen::Ref<const Eigen::MatrixXd>& theta, Eigen::Ref<Eigen::VectorXd> loglik,
                      const BatchContext& ctx) const override {
    if (ctx.move < 0) unmoved_batches.emplace_back(ctx.stage, static_cast<long>(theta.cols()));
    LogLikelihood::evaluate_batch(theta, loglik, ctx);
  }
  const LogLikelihood* surrogate() const override { return &approx; }
  double surrogate_cost() const override { return 0.1; }
};


// Delayed acceptance with a handoff: the surrogate leaves [1, θ] for the full evaluation of the
// same θ ([0, θ] where it fails, or, if `silent`, nothing at all there); the full likelihood
// checks that what it is handed belongs to its own θ (all zeros after a silent failure).
struct HandoffSurrogate5 final : LogLikelihood {
  Surrogate5 inner;
  bool silent;
  HandoffSurrogate5(const Gaussian5& g, int kind, bool s) : inner(g, kind), silent(s) {}
  double evaluate(const double* theta, int d, Workspace* t) const override { return inner.evaluate(theta, d, t); }
  double evaluate_with_payload(const double* theta, int d, Workspace* t, double* payload,
                               const double* /*handoff*/) const override {
    const double v = inner.evaluate(theta, d, t);
    if (payload != nullptr && !(silent && !std::isfinite(v))) {
      payload[0] = std::isfinite(v) ? 1.0 : 0.0;
      std::copy(theta, theta + d, payload + 1);
    }
    return v;
  }
  int handoff_size() const override { return 6; }
};

struct HandoffGaussian5 final : LogLikelihood {
  Gaussian5 base;
  HandoffSurrogate5 approx;
  mutable std::atomic<long> calls{0}, handed{0}, wrong{0}, invalid{0}, zeros{0};
  explicit HandoffGaussian5(int kind, bool silent = false) : approx(base, kind, silent) {}
  double evaluate(const double* theta, int d, Workspace* t) const override {
    ++calls;
    return base.evaluate(theta, d, t);
  }
  double evaluate_with_payload(const double* theta, int d, Workspace* t, double* payload,
                               const double* handoff) const override {
    if (handoff != nullptr) {
      ++handed;
      const bool failed = theta[0] > 0.5;  // where kind 2's ℓ̃ fails
      if (approx.silent && failed) {
        if (std::all_of(handoff, handoff + approx.handoff_size(), [](double x) { return x == 0.0; })) ++zeros;
        else ++wrong;
      } else if (!std::equal(theta, theta + d, handoff + 1)) {
        ++wrong;
      }
      if (handoff[0] != (failed ? 0.0 : 1.0)) ++invalid;
    }
    return LogLikelihood::evaluate_with_payload(theta, d, t, payload, nullptr);
  }
  const LogLikelihood* surrogate() const override { return &approx; }
  double surrogate_cost() const override { return 0.1; }
};


}  // namespace kessel::smc::test
