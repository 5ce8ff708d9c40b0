#include <doctest/doctest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "smc/prior.hpp"

using namespace kessel::smc;

TEST_CASE("uniform box: support, density, samples") {
  Eigen::VectorXd lo(3), hi(3);
  lo << -1.0, 0.0, 10.0;
  hi << 1.0, 0.5, 14.0;
  const UniformBoxPrior prior(lo, hi);
  CHECK(prior.dimension() == 3);
  const double inside[] = {0.0, 0.25, 12.0};
  const double edge[] = {-1.0, 0.5, 14.0};  // closed box
  const double outside[] = {0.0, 0.51, 12.0};
  const double nan[] = {0.0, std::numeric_limits<double>::quiet_NaN(), 12.0};
  CHECK(prior.in_support(inside));
  CHECK(prior.in_support(edge));
  CHECK_FALSE(prior.in_support(outside));
  CHECK_FALSE(prior.in_support(nan));
  CHECK(prior.log_density(inside) == doctest::Approx(-std::log(2.0 * 0.5 * 4.0)));

  constexpr int n = 20000;
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(3);
  Rng rng(123);
  double x[3];
  for (int i = 0; i < n; ++i) {
    prior.sample(rng, x);
    REQUIRE(prior.in_support(x));
    for (int k = 0; k < 3; ++k) sum[k] += x[k];
  }
  for (int k = 0; k < 3; ++k) {
    const double width = hi[k] - lo[k];
    // mean of U[lo, hi] within 5 standard errors (sd = width/√12)
    CHECK(std::fabs(sum[k] / n - 0.5 * (lo[k] + hi[k])) < 5.0 * width / std::sqrt(12.0 * n));
  }
}

TEST_CASE("uniform box bounds are validated with the offending entry") {
  std::string why;
  Eigen::VectorXd lo(2), hi(2);
  lo << 0.0, 1.0;
  hi << 1.0, 1.0;
  CHECK_FALSE(UniformBoxPrior::valid_bounds(lo, hi, &why));
  CHECK(why.find("bounds[1]") != std::string::npos);
  CHECK_FALSE(UniformBoxPrior::valid_bounds(lo, Eigen::VectorXd(3), &why));
  CHECK(why.find("same, non-zero size") != std::string::npos);
  hi << 1.0, INFINITY;
  CHECK_FALSE(UniformBoxPrior::valid_bounds(lo, hi, &why));
  hi << 1.0, 2.0;
  CHECK(UniformBoxPrior::valid_bounds(lo, hi, nullptr));
}

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

double Phi(double z) { return 0.5 * std::erfc(-z / std::sqrt(2.0)); }
double Phi_upper(double z) { return 0.5 * std::erfc(z / std::sqrt(2.0)); }  // 1 - Φ(z)
double phi(double z) {
  return std::isfinite(z) ? std::exp(-0.5 * z * z) / std::sqrt(2.0 * std::numbers::pi) : 0.0;
}

// The marginal's distribution from textbook formulas (Johnson, Kotz & Balakrishnan, ch. 13),
// evaluated in the upper tail through 1 - Φ when the support lies above the mean.
struct Analytic {
  double mean, var;
  Marginal m;
  double a = -kInf, b = kInf, Z = 1.0;

  explicit Analytic(const Marginal& marginal) : m(marginal) {
    if (m.type == Marginal::Type::kUniform) {
      mean = 0.5 * (m.lower + m.upper);
      var = (m.upper - m.lower) * (m.upper - m.lower) / 12.0;
      return;
    }
    if (m.type == Marginal::Type::kTruncatedNormal) {
      a = (m.lower - m.mean) / m.sd;
      b = (m.upper - m.mean) / m.sd;
      Z = a > 0.0 ? Phi_upper(a) - Phi_upper(b) : Phi(b) - Phi(a);
    }
    const double r = (phi(a) - phi(b)) / Z;
    const double s =
        ((std::isfinite(a) ? a * phi(a) : 0.0) - (std::isfinite(b) ? b * phi(b) : 0.0)) / Z;
    mean = m.mean + m.sd * r;
    var = m.sd * m.sd * (1.0 + s - r * r);
  }

