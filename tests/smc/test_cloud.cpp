#include <doctest/doctest.h>

#include <cmath>
#include <limits>

#include "smc/cloud.hpp"
#include "smc/rng.hpp"

using namespace kessel::smc;

TEST_CASE("weighted cloud moments equal the direct formulas") {
  constexpr int d = 3, n = 501;  // odd N: unaligned columns in the transposed copy
  Eigen::MatrixXd theta(d, n);
  Eigen::VectorXd W(n);
  Rng rng(8);
  for (int i = 0; i < n; ++i) {
    for (int a = 0; a < d; ++a) theta(a, i) = uniform01(rng) * (a + 1) + a;
    W[i] = uniform01(rng);
  }
  W /= W.sum();
  const CloudMoments m = cloud_moments(theta, W);
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(d);
  for (int i = 0; i < n; ++i) mean += W[i] * theta.col(i);
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(d, d);
  for (int i = 0; i < n; ++i) cov += W[i] * (theta.col(i) - mean) * (theta.col(i) - mean).transpose();
  CHECK((m.mean - mean).norm() < 1e-13);
  CHECK((m.covariance - cov).norm() < 1e-13);
  CHECK(m.jitter == 0.0);
  CHECK((m.chol * m.chol.transpose() - cov).norm() < 1e-13);
  CHECK((m.chol.triangularView<Eigen::StrictlyUpper>().toDenseMatrix()).norm() == 0.0);
}

TEST_CASE("a collapsed cloud still yields a usable factor") {
  Eigen::MatrixXd theta(2, 10);
  theta.row(0).setConstant(3.0);
  theta.row(1).setConstant(-1.0);
  const CloudMoments m = cloud_moments(theta, Eigen::VectorXd::Constant(10, 0.1));
  CHECK(m.jitter > 0.0);
  CHECK(m.chol.allFinite());
  CHECK(m.chol(0, 0) > 0.0);
  CHECK(m.chol(1, 1) > 0.0);
  CHECK(m.mean[0] == doctest::Approx(3.0));
}

TEST_CASE("particle cloud accessors") {
  ParticleCloud c;
  c.resize(1, 4);
  c.theta << 1.0, 2.0, 3.0, 4.0;
  c.log_weight << 0.0, std::log(3.0), -std::numeric_limits<double>::infinity(), 0.0;
  c.log_likelihood << -5.0, -1.0, -0.5, -std::numeric_limits<double>::infinity();
  c.log_prior.setConstant(-1.0);
  CHECK(c.normalized_weights().sum() == doctest::Approx(1.0));
  CHECK(c.mean()[0] == doctest::Approx((1.0 + 6.0 + 4.0) / 5.0));
  CHECK(c.map_index() == 2);
}
