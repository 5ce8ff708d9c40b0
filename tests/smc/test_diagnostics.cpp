// Convergence diagnostics against chains with known properties (iid, AR(1) with a known
// integrated autocorrelation time, chains with shifted means) and the genealogy's error
// estimates against the spread of many independent replicates.
#include <doctest/doctest.h>

#include <boost/random/normal_distribution.hpp>
#include <cmath>
#include <vector>

#include "smc/diagnostics.hpp"
#include "smc/resampling.hpp"
#include "smc/rng.hpp"

using namespace kessel::smc;

namespace {

// M chains of n draws of x_t = φ x_{t−1} + √(1 − φ²) ε_t (stationary N(0, 1)), chain m shifted
// by shift[m]; column m = chain m.
Eigen::MatrixXd ar1_chains(int n, int M, double phi, std::uint64_t seed, const std::vector<double>& shift = {}) {
  Eigen::MatrixXd x(n, M);
  boost::random::normal_distribution<double> normal;
  for (int m = 0; m < M; ++m) {
    Rng rng(seed, StreamPurpose::kMove, 0, 0, static_cast<std::uint64_t>(m));
    double v = normal(rng);
    for (int t = 0; t < n; ++t) {
      if (t > 0) v = phi * v + std::sqrt(1.0 - phi * phi) * normal(rng);
      x(t, m) = v + (shift.empty() ? 0.0 : shift[static_cast<std::size_t>(m)]);
    }
  }
  return x;
}

}  // namespace

TEST_CASE("independent draws: R-hat near 1, every ESS near the draw count, MCSE = sd/sqrt(S)") {
  const Eigen::MatrixXd x = ar1_chains(1000, 4, 0.0, 7);
  CHECK(split_rhat(x) < 1.01);
  CHECK(split_rhat(x) > 0.99);
  for (double ess : {ess_bulk(x), ess_tail(x), ess_mean(x)}) {
    CHECK(ess > 0.85 * 4000);
    CHECK(ess < 1.15 * 4000);
  }
  CHECK(mcse_mean(x) == doctest::Approx(1.0 / std::sqrt(4000.0)).epsilon(0.1));
}

TEST_CASE("AR(1) chains: ESS = S (1 − φ)/(1 + φ), the integrated autocorrelation time's") {
  for (double phi : {0.5, 0.9}) {
    CAPTURE(phi);
    const Eigen::MatrixXd x = ar1_chains(5000, 4, phi, 11);
    const double expected = 20000.0 * (1.0 - phi) / (1.0 + phi);
    CHECK(ess_mean(x) == doctest::Approx(expected).epsilon(0.15));
    CHECK(ess_bulk(x) == doctest::Approx(expected).epsilon(0.15));
    CHECK(split_rhat(x) < 1.01);
  }
}

TEST_CASE("a chain shifted by one sd: R-hat near its expected value, the warning level exceeded") {
  // Split chains: means 0 (6 halves) and 1 (2 halves): B/n = 1.5/7, W = 1, so R̂ ≈ √(1 + 3/14).
  const Eigen::MatrixXd x = ar1_chains(2000, 4, 0.0, 13, {0.0, 0.0, 0.0, 1.0});
  CHECK(split_rhat(x) == doctest::Approx(std::sqrt(1.0 + 3.0 / 14.0)).epsilon(0.03));
  // A trend inside one run: its halves disagree, which the split catches with one chain.
  Eigen::MatrixXd trend = ar1_chains(2000, 1, 0.0, 17);
  trend.bottomRows(1000).array() += 1.0;
  CHECK(split_rhat(trend) > 1.1);
}

TEST_CASE("scale changes between chains show in the folded R-hat") {
  Eigen::MatrixXd x = ar1_chains(2000, 4, 0.0, 19);
  x.col(3) *= 3.0;  // same median, wider
  CHECK(split_rhat(x) > 1.05);
}