  double cdf(double x) const {
    if (m.type == Marginal::Type::kUniform) return (x - m.lower) / (m.upper - m.lower);
    const double z = (x - m.mean) / m.sd;
    return a > 0.0 ? (Phi_upper(a) - Phi_upper(z)) / Z : (Phi(z) - Phi(a)) / Z;
  }
};

std::uint64_t bits(double x) { return std::bit_cast<std::uint64_t>(x); }

}  // namespace

TEST_CASE("independent prior: all-uniform is bit-identical to UniformBoxPrior") {
  Eigen::VectorXd lo(7), hi(7);
  lo << -1e-3, 0.1, 1e5, -7.3, 1.0 / 3.0, -1e-12, 2.0;
  hi << std::numbers::pi * 1e-3, 0.1 + 1e-9, 1e5 + 3.7, 11.9, 0.9, 7e-12, 2.0 + 1.0 / 7.0;
  for (int d = 1; d <= 7; ++d) {  // every remainder of Eigen's packet reduction
    CAPTURE(d);
    const UniformBoxPrior box(lo.head(d), hi.head(d));
    std::vector<Marginal> marginals;
    for (int k = 0; k < d; ++k) marginals.push_back(Marginal::uniform(lo[k], hi[k]));
    const IndependentPrior prior(marginals);
    REQUIRE(prior.dimension() == d);
    const std::vector<double> edge(lo.data(), lo.data() + d);
    CHECK(bits(prior.log_density(edge.data())) == bits(box.log_density(edge.data())));

    Rng rng_box(20240611 + static_cast<std::uint64_t>(d)),
        rng(20240611 + static_cast<std::uint64_t>(d));
    std::vector<double> x_box(d), x(d);
    for (int i = 0; i < 1000; ++i) {
      box.sample(rng_box, x_box.data());
      prior.sample(rng, x.data());
      for (int k = 0; k < d; ++k) REQUIRE(bits(x[k]) == bits(x_box[k]));
      REQUIRE(prior.in_support(x.data()) == box.in_support(x_box.data()));
      REQUIRE(bits(prior.log_density(x.data())) == bits(box.log_density(x_box.data())));
    }
    CHECK(rng() == rng_box());  // the same number of engine draws
    std::vector<double> out(hi.data(), hi.data() + d);
    out[d - 1] = std::nextafter(hi[d - 1], kInf);
    CHECK(prior.in_support(out.data()) == box.in_support(out.data()));
  }
}

TEST_CASE("independent prior: each marginal's density integrates to 1") {
  const Marginal cases[] = {
      Marginal::normal(2.0, 3.0),
      Marginal::truncated_normal(10.0, 0.1, 9.5, 10.2),    // two finite bounds
      Marginal::truncated_normal(1.0, 2.0, 0.0, kInf),     // [0, +∞), straddles the mean
      Marginal::truncated_normal(-3.0, 0.5, -kInf, -2.5),  // (-∞, b]
      Marginal::truncated_normal(0.0, 1.0, 5.0, kInf),     // upper tail, infinite side
      Marginal::truncated_normal(0.0, 1.0, 6.0, 7.0),      // far upper tail, Z ≈ 1e-9
      Marginal::truncated_normal(0.0, 1.0, -7.0, -6.0),    // far lower tail
      Marginal::uniform(-0.25, 1e-3),
  };
  for (const Marginal& m : cases) {
    const IndependentPrior prior({m});
    const double lo = std::max(m.support_lower(), m.mean - 12.0 * m.sd);
    const double hi = std::min(m.support_upper(), m.mean + 12.0 * m.sd);
    CAPTURE(lo);
    CAPTURE(hi);
    // Composite Simpson on 20000 intervals (closed support: both ends are in it).
    constexpr int n = 20000;
    const double h = (hi - lo) / n;
    double sum = 0.0;
    for (int i = 0; i <= n; ++i) {
      const double x = i == n ? hi : lo + i * h;
      REQUIRE(prior.in_support(&x));
      const double w = (i == 0 || i == n) ? 1.0 : (i % 2 == 1 ? 4.0 : 2.0);
      sum += w * std::exp(prior.log_density(&x));
    }
    CHECK(std::fabs(sum * h / 3.0 - 1.0) < 1e-6);
  }
}

