// The Student-t independent proposal (smc/mcmc.hpp): its density against Boost.Math and
// quadrature, its draws against the t CDF, its invariance on a heavy-tailed target, and the
// sampler with the adaptive Gaussian/t choice on a 2-D Student-t posterior (quadrature moments,
// bit-identical on 1 and 2 threads).

#include <doctest/doctest.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <boost/math/distributions/students_t.hpp>
#include <boost/random/chi_squared_distribution.hpp>
#include <boost/random/mersenne_twister.hpp>
#include <boost/random/normal_distribution.hpp>
#include <cmath>
#include <cstring>
#include <vector>

#include "quadrature.hpp"
#include "targets.hpp"
#include "smc/mcmc.hpp"
#include "smc/sampler.hpp"

using namespace kessel::smc;

namespace {

// 2-D Student-t t_ν(μ, Σ) as a log-likelihood (normalized), with exact draws.
struct StudentT2 final : LogLikelihood {
  double nu;
  Eigen::Vector2d mu;
  Eigen::Matrix2d L, L_inv;
  StudentT2(double nu_, Eigen::Vector2d mu_, Eigen::Matrix2d sigma) : nu(nu_), mu(mu_) {
    L = sigma.llt().matrixL();
    L_inv = L.inverse();
  }
  double evaluate(const double* theta, int, Workspace*) const override {
    const Eigen::Vector2d w = L_inv * (Eigen::Vector2d(theta[0], theta[1]) - mu);
    return student_t_log_density(w.squaredNorm(), 2, nu) - std::log(L(0, 0) * L(1, 1));
  }
  // μ + L z / √(χ²_ν/ν), from a generator independent of the engine's streams.
  Eigen::MatrixXd draws(int n, unsigned seed) const {
    boost::random::mt19937 gen(seed);
    boost::random::normal_distribution<double> normal;
    boost::random::chi_squared_distribution<double> chi2(nu);
    Eigen::MatrixXd x(2, n);
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector2d z(normal(gen), normal(gen));
      x.col(i) = mu + L * z / std::sqrt(chi2(gen) / nu);
    }
    return x;
  }
};

double ks_one_sample(std::vector<double> x, double nu, double loc, double scale) {
  std::sort(x.begin(), x.end());
  const boost::math::students_t t(nu);
  const double n = static_cast<double>(x.size());
  double d = 0.0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double F = boost::math::cdf(t, (x[i] - loc) / scale);
    d = std::max({d, std::fabs(F - static_cast<double>(i) / n), std::fabs(F - (i + 1.0) / n)});
  }
  return d;
}

double ks_two_sample(std::vector<double> a, std::vector<double> b) {
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  std::size_t i = 0, j = 0;
  double d = 0.0;
  while (i < a.size() && j < b.size()) {
    if (a[i] <= b[j]) ++i; else ++j;
    d = std::max(d, std::fabs(static_cast<double>(i) / a.size() - static_cast<double>(j) / b.size()));
  }
  return d;
}

std::vector<double> row(const Eigen::MatrixXd& x, int r) {
  std::vector<double> v(static_cast<std::size_t>(x.cols()));
  for (int i = 0; i < x.cols(); ++i) v[static_cast<std::size_t>(i)] = x(r, i);
  return v;
}

// A cloud at the given particles, with ℓ and log p filled in.
ParticleCloud cloud_at(const Eigen::MatrixXd& theta, const Prior& prior, const LogLikelihood& l) {
  ParticleCloud c;
  c.resize(2, static_cast<int>(theta.cols()));
  c.theta = theta;
  c.log_weight.setZero();
  for (int i = 0; i < c.size(); ++i) {
    c.log_prior[i] = prior.log_density(c.theta.col(i).data());
    c.log_likelihood[i] = l.evaluate(c.theta.col(i).data(), 2, 0);
  }
  return c;
}

CloudMoments geometry(const Eigen::Vector2d& m, const Eigen::Matrix2d& S) {
  CloudMoments q;
  q.mean = m;
  q.covariance = S;
  q.chol = S.llt().matrixL();
  return q;
}

}  // namespace

