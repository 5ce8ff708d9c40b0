// Multi-seed z-score and spread tests of kessel::smc::run (seed_study.hpp) on three targets
// whose posterior moments and log Z are known independently of the sampler: a conjugate 5-D
// Gaussian (closed form), a curved 2-D banana (Simpson quadrature on a grid) and a two-mode
// Gaussian mixture under a Gaussian prior (closed form).

#include <doctest/doctest.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/LU>
#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "../quadrature.hpp"
#include "seed_study.hpp"
#include "smc/sampler.hpp"

using namespace kessel::smc;
using kessel::smc::test::check_series;
using kessel::smc::test::GridMoments;
using kessel::smc::test::simpson_moments;
using kessel::smc::test::iid_sd_of_sd;
using kessel::smc::test::Series;
using kessel::smc::test::SpreadBounds;

namespace {

constexpr int kSeeds = 200;

// The samplers studied: the mixture kernel with standard and with waste-free stages (chains of
// 10), and the random walk with standard stages.
struct Variant {
  KernelType kernel;
  int waste_free;
  std::string name() const {
    return std::string(to_string(kernel)) + (waste_free > 0 ? ", waste-free " + std::to_string(waste_free) : "");
  }
};
const Variant kVariants[] = {{KernelType::kMixture, 0}, {KernelType::kMixture, 10}, {KernelType::kRandomWalk, 0}};

// On the banana and the two modes, waste-free chains of 10 stay correlated: measured κ = 6.3–10.3
// and 6.9–7.6 (standard stages 0.8–1.7) at 9 000 evaluations per run against 42 000 and 28 000,
// i.e. 1.6–1.9 times the variance per evaluation; their bias tests hold as for the others.
SpreadBounds waste_free_bounds(const Variant& v) {
  SpreadBounds b;
  if (v.waste_free > 0) b.kappa_max = 15.0;
  return b;
}

SmcOptions study_options(int particles, int seed, KernelType kernel, int waste_free) {
  SmcOptions o;
  o.particles = particles;
  o.kernel = kernel;
  o.waste_free = waste_free;
  o.seed = 1000 + static_cast<std::uint64_t>(seed);
  o.threads = 1;
  return o;
}

// Mean, sd and log Z of every seed's run (then `extra` of its cloud, if given); the truths and
// σ_iid are filled in by the caller. waste_free: SmcOptions::waste_free (0 = standard stages).
std::vector<Series> run_seeds(const Prior& prior, const LogLikelihood& loglik, int particles,
                              KernelType kernel, int waste_free,
                              const std::function<double(const ParticleCloud&)>& extra = {}) {
  const int d = prior.dimension();
  std::vector<Series> out(static_cast<std::size_t>(2 * d + 1 + (extra ? 1 : 0)));
  for (int a = 0; a < d; ++a) {
    out[static_cast<std::size_t>(a)].name = "mean " + std::to_string(a);
    out[static_cast<std::size_t>(d + a)].name = "sd " + std::to_string(a);
  }
  out[static_cast<std::size_t>(2 * d)].name = "log Z";
  if (extra) out.back().name = "extra";
  double evaluations = 0.0;
  for (int seed = 0; seed < kSeeds; ++seed) {
    const SmcResult r = run(prior, loglik, study_options(particles, seed, kernel, waste_free));
    REQUIRE_MESSAGE(r.converged(), r.brief_report());
    evaluations += static_cast<double>(r.state.evaluations()) / kSeeds;
    const Eigen::VectorXd mean = r.particles().mean();
    const Eigen::VectorXd sd = r.particles().covariance().diagonal().cwiseSqrt();
    for (int a = 0; a < d; ++a) {
      out[static_cast<std::size_t>(a)].x.push_back(mean[a]);
      out[static_cast<std::size_t>(d + a)].x.push_back(sd[a]);
    }
    out[static_cast<std::size_t>(2 * d)].x.push_back(r.log_evidence());
    if (extra) out.back().x.push_back(extra(r.particles()));
  }
  MESSAGE(to_string(kernel) << (waste_free > 0 ? ", waste-free " + std::to_string(waste_free) : std::string())
                            << ": " << evaluations << " evaluations per run");
  return out;
}

// Truths and σ_iid from per-coordinate mean, variance and fourth central moment.
void set_truths(std::vector<Series>& s, const Eigen::VectorXd& mean, const Eigen::VectorXd& var,
                const Eigen::VectorXd& mu4, double log_z, int particles) {
  const int d = static_cast<int>(mean.size());
  for (int a = 0; a < d; ++a) {
    Series& m = s[static_cast<std::size_t>(a)];
    m.truth = mean[a];
    m.iid_sd = std::sqrt(var[a] / particles);
    Series& sd = s[static_cast<std::size_t>(d + a)];
    sd.truth = std::sqrt(var[a]);
    sd.iid_sd = iid_sd_of_sd(var[a], mu4[a], particles);
  }
  s[static_cast<std::size_t>(2 * d)].truth = log_z;
}

double log_normal_density(const Eigen::VectorXd& x, const Eigen::VectorXd& mu,
                          const Eigen::MatrixXd& sigma) {
  const Eigen::LLT<Eigen::MatrixXd> llt(sigma);
  const Eigen::MatrixXd L = llt.matrixL();
  const Eigen::VectorXd w = L.triangularView<Eigen::Lower>().solve(x - mu);
  return -0.5 * static_cast<double>(x.size()) * std::log(2.0 * M_PI) -
         L.diagonal().array().log().sum() - 0.5 * w.squaredNorm();
}

// (a) Prior θ ~ N(μ₀, T) (independent normals), likelihood ℓ(θ) = log N(y; θ, Σ) with a
// correlated Σ. Posterior N(m, V), V = (Σ⁻¹ + T⁻¹)⁻¹, m = V(Σ⁻¹y + T⁻¹μ₀); Z = N(y; μ₀, Σ + T).
struct ConjugateGaussian5 final : LogLikelihood {
  Eigen::VectorXd mu0{5}, tau{5}, y{5};
  Eigen::MatrixXd sigma;
  Eigen::MatrixXd sigma_inv_chol;
  double log_norm = 0.0;
  IndependentPrior prior{marginals()};