TEST_CASE("independent prior: draws match the analytic moments and CDF") {
  // The helper's formulas against mpmath (40 digits) for N(0, 1) on [8, 9] and [-0.5, 2].
  const Analytic tail(Marginal::truncated_normal(0.0, 1.0, 8.0, 9.0));
  CHECK(tail.Z == doctest::Approx(6.219831985865830e-16).epsilon(1e-12));
  CHECK(tail.mean == doctest::Approx(8.121188992979797).epsilon(1e-12));
  CHECK(tail.var == doctest::Approx(0.01414854278274811).epsilon(1e-9));
  const Analytic mid(Marginal::truncated_normal(0.0, 1.0, -0.5, 2.0));
  CHECK(mid.mean == doctest::Approx(0.4457437782725148).epsilon(1e-12));
  CHECK(mid.var == doctest::Approx(0.3765938361368359).epsilon(1e-12));

  const std::vector<Marginal> marginals = {
      Marginal::normal(1.5, 0.7),
      Marginal::truncated_normal(1.0, 2.0, 0.0, 5.0),
      Marginal::truncated_normal(2.0, 3.0, 0.0, kInf),
      Marginal::truncated_normal(0.0, 1.0, 8.0, 9.0),      // far upper tail
      Marginal::truncated_normal(-1.0, 0.5, -kInf, -4.5),  // far lower tail, b = -7
      Marginal::uniform(-2.0, 3.0),
      Marginal::truncated_normal(0.0, 1.0, -1e-3, 1e-3),  // narrow, centred
  };
  const IndependentPrior prior(marginals);
  const int d = prior.dimension();
  constexpr int n = 20000;
  constexpr int bins = 20;
  std::vector<std::vector<double>> draws(d, std::vector<double>(n));
  std::vector<double> theta(d);
  for (int i = 0; i < n; ++i) {
    Rng rng(99, StreamPurpose::kInit, 0, 0, static_cast<std::uint64_t>(i));
    prior.sample(rng, theta.data());
    REQUIRE(prior.in_support(theta.data()));
    for (int k = 0; k < d; ++k) draws[k][i] = theta[k];
  }
  for (int k = 0; k < d; ++k) {
    CAPTURE(k);
    const Analytic exact(marginals[k]);
    double sum = 0.0;
    for (double x : draws[k]) {
      REQUIRE(x >= marginals[k].support_lower());
      REQUIRE(x <= marginals[k].support_upper());
      sum += x;
    }
    const double mean = sum / n;
    double m2 = 0.0, m4 = 0.0;
    for (double x : draws[k]) {
      const double e = x - mean;
      m2 += e * e;
      m4 += e * e * e * e;
    }
    const double var = m2 / (n - 1);
    m4 /= n;
    CHECK(std::fabs(mean - exact.mean) < 5.0 * std::sqrt(exact.var / n));
    CHECK(std::fabs(var - exact.var) < 5.0 * std::sqrt((m4 - var * var) / n));

    // χ² over 20 equal-probability bins of the analytic CDF (probability integral transform).
    std::vector<int> count(bins, 0);
    for (double x : draws[k]) {
      const int bin = std::clamp(static_cast<int>(bins * exact.cdf(x)), 0, bins - 1);
      ++count[bin];
    }
    const double expected = static_cast<double>(n) / bins;
    double chi2 = 0.0;
    for (int c : count) chi2 += (c - expected) * (c - expected) / expected;
    CAPTURE(chi2);
    CHECK(chi2 < 43.82);  // 0.999 quantile of χ²(19)
  }

  // One engine draw per component: the stream after a draw is d steps on.
  Rng a(5), b(5);
  prior.sample(a, theta.data());
  for (int k = 0; k < d; ++k) b();
  CHECK(a() == b());
  // Reproducible from the stream alone.
  std::vector<double> again(d);
  Rng c(5), e(5);
  prior.sample(c, theta.data());
  prior.sample(e, again.data());
  for (int k = 0; k < d; ++k) CHECK(bits(theta[k]) == bits(again[k]));
}