TEST_CASE("diagnostics of degenerate input are NaN, not a crash") {
  CHECK(std::isnan(split_rhat(Eigen::MatrixXd::Constant(100, 2, 1.0))));
  CHECK(std::isnan(ess_bulk(Eigen::MatrixXd::Zero(3, 2))));
  Eigen::MatrixXd bad = ar1_chains(100, 2, 0.0, 1);
  bad(5, 1) = NAN;
  CHECK(std::isnan(mcse_mean(bad)));
}

// Importance sampling N(0, 1) prior × L(θ) = exp(−θ²/2) (Z = 1/√2), then one multinomial
// resampling: V̂ (R = 1) has the relative variance of Ẑ as its mean (Lee & Whiteley's estimator is
// unbiased), and the posterior mean's Chan–Lai variance that of the resampled mean.
TEST_CASE("genealogy: log Z and posterior-mean variances match the spread of 4000 replicates") {
  const int N = 50, replicates = 4000;
  const double Z = 1.0 / std::sqrt(2.0);
  boost::random::normal_distribution<double> normal;
  double sum_V = 0.0, sum_rel = 0.0, sum_rel2 = 0.0, sum_vmean = 0.0, sum_m = 0.0, sum_m2 = 0.0;
  for (int r = 0; r < replicates; ++r) {
    Rng rng(99, StreamPurpose::kInit, 0, 0, static_cast<std::uint64_t>(r));
    Eigen::VectorXd theta(N), G(N);
    for (int i = 0; i < N; ++i) theta[i] = normal(rng), G[i] = std::exp(-0.5 * theta[i] * theta[i]);
    const double z_hat = G.mean();
    std::vector<int> counts, ancestors;
    resample_offspring(ResamplingScheme::kMultinomial, G / G.sum(), N, rng, counts);
    offspring_to_ancestors(counts, ancestors);
    Eigen::VectorXd W = Eigen::VectorXd::Constant(N, 1.0 / N), phi(N);
    for (int i = 0; i < N; ++i) phi[i] = theta[ancestors[static_cast<std::size_t>(i)]];
    const double V = std::expm1(genealogy_log_evidence_variance(ancestors, W, 1));  // log(1 + V̂) → V̂
    sum_V += V;
    sum_rel += z_hat / Z, sum_rel2 += (z_hat / Z) * (z_hat / Z);
    sum_vmean += genealogy_mean_variance(ancestors, W, phi);
    sum_m += phi.mean(), sum_m2 += phi.mean() * phi.mean();
  }
  const double rel_var = sum_rel2 / replicates - std::pow(sum_rel / replicates, 2);
  const double mean_var = sum_m2 / replicates - std::pow(sum_m / replicates, 2);
  CHECK(sum_V / replicates == doctest::Approx(rel_var).epsilon(0.15));   // V̂ clamped at 0: slightly high
  CHECK(sum_vmean / replicates == doctest::Approx(mean_var).epsilon(0.15));
}

TEST_CASE("genealogy: eves counted over positive weights, one eve left is degenerate") {
  const std::vector<int> eve = {0, 0, 3, 3, 3, 5};
  Eigen::VectorXd W = Eigen::VectorXd::Constant(6, 1.0 / 6.0);
  CHECK(genealogy_eves(eve, W) == 3);
  W << 0.5, 0.5, 0, 0, 0, 0;
  CHECK(genealogy_eves(eve, W) == 1);
  CHECK(genealogy_mean_variance(eve, W, Eigen::VectorXd::LinSpaced(6, 0, 5)) == 0.0);
}