  std::vector<Marginal> marginals() {
    mu0 << 0.0, 1.0, -1.0, 0.5, 0.0;
    tau << 1.0, 1.5, 2.0, 1.0, 3.0;
    std::vector<Marginal> m;
    for (int a = 0; a < 5; ++a) m.push_back(Marginal::normal(mu0[a], tau[a]));
    return m;
  }
  ConjugateGaussian5() {
    y << 0.7, -0.4, 1.2, 0.9, -2.0;
    Eigen::VectorXd s(5);
    s << 0.3, 0.5, 0.8, 0.4, 1.0;
    Eigen::MatrixXd corr = Eigen::MatrixXd::Identity(5, 5);
    corr(0, 1) = corr(1, 0) = 0.7;
    corr(2, 3) = corr(3, 2) = -0.5;
    corr(1, 4) = corr(4, 1) = 0.4;
    sigma = s.asDiagonal() * corr * s.asDiagonal();
    const Eigen::MatrixXd L = sigma.llt().matrixL();
    sigma_inv_chol = L.triangularView<Eigen::Lower>().solve(Eigen::MatrixXd::Identity(5, 5));
    log_norm = -2.5 * std::log(2.0 * M_PI) - L.diagonal().array().log().sum();
  }
  double evaluate(const double* theta, int d, Workspace*) const override {
    const Eigen::Map<const Eigen::VectorXd> x(theta, d);
    return log_norm - 0.5 * (sigma_inv_chol * (y - x)).squaredNorm();
  }
};

}  // namespace

TEST_CASE("200 seeds, conjugate 5-D Gaussian: posterior mean, sd and log Z are unbiased") {
  const ConjugateGaussian5 g;
  constexpr int kN = 2000;
  for (const Variant& v : kVariants) {
  CAPTURE(v.name());
  std::vector<Series> s = run_seeds(g.prior, g, kN, v.kernel, v.waste_free);
  const Eigen::MatrixXd T = g.tau.array().square().matrix().asDiagonal();
  const Eigen::MatrixXd V = (g.sigma.inverse() + T.inverse()).inverse();
  const Eigen::VectorXd m = V * (g.sigma.inverse() * g.y + T.inverse() * g.mu0);
  const Eigen::VectorXd var = V.diagonal();
  const Eigen::VectorXd mu4 = 3.0 * var.array().square();
  set_truths(s, m, var, mu4, log_normal_density(g.y, g.mu0, g.sigma + T), kN);
  check_series(s, SpreadBounds{}, v.name());
  }
}

namespace {

// (b) Banana on the prior U([−6, 6] × [−4, 14]): θ₀ ~ N(0, a²), θ₁ | θ₀ ~ N(b(θ₀² − a²), s²);
// a = 1.2, b = 0.8, s = 0.5 bend the ridge by ≈ 9 s over ±3 sd of θ₀.
struct Banana final : LogLikelihood {
  static constexpr double a = 1.2, b = 0.8, s = 0.5;
  UniformBoxPrior prior{Eigen::Vector2d(-6.0, -4.0), Eigen::Vector2d(6.0, 14.0)};
  double evaluate(const double* theta, int, Workspace*) const override {
    const double r = theta[1] - b * (theta[0] * theta[0] - a * a);
    return -std::log(2.0 * M_PI * a * s) - 0.5 * (theta[0] * theta[0] / (a * a) + r * r / (s * s));
  }
};

}  // namespace

TEST_CASE("200 seeds, curved banana: posterior mean, sd and log Z against quadrature") {
  const Banana banana;
  constexpr int kN = 2000;
  for (const Variant& v : kVariants) {
  CAPTURE(v.name());
  std::vector<Series> s = run_seeds(banana.prior, banana, kN, v.kernel, v.waste_free);
  const double log_p = -std::log(12.0 * 18.0);
  // Spacing 0.01 × 0.015: the ridge is ≥ s / (2 b · 6) ≈ 0.05 wide across θ₀ where it is steepest.
  const GridMoments q = simpson_moments(
      [&](double x, double y) {
        const double t[2] = {x, y};
        return log_p + banana.evaluate(t, 2, 0);
      },
      Eigen::Vector2d(-6.0, -4.0), Eigen::Vector2d(6.0, 14.0), 1200);
  set_truths(s, q.mean, q.var, q.mu4, q.log_z, kN);
  check_series(s, waste_free_bounds(v), v.name());
  }
}

