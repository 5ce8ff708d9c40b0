#include <doctest/doctest.h>

#include <cmath>
#include <limits>

#include "smc/weights.hpp"

using namespace kessel::smc;

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
}

TEST_CASE("log_sum_exp is exact on known values and never overflows") {
  Eigen::VectorXd x(3);
  x << std::log(1.0), std::log(2.0), std::log(3.0);
  CHECK(log_sum_exp(x) == doctest::Approx(std::log(6.0)).epsilon(1e-15));
  x << 1000.0, 1000.0, -kInf;
  CHECK(log_sum_exp(x) == doctest::Approx(1000.0 + std::log(2.0)).epsilon(1e-15));
  x << -1000.0, -kInf, -1001.0;
  CHECK(log_sum_exp(x) == doctest::Approx(-1000.0 + std::log1p(std::exp(-1.0))).epsilon(1e-15));
  x.setConstant(-kInf);
  CHECK(log_sum_exp(x) == -kInf);
  CHECK(log_sum_exp(Eigen::VectorXd()) == -kInf);
}

TEST_CASE("normalized weights sum to one and match exp(log w - lse)") {
  Eigen::VectorXd log_w(5), W(5);
  log_w << 0.3, -2.0, -kInf, 1.5, 700.0;
  const double lse = normalize_log_weights(log_w, W);
  CHECK(lse == doctest::Approx(log_sum_exp(log_w)).epsilon(1e-15));
  CHECK(W.sum() == doctest::Approx(1.0).epsilon(1e-15));
  CHECK(W[2] == 0.0);
  for (int i = 0; i < 5; ++i) {
    if (i != 2) CHECK(W[i] == doctest::Approx(std::exp(log_w[i] - lse)).epsilon(1e-14));
  }
  log_w.setConstant(-3.0);  // the state after resampling
  CHECK(normalize_log_weights(log_w, W) == doctest::Approx(-3.0 + std::log(5.0)).epsilon(1e-15));
  CHECK((W.array() == 0.2).all());
  log_w.setConstant(-kInf);
  CHECK(normalize_log_weights(log_w, W) == -kInf);
  CHECK((W.array() == 0.0).all());
}

TEST_CASE("ESS is N for equal weights, 1 for one non-zero weight, and (Σw)²/Σw² otherwise") {
  Eigen::VectorXd W = Eigen::VectorXd::Constant(8, 1.0 / 8);
  CHECK(effective_sample_size(W) == doctest::Approx(8.0));
  W.setZero();
  W[3] = 1.0;
  CHECK(effective_sample_size(W) == doctest::Approx(1.0));
  Eigen::VectorXd log_w(4);
  log_w << std::log(1.0), std::log(2.0), std::log(3.0), -kInf;
  CHECK(effective_sample_size_log(log_w) == doctest::Approx(36.0 / 14.0).epsilon(1e-14));
  CHECK(effective_sample_size(Eigen::VectorXd::Zero(3)) == 0.0);
}
