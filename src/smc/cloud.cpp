#include "smc/cloud.hpp"

#include <cmath>
#include <limits>

#include "smc/check.hpp"
#include "smc/weights.hpp"

namespace kessel::smc {

void ParticleCloud::resize(int d, int n) {
  theta.resize(d, n);
  log_weight.resize(n);
  log_likelihood.resize(n);
  log_prior.resize(n);
}

Eigen::VectorXd ParticleCloud::normalized_weights() const {
  Eigen::VectorXd W(log_weight.size());
  normalize_log_weights(log_weight, W);
  return W;
}

Eigen::VectorXd ParticleCloud::mean() const {
  return cloud_moments(theta, normalized_weights()).mean;
}

Eigen::MatrixXd ParticleCloud::covariance() const {
  return cloud_moments(theta, normalized_weights()).covariance;
}

int ParticleCloud::map_index() const {
  int best = -1;
  double best_value = -std::numeric_limits<double>::infinity();
  for (int i = 0; i < size(); ++i) {
    const double value = log_prior[i] + log_likelihood[i];
    if (value > best_value) {
      best_value = value;
      best = i;
    }
  }
  return best;
}

CloudMoments cloud_moments(const Eigen::Ref<const Eigen::MatrixXd>& theta,
                           const Eigen::Ref<const Eigen::VectorXd>& W) {
  const Eigen::Index d = theta.rows();
  const Eigen::Index n = theta.cols();
  KESSEL_SMC_CHECK(W.size() == n && d > 0, "cloud_moments: sizes differ");
  CloudMoments m;
  // Coefficient-wise reductions rather than a matrix product: Eigen may split a large product
  // over OpenMP threads, which would make the rounding depend on the thread count.
  // Particles along contiguous columns (N × d), so that every sum below is one vectorized Eigen
  // reduction over particles, whose order depends only on N.
  const Eigen::MatrixXd xt = theta.transpose();
  const Eigen::ArrayXd w = W.array();
  m.mean.resize(d);
  for (Eigen::Index a = 0; a < d; ++a) m.mean[a] = (w * xt.col(a).array()).sum();
  Eigen::MatrixXd centered(n, d);
  for (Eigen::Index a = 0; a < d; ++a) {
    centered.col(a) = (xt.col(a).array() - m.mean[a]).matrix();
  }
  m.covariance.resize(d, d);
  for (Eigen::Index b = 0; b < d; ++b) {
    const Eigen::ArrayXd wb = w * centered.col(b).array();
    for (Eigen::Index a = b; a < d; ++a) {
      m.covariance(a, b) = m.covariance(b, a) = (wb * centered.col(a).array()).sum();
    }
  }

  Eigen::LLT<Eigen::MatrixXd> llt(m.covariance);
  if (llt.info() != Eigen::Success) {
    // Jitter relative to the cloud's scale; a collapsed cloud (all particles equal) falls back
    // to the scale of its location.
    const double scale = m.covariance.diagonal().cwiseAbs().maxCoeff();
    double jitter = 1e-10 * (scale > 0.0 ? scale : 1.0 + m.mean.squaredNorm());
    for (int attempt = 0; attempt < 40; ++attempt, jitter *= 10.0) {
      Eigen::MatrixXd c = m.covariance;
      c.diagonal().array() += jitter;
      llt.compute(c);
      if (llt.info() == Eigen::Success) {
        m.jitter = jitter;
        break;
      }
    }
    KESSEL_SMC_CHECK(llt.info() == Eigen::Success, "cloud covariance could not be factorized");
  }
  m.chol = llt.matrixL();
  return m;
}

}  // namespace kessel::smc