namespace {

// (c) Prior θ ~ N(0, τ² I₃), τ = 4; likelihood π₁ N(θ; μ₁, D₁) + π₂ N(θ; μ₂, D₂) with diagonal
// D_k. Each component times the prior is Z_k N(θ; m_k, V_k): V_k = (D_k⁻¹ + τ⁻²)⁻¹,
// m_k = V_k D_k⁻¹ μ_k, Z_k = π_k N(μ_k; 0, D_k + τ² I); the posterior is the mixture with weights
// w_k = Z_k / Z, Z = Z₁ + Z₂. The modes are ≥ 12 sds apart, so a particle's mode is the sign of
// Σ_a θ_a.
struct TwoModes final : LogLikelihood {
  static constexpr double tau = 4.0;
  double pi[2] = {0.35, 0.65};
  Eigen::Vector3d mu[2] = {Eigen::Vector3d(-2.5, -2.0, -3.0), Eigen::Vector3d(2.5, 2.0, 3.0)};
  Eigen::Vector3d sd[2] = {Eigen::Vector3d(0.6, 0.6, 0.6), Eigen::Vector3d(0.8, 0.5, 0.7)};
  IndependentPrior prior{std::vector<Marginal>(3, Marginal::normal(0.0, tau))};

  static double log_n(const Eigen::Vector3d& x, const Eigen::Vector3d& m, const Eigen::Vector3d& v) {
    return -1.5 * std::log(2.0 * M_PI) - 0.5 * v.array().log().sum() -
           0.5 * ((x - m).array().square() / v.array()).sum();
  }
  double evaluate(const double* theta, int, Workspace*) const override {
    const Eigen::Vector3d x(theta[0], theta[1], theta[2]);
    const double l0 = std::log(pi[0]) + log_n(x, mu[0], sd[0].array().square());
    const double l1 = std::log(pi[1]) + log_n(x, mu[1], sd[1].array().square());
    const double top = std::max(l0, l1);
    return top + std::log(std::exp(l0 - top) + std::exp(l1 - top));
  }
  // log Z_k, m_k, diag V_k.
  double log_zk(int k) const {
    return std::log(pi[k]) + log_n(Eigen::Vector3d::Zero(), mu[k],
                                   sd[k].array().square() + tau * tau);
  }
  Eigen::Vector3d vk(int k) const {
    return (sd[k].array().square().inverse() + 1.0 / (tau * tau)).inverse();
  }
  Eigen::Vector3d mk(int k) const {
    return vk(k).array() * mu[k].array() / sd[k].array().square();
  }
};

}  // namespace

TEST_CASE("200 seeds, two separated modes: weight, mean, sd and log Z against the closed form") {
  const TwoModes t;
  constexpr int kN = 2000;
  // The mixture kernel only: a random walk cannot cross between the modes, so its mode weights
  // stay those of the tempering path (unbiased, but κ ≈ 4.5 for the weight, measured).
  for (const Variant& v : {kVariants[0], kVariants[1]}) {
  CAPTURE(v.name());
  std::vector<Series> s = run_seeds(t.prior, t, kN, v.kernel, v.waste_free, [](const ParticleCloud& c) {
    const Eigen::VectorXd W = c.normalized_weights();
    double w1 = 0.0;
    for (int i = 0; i < c.size(); ++i) w1 += c.theta.col(i).sum() > 0.0 ? W[i] : 0.0;
    return w1;
  });
  Series& weight = s.back();
  weight.name = "weight 1";
  const double lz0 = t.log_zk(0), lz1 = t.log_zk(1);
  const double log_z = std::max(lz0, lz1) + std::log1p(std::exp(-std::fabs(lz0 - lz1)));
  const double w[2] = {std::exp(lz0 - log_z), std::exp(lz1 - log_z)};
  weight.truth = w[1];
  weight.iid_sd = std::sqrt(w[0] * w[1] / kN);
  // Per coordinate: mixture mean, variance and fourth central moment Σ_k w_k (δ⁴ + 6δ²v + 3v²).
  Eigen::VectorXd mean(3), var(3), mu4(3);
  for (int a = 0; a < 3; ++a) {
    mean[a] = w[0] * t.mk(0)[a] + w[1] * t.mk(1)[a];
    var[a] = mu4[a] = 0.0;
    for (int k = 0; k < 2; ++k) {
      const double dk = t.mk(k)[a] - mean[a], vka = t.vk(k)[a];
      var[a] += w[k] * (vka + dk * dk);
      mu4[a] += w[k] * (dk * dk * dk * dk + 6.0 * dk * dk * vka + 3.0 * vka * vka);
    }
  }
  set_truths(s, mean, var, mu4, log_z, kN);
  check_series(s, waste_free_bounds(v), v.name());
  }
}