TEST_CASE("runs whose log Z disagree: flagged beyond 3 standard errors, rarely by chance") {
  Eigen::Vector4d z(-10.0, -10.02, -9.99, -9.0), sd = Eigen::Vector4d::Constant(0.05);
  auto flagged = log_evidence_outliers(z, sd, true);
  REQUIRE(flagged.size() == 1);
  CHECK(flagged[0].run == 3);
  CHECK(flagged[0].others == doctest::Approx(-10.0033).epsilon(1e-4));
  CHECK(flagged[0].distance == doctest::Approx(1.003333 / std::sqrt(0.0025 + 0.0075 / 9.0)).epsilon(1e-4));
  z(3) = -10.05;  // within 3 standard errors
  CHECK(log_evidence_outliers(z, sd, true).empty());
  // From the spread alone: 8 runs, one 12 sd away.
  Eigen::VectorXd many(8);
  many << 0.1, -0.2, 0.05, 0.0, -0.1, 0.15, -0.05, 1.2;
  flagged = log_evidence_outliers(many, Eigen::VectorXd::Constant(8, NAN), false);
  REQUIRE(flagged.size() == 1);
  CHECK(flagged[0].run == 7);
  // Normal log Ẑ of 4 agreeing runs: each run flagged with probability 0.27 %, per set ≈ 1.1 %.
  boost::random::normal_distribution<double> normal;
  int sets_flagged = 0;
  for (int r = 0; r < 4000; ++r) {
    Rng rng(3, StreamPurpose::kInit, 0, 0, static_cast<std::uint64_t>(r));
    Eigen::Vector4d draw;
    for (int k = 0; k < 4; ++k) draw(k) = normal(rng);
    sets_flagged += !log_evidence_outliers(draw, Eigen::Vector4d::Constant(NAN), false).empty();
  }
  CHECK(sets_flagged < 0.025 * 4000);
  CHECK(sets_flagged > 0.002 * 4000);
  CHECK(log_evidence_outliers(Eigen::Vector2d(0.0, 5.0), Eigen::Vector2d::Constant(NAN), false).empty());  // K = 2: no spread
}

// Waste-free chains as blocks: M stationary AR(1) chains of P states (unit variance), laid out as
// a waste-free cloud (chain j = entries jP … jP + P − 1, equal weights). The variance of the
// overall mean is (1/(M P²)) Σ_{s,t} φ^|s−t|; the estimate's mean over 2000 replicates must match
// it (and the replicates' own spread) within 10 %. Its expectation is (M − 1)/M of the truth.
TEST_CASE("waste-free chains: chain_mean_variance matches the variance of AR(1) chains' mean") {
  const int M = 100, P = 10, replicates = 2000;
  for (double phi : {0.0, 0.6, 0.95}) {
    CAPTURE(phi);
    double truth = 0.0;
    for (int s = 0; s < P; ++s)
      for (int t = 0; t < P; ++t) truth += std::pow(phi, std::abs(s - t));
    truth /= static_cast<double>(M) * P * P;
    const Eigen::VectorXd W = Eigen::VectorXd::Constant(M * P, 1.0 / (M * P));
    double sum_est = 0.0, sum_m = 0.0, sum_m2 = 0.0;
    for (int r = 0; r < replicates; ++r) {
      const Eigen::MatrixXd x = ar1_chains(P, M, phi, 1000 + static_cast<std::uint64_t>(r));
      const Eigen::Map<const Eigen::VectorXd> cloud(x.data(), M * P);  // column m = chain m
      sum_est += chain_mean_variance(W, cloud, P);
      sum_m += cloud.mean(), sum_m2 += cloud.mean() * cloud.mean();
    }
    const double spread = sum_m2 / replicates - std::pow(sum_m / replicates, 2);
    CHECK(sum_est / replicates == doctest::Approx(truth * (M - 1.0) / M).epsilon(0.10));
    CHECK(spread == doctest::Approx(truth).epsilon(0.10));
    // Independent states counted as chains of one: the iid variance, too small for φ > 0.
    const Eigen::MatrixXd x = ar1_chains(P, M, phi, 7);
    const Eigen::Map<const Eigen::VectorXd> cloud(x.data(), M * P);
    if (phi > 0.5) CHECK(chain_mean_variance(W, cloud, 1) < 0.5 * truth);
  }
  CHECK(std::isnan(chain_mean_variance(Eigen::VectorXd::Constant(4, 0.25), Eigen::VectorXd::Zero(4), 0)));
}