TEST_CASE("independent prior: a zero uniform still gives a finite draw in the support") {
  // splitmix64(x) = 0 for x = -γ, so this stream's first uniform_01 variate is exactly 0.
  const std::uint64_t zero_key = 0ULL - 0x9e3779b97f4a7c15ULL;
  REQUIRE(Rng(zero_key)() == 0);
  const Marginal cases[] = {
      Marginal::normal(0.0, 1.0),
      Marginal::truncated_normal(0.0, 1.0, -kInf, -7.0),
      Marginal::truncated_normal(0.0, 1.0, 8.0, 9.0),
      Marginal::truncated_normal(0.0, 1.0, 37.0, kInf),
  };
  for (const Marginal& m : cases) {
    const IndependentPrior prior({m});
    Rng rng(zero_key);
    double x;
    prior.sample(rng, &x);
    CAPTURE(x);
    CHECK(std::isfinite(x));
    CHECK(prior.in_support(&x));
  }
  // u = 0 stands for [0, 2⁻⁶⁴) and takes its midpoint: Φ⁻¹(2⁻⁶⁵) (mpmath).
  const IndependentPrior normal({Marginal::normal(0.0, 1.0)});
  Rng rng(zero_key);
  double x;
  normal.sample(rng, &x);
  CHECK(x == doctest::Approx(-9.155293772686073).epsilon(1e-12));
}

TEST_CASE("marginal validation names the broken rule") {
  std::string why;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  CHECK_FALSE(Marginal::normal(0.0, 0.0).valid(&why));
  CHECK(why.find("sd must be finite and > 0") != std::string::npos);
  CHECK_FALSE(Marginal::truncated_normal(0.0, -1.0, 0.0, 1.0).valid(&why));
  CHECK(why.find("sd must be finite and > 0") != std::string::npos);
  CHECK_FALSE(Marginal::normal(nan, 1.0).valid(&why));
  CHECK(why.find("mean must be finite") != std::string::npos);
  CHECK_FALSE(Marginal::normal(0.0, nan).valid(&why));
  CHECK(why.find("sd must be finite") != std::string::npos);
  CHECK_FALSE(Marginal::uniform(1.0, 1.0).valid(&why));
  CHECK(why.find("lower < upper") != std::string::npos);
  CHECK_FALSE(Marginal::truncated_normal(0.0, 1.0, 2.0, 1.0).valid(&why));
  CHECK(why.find("lower < upper") != std::string::npos);
  CHECK_FALSE(Marginal::uniform(nan, 1.0).valid(&why));
  CHECK(why.find("NaN") != std::string::npos);
  CHECK_FALSE(Marginal::truncated_normal(0.0, 1.0, 0.0, nan).valid(&why));
  CHECK(why.find("NaN") != std::string::npos);
  CHECK_FALSE(Marginal::uniform(0.0, kInf).valid(&why));
  CHECK(why.find("uniform's bounds must be finite") != std::string::npos);
  CHECK_FALSE(Marginal{}.valid(&why));  // the default is a uniform without bounds
  CHECK_FALSE(Marginal::truncated_normal(0.0, 1.0, -kInf, kInf).valid(&why));
  CHECK(why.find("at least one finite bound") != std::string::npos);
  CHECK_FALSE(Marginal::truncated_normal(0.0, 1.0, 40.0, 41.0).valid(&why));  // Z ≈ 4e-350
  CHECK(why.find("mass") != std::string::npos);
  CHECK(why.find("truncated_normal(mean = 0, sd = 1, [40, 41])") != std::string::npos);
  CHECK_FALSE(Marginal::truncated_normal(0.0, 1.0, -41.0, -40.0).valid(nullptr));
  CHECK_FALSE(Marginal::truncated_normal(0.0, 1e-300, 1.0, kInf).valid(&why));  // a = 1e300
  CHECK(why.find("mass") != std::string::npos);

  CHECK(Marginal::truncated_normal(0.0, 1.0, 0.0, kInf).valid(nullptr));
  CHECK(Marginal::truncated_normal(0.0, 1.0, 30.0, 31.0).valid(nullptr));  // Z ≈ 5e-198
  CHECK(Marginal::uniform(-1.0, 1.0).valid(nullptr));
  CHECK(Marginal::normal(0.0, 1e-3).valid(nullptr));
  CHECK(Marginal::normal(1.0, 2.0).support_lower() == -kInf);
  CHECK(Marginal::normal(1.0, 2.0).support_upper() == kInf);
  CHECK(Marginal::truncated_normal(1.0, 2.0, 0.0, kInf).support_lower() == 0.0);

  CHECK_FALSE(IndependentPrior::valid_marginals({}, &why));
  CHECK(why.find("at least one marginal") != std::string::npos);
  CHECK_FALSE(IndependentPrior::valid_marginals(
      {Marginal::uniform(0.0, 1.0), Marginal::normal(0.0, -2.0)}, &why));
  CHECK(why.find("marginals[1]") != std::string::npos);
  CHECK(why.find("sd must be") != std::string::npos);
  CHECK(IndependentPrior::valid_marginals({Marginal::normal(0.0, 2.0)}, nullptr));
}

