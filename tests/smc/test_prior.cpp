#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <string>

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