TEST_CASE("Student-t log-density: Boost.Math in 1-D, unit mass and 1-D marginals in 2-D and 3-D") {
  for (double nu : {1.0, 3.0, 5.0, 30.0}) {
    const boost::math::students_t t(nu);
    for (double x : {0.0, 0.3, -1.7, 4.0, 25.0}) {
      CAPTURE(nu);
      CAPTURE(x);
      CHECK(student_t_log_density(x * x, 1, nu) ==
            doctest::Approx(std::log(boost::math::pdf(t, x))).epsilon(1e-12));
    }
  }
  // Radial mass ∫ f(r²) |S^{d−1}| r^{d−1} dr = 1 (midpoint rule in u = r / (1 + r), r ∈ [0, ∞)).
  for (int d : {2, 3}) {
    const double sphere = d == 2 ? 2.0 * M_PI : 4.0 * M_PI;
    double mass = 0.0;
    constexpr int kSteps = 200000;
    for (int k = 0; k < kSteps; ++k) {
      const double u = (k + 0.5) / kSteps, r = u / (1.0 - u), dr = 1.0 / ((1.0 - u) * (1.0 - u));
      mass += std::exp(student_t_log_density(r * r, d)) * sphere * std::pow(r, d - 1) * dr / kSteps;
    }
    CAPTURE(d);
    CHECK(mass == doctest::Approx(1.0).epsilon(1e-6));
  }
  // The 2-D density's marginal in w₀ is the 1-D t_ν (trapezoid in w₁ = tan φ).
  const boost::math::students_t t5(kStudentNu);
  for (double w0 : {0.0, 1.2, -3.5}) {
    double m = 0.0;
    constexpr int kSteps = 100000;
    for (int k = 0; k < kSteps; ++k) {
      const double phi = -0.5 * M_PI + (k + 0.5) * M_PI / kSteps, w1 = std::tan(phi);
      m += std::exp(student_t_log_density(w0 * w0 + w1 * w1, 2)) * (1.0 + w1 * w1) * M_PI / kSteps;
    }
    CAPTURE(w0);
    CHECK(m == doctest::Approx(boost::math::pdf(t5, w0)).epsilon(1e-6));
  }
}

TEST_CASE("Student-t proposal on its own target: every move is accepted and the draws are t_5") {
  // ℓ = log t_5(θ; m, S) on a box holding all but ~1e−7 of it: the MH ratio of the t proposal
  // with geometry (m, S) is exactly 1 wherever it lands, so the moved cloud is the proposals.
  const Eigen::Vector2d m(0.5, -1.0);
  Eigen::Matrix2d S;
  S << 0.8, 0.3, 0.3, 0.5;
  const StudentT2 target(kStudentNu, m, S);
  const UniformBoxPrior prior(Eigen::Vector2d(-500.0, -500.0), Eigen::Vector2d(500.0, 500.0));
  constexpr int kN = 5000;
  ParticleCloud c = cloud_at(target.draws(kN, 3), prior, target);
  WorkspacePool workspaces(1);
  Rejuvenator kernel(prior, target, kN, 1, workspaces);
  kernel.begin_stage(c, geometry(m, S), 1.0);
  BatchTally tally, surrogate_tally;
  const MoveStats s = kernel.move(c, 1.0, 1.0, 1.0, 5, 1, 0, tally, surrogate_tally, 1.0, 1.0);
  CHECK(s.proposals_t == kN);
  CHECK(s.accepted_t >= kN - 2);  // rounding of log1p at the ratio's 1 only
  // One-sample KS against the marginals m_a + √S_aa t_5 at level 10⁻³ (1.95/√N).
  for (int a = 0; a < 2; ++a) {
    CAPTURE(a);
    CHECK(ks_one_sample(row(c.theta, a), kStudentNu, m[a], std::sqrt(S(a, a))) < 1.95 / std::sqrt(kN));
  }
}

TEST_CASE("the Gaussian/t/random-walk mixture leaves a heavy-tailed target invariant") {
  // Exact draws of t_3(μ, Σ); five moves with geometry off the target (shifted, too narrow);
  // two-sample KS against fresh draws on θ₀, θ₁ and θ₀ ± θ₁ at level 10⁻³.
  Eigen::Matrix2d sigma;
  sigma << 1.0, -0.6, -0.6, 2.0;
  const StudentT2 target(3.0, Eigen::Vector2d(1.0, 2.0), sigma);
  const UniformBoxPrior prior(Eigen::Vector2d(-1e4, -1e4), Eigen::Vector2d(1e4, 1e4));
  constexpr int kN = 4000;
  ParticleCloud c = cloud_at(target.draws(kN, 21), prior, target);
  WorkspacePool workspaces(1);
  Rejuvenator kernel(prior, target, kN, 1, workspaces);
  kernel.begin_stage(c, geometry(Eigen::Vector2d(1.5, 1.5), 0.5 * sigma), 1.0);
  BatchTally tally, surrogate_tally;
  MoveStats total;
  for (int move = 0; move < 5; ++move)
    total += kernel.move(c, 1.0, 0.7, 1.0, 9, 1, move, tally, surrogate_tally, 1.0, 0.5);
  CHECK(total.accepted_t > 0);
  CHECK(total.accepted_imh > total.accepted_t);
  CHECK(total.accepted_rw > 0);
  const Eigen::MatrixXd fresh = target.draws(kN, 22);
  const double critical = 1.95 * std::sqrt(2.0 / kN);
  for (const Eigen::Vector2d& u : {Eigen::Vector2d(1, 0), Eigen::Vector2d(0, 1), Eigen::Vector2d(1, 1),
                                  Eigen::Vector2d(1, -1)}) {
    const Eigen::MatrixXd a = u.transpose() * c.theta, b = u.transpose() * fresh;
    CAPTURE(u.transpose());
    CHECK(ks_two_sample(row(a, 0), row(b, 0)) < critical);
  }
}