TEST_CASE("independent prior: support and mixed log-density") {
  const IndependentPrior prior({Marginal::uniform(-1.0, 3.0), Marginal::normal(0.5, 2.0),
                                Marginal::truncated_normal(1.0, 2.0, 0.0, 5.0)});
  CHECK(prior.dimension() == 3);
  REQUIRE(prior.marginals().size() == 3);
  CHECK(prior.marginals()[2].type == Marginal::Type::kTruncatedNormal);

  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inside[] = {0.2, -1.3, 4.1};
  const double edges[] = {-1.0, 1e300, 0.0};  // closed bounds; any finite value for the normal
  CHECK(prior.in_support(inside));
  CHECK(prior.in_support(edges));
  for (int k = 0; k < 3; ++k) {
    double x[] = {0.2, -1.3, 4.1};
    x[k] = nan;
    CHECK_FALSE(prior.in_support(x));
  }
  const double normal_inf[] = {0.2, kInf, 4.1};
  const double normal_minus_inf[] = {0.2, -kInf, 4.1};
  const double past_upper[] = {0.2, -1.3, std::nextafter(5.0, kInf)};
  const double past_lower[] = {std::nextafter(-1.0, -kInf), -1.3, 4.1};
  CHECK_FALSE(prior.in_support(normal_inf));
  CHECK_FALSE(prior.in_support(normal_minus_inf));
  CHECK_FALSE(prior.in_support(past_upper));
  CHECK_FALSE(prior.in_support(past_lower));

  // log Z of N(1, 2²) on [0, 5] = log(Φ(2) - Φ(-0.5)), from mpmath.
  const double log_Z = -0.4024013123385751206;
  const double half_log_2pi = 0.5 * std::log(2.0 * std::numbers::pi);
  const double z1 = (-1.3 - 0.5) / 2.0, z2 = (4.1 - 1.0) / 2.0;
  const double expected = -std::log(4.0) + (-std::log(2.0) - half_log_2pi - 0.5 * z1 * z1) +
                          (-std::log(2.0) - half_log_2pi - 0.5 * z2 * z2 - log_Z);
  CHECK(prior.log_density(inside) == doctest::Approx(expected).epsilon(1e-14));

  // Only normals: no uniform constant, and the far-tail normalization is large but exact.
  const IndependentPrior tail({Marginal::truncated_normal(0.0, 1.0, 8.0, 9.0)});
  const double x8 = 8.5;
  const double expected_tail =
      -half_log_2pi - 0.5 * x8 * x8 - std::log(6.219831985865830282868e-16);
  CHECK(tail.log_density(&x8) == doctest::Approx(expected_tail).epsilon(1e-13));
  // A narrow support far in the tail, where the two tail areas agree to 8 digits: -log Z for
  // [8, b], b the double nearest 8 + 1e-9, from mpmath.
  const double b = 8.0 + 1e-9;
  const IndependentPrior narrow({Marginal::truncated_normal(0.0, 1.0, 8.0, b)});
  const double expected_narrow = -half_log_2pi - 0.5 * b * b + 53.64220429141071665;
  CHECK(narrow.log_density(&b) == doctest::Approx(expected_narrow).epsilon(1e-14));
}
