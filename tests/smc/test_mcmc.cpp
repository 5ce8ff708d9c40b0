// The rejuvenation kernel on its own (smc/mcmc.hpp): started from exact draws of its target, k
// moves must leave them distributed as the target. Checked with two-sample Kolmogorov–Smirnov
// tests against fresh exact draws, on the coordinates and on two diagonal projections.

#include <doctest/doctest.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <boost/random/mersenne_twister.hpp>
#include <boost/random/normal_distribution.hpp>
#include <cmath>
#include <vector>

#include "smc/mcmc.hpp"

using namespace kessel::smc;

namespace {

// Two-sample Kolmogorov–Smirnov statistic sup_x |F_a(x) − F_b(x)| (ties have probability 0).
double ks_statistic(std::vector<double> a, std::vector<double> b) {
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  const double na = static_cast<double>(a.size()), nb = static_cast<double>(b.size());
  std::size_t i = 0, j = 0;
  double d = 0.0;
  while (i < a.size() && j < b.size()) {
    if (a[i] <= b[j]) ++i; else ++j;
    d = std::max(d, std::fabs(static_cast<double>(i) / na - static_cast<double>(j) / nb));
  }
  return d;
}

// Largest KS statistic over θ₀, θ₁, θ₀ + θ₁ and θ₀ − θ₁ of two 2 × n samples.
double max_ks(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  const Eigen::Vector2d dirs[4] = {{1, 0}, {0, 1}, {1, 1}, {1, -1}};
  double worst = 0.0;
  for (const Eigen::Vector2d& u : dirs) {
    const Eigen::VectorXd pa = a.transpose() * u, pb = b.transpose() * u;
    worst = std::max(worst, ks_statistic({pa.data(), pa.data() + pa.size()},
                                         {pb.data(), pb.data() + pb.size()}));
  }
  return worst;
}

// A Gaussian log-likelihood log N(y; θ, diag(s²)) in 2-D, with an optional surrogate.
struct GaussianLoglik final : LogLikelihood {
  Eigen::Vector2d y, s;
  const LogLikelihood* approx = nullptr;
  GaussianLoglik(Eigen::Vector2d y_, Eigen::Vector2d s_) : y(y_), s(s_) {}
  double evaluate(const double* theta, int, Workspace*) const override {
    const double a = (theta[0] - y[0]) / s[0], b = (theta[1] - y[1]) / s[1];
    return -std::log(2.0 * M_PI * s[0] * s[1]) - 0.5 * (a * a + b * b);
  }
  const LogLikelihood* surrogate() const override { return approx; }
};

// n exact draws of N(mean, diag(var)).
Eigen::MatrixXd exact_draws(const Eigen::Vector2d& mean, const Eigen::Vector2d& var, int n,
                            unsigned seed) {
  boost::random::mt19937 gen(seed);
  boost::random::normal_distribution<double> normal;
  Eigen::MatrixXd x(2, n);
  for (int i = 0; i < n; ++i)
    for (int a = 0; a < 2; ++a) x(a, i) = mean[a] + std::sqrt(var[a]) * normal(gen);
  return x;
}

// Prior N(0, 2² I), ℓ = log N(y; θ, s²), ℓ̃ = log N(ỹ; θ, s̃²) with ỹ one s off and s̃ 40 % narrow.
// Delayed acceptance at (ζ, β) targets p·L̃^(ζ(1−β))·L^(ζβ) (mcmc.hpp): a Gaussian whose precision
// and mean add up per coordinate.
struct DelayedAcceptanceCase {
  IndependentPrior prior{std::vector<Marginal>(2, Marginal::normal(0.0, 2.0))};
  GaussianLoglik full{Eigen::Vector2d(0.8, -0.5), Eigen::Vector2d(0.5, 0.7)};
  GaussianLoglik approx{Eigen::Vector2d(1.3, 0.2), Eigen::Vector2d(0.3, 0.42)};
  DelayedAcceptanceCase() { full.approx = &approx; }

  void target(double zeta, double beta, Eigen::Vector2d* mean, Eigen::Vector2d* var) const {
    for (int a = 0; a < 2; ++a) {
      const double pf = zeta * beta / (full.s[a] * full.s[a]);
      const double pa = zeta * (1.0 - beta) / (approx.s[a] * approx.s[a]);
      const double precision = 0.25 + pf + pa;
      (*var)[a] = 1.0 / precision;
      (*mean)[a] = (pf * full.y[a] + pa * approx.y[a]) / precision;
    }
  }
};

// Starts from n exact draws of the target, makes k moves with geometry (m, S) deliberately off
// the target's (mean + 0.7 sd, covariance × 2.5), returns the moved particles.
Eigen::MatrixXd moved_draws(const DelayedAcceptanceCase& c, double zeta, double beta, int n, int k) {
  Eigen::Vector2d mean, var;
  c.target(zeta, beta, &mean, &var);
  ParticleCloud cloud;
  cloud.resize(2, n);
  cloud.theta = exact_draws(mean, var, n, 11);
  cloud.log_weight.setZero();
  for (int i = 0; i < n; ++i) {
    const double* x = cloud.theta.col(i).data();
    cloud.log_prior[i] = c.prior.log_density(x);
    cloud.log_likelihood[i] = c.full.evaluate(x, 2, 0);
    cloud.surrogate_log_likelihood[i] = c.approx.evaluate(x, 2, 0);
  }
  CloudMoments q;
  q.mean = mean + 0.7 * var.cwiseSqrt();
  q.covariance = (2.5 * var).asDiagonal();
  q.chol = q.covariance.llt().matrixL();
  WorkspacePool workspaces(1);
  Rejuvenator kernel(c.prior, c.full, n, 1, workspaces);
  kernel.begin_stage(cloud, q, 1.0);
  BatchTally tally, surrogate_tally;
  long screened = 0, accepted = 0;
  for (int m = 0; m < k; ++m) {
    const MoveStats s = kernel.move(cloud, zeta, 0.5, 1.0, 77, 1, m, tally, surrogate_tally, beta);
    screened += s.screened;
    accepted += s.accepted();
  }
  CHECK(screened > n / 10);  // the wrong ℓ̃ screens out a good share: stage 2 is exercised
  CHECK(accepted > n / 2);
  return cloud.theta;
}

}  // namespace

TEST_CASE("delayed acceptance with a wrong surrogate leaves π_ζ,β invariant (KS against exact draws)") {
  const DelayedAcceptanceCase c;
  constexpr int kN = 4000;
  // KS critical value at level 10⁻³ for two samples of n: 1.95 √(2/n) = 0.044; 8 statistics.
  const double critical = 1.95 * std::sqrt(2.0 / kN);
  struct Point { double zeta, beta; };
  for (const Point p : {Point{0.5, 1.0}, Point{1.0, 0.5}, Point{0.6, 0.3}}) {
    CAPTURE(p.zeta);
    CAPTURE(p.beta);
    Eigen::Vector2d mean, var;
    c.target(p.zeta, p.beta, &mean, &var);
    const Eigen::MatrixXd moved = moved_draws(c, p.zeta, p.beta, kN, 5);
    const Eigen::MatrixXd fresh = exact_draws(mean, var, kN, 12345);
    const double d = max_ks(moved, fresh);
    CAPTURE(d);
    CHECK(d < critical);
  }
}