namespace {

// t_5(μ, Σ) on U[−25, 25]²: heavy tails that the fitted Gaussian under-covers.
struct HeavyTailed {
  StudentT2 target{5.0, Eigen::Vector2d(1.0, -2.0),
                   (Eigen::Matrix2d() << 1.0, 0.5, 0.5, 0.8).finished()};
  UniformBoxPrior prior{Eigen::Vector2d(-25.0, -25.0), Eigen::Vector2d(25.0, 25.0)};
};

SmcOptions heavy_options(int threads) {
  SmcOptions o;
  o.particles = 4000;
  o.seed = 31;
  o.threads = threads;
  return o;
}

bool same_bits(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return a.size() == b.size() &&
         std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<std::size_t>(a.size())) == 0;
}

}  // namespace

TEST_CASE("a 2-D Student-t posterior: moments and log Z against quadrature, the t share adapts up") {
  const HeavyTailed h;
  const SmcResult r = run(h.prior, h.target, heavy_options(1));
  REQUIRE_MESSAGE(r.converged(), r.brief_report());
  const kessel::smc::test::GridMoments q = kessel::smc::test::simpson_moments(
      [&](double x, double y) {
        const double t[2] = {x, y};
        return -std::log(2500.0) + h.target.evaluate(t, 2, 0);
      },
      Eigen::Vector2d(-25.0, -25.0), Eigen::Vector2d(25.0, 25.0), 2000);
  const Eigen::VectorXd mean = r.particles().mean();
  const Eigen::VectorXd sd = r.particles().covariance().diagonal().cwiseSqrt();
  // MC error at N = 4000 with a sampler inefficiency of ≤ 4: 0.03 sd for a mean; the sd of a
  // t_5 sample sd is √((κ − 1)/4N) = 2.2 % (kurtosis κ = 9), twice that with the inefficiency.
  for (int a = 0; a < 2; ++a) {
    CAPTURE(a);
    const double s = std::sqrt(q.var[a]);
    CHECK(std::fabs(mean[a] - q.mean[a]) < 0.15 * s);
    CHECK(std::fabs(sd[a] / s - 1.0) < 0.15);
  }
  CHECK(std::fabs(r.log_evidence() - q.log_z) < 0.15);
  MESSAGE("t share " << r.state.adaptation.t_share << ", imh share " << r.state.adaptation.imh_share);
  CHECK(r.state.adaptation.t_share > 0.5);
}

TEST_CASE("the Student-t kernel choice is bit-identical on 1 and 2 threads") {
  const HeavyTailed h;
  const SmcResult a = run(h.prior, h.target, heavy_options(1));
  const SmcResult b = run(h.prior, h.target, heavy_options(2));
  REQUIRE(a.converged());
  REQUIRE(b.converged());
  CHECK(same_bits(a.particles().theta, b.particles().theta));
  CHECK(same_bits(a.particles().log_likelihood, b.particles().log_likelihood));
  CHECK(std::memcmp(&a.state.log_evidence, &b.state.log_evidence, sizeof(double)) == 0);
  CHECK(std::memcmp(&a.state.adaptation.t_share, &b.state.adaptation.t_share, sizeof(double)) == 0);
  REQUIRE(a.stages().size() == b.stages().size());
  for (std::size_t s = 0; s < a.stages().size(); ++s) {
    CHECK(std::memcmp(&a.stages()[s].imh_acceptance, &b.stages()[s].imh_acceptance, sizeof(double)) == 0);
  }
}

TEST_CASE("on a Gaussian posterior the mixture keeps most independent proposals Gaussian") {
  // The fitted Gaussian is the exact posterior there, so the heavier t proposal jumps less per
  // call and the jump rule gives it the smaller share.
  const kessel::smc::test::Gaussian5 g;
  SmcOptions o;
  o.particles = 4000;
  o.seed = 2024;
  o.threads = 1;
  const SmcResult r = run(g.prior, g, o);
  REQUIRE(r.converged());
  MESSAGE("t share " << r.state.adaptation.t_share << ", imh share " << r.state.adaptation.imh_share);
  CHECK(r.state.adaptation.t_share < 0.5);
}
