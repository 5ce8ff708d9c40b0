#include "smc/cloud.hpp"

#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <vector>

#include "smc/check.hpp"
#include "smc/dimension.hpp"
#include "smc/weights.hpp"

namespace kessel::smc {

void ParticleCloud::resize(int d, int n, int p) {
  theta.resize(d, n);
  payload.setZero(p, n);
  surrogate_log_likelihood.setConstant(n, std::numeric_limits<double>::quiet_NaN());
  log_weight.resize(n);
  log_likelihood.resize(n);
  log_prior.resize(n);
  eve.resize(static_cast<std::size_t>(n));
  std::iota(eve.begin(), eve.end(), 0);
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

int ParticleCloud::map_index() const { return smc::map_index(log_likelihood, log_prior); }

int map_index(const Eigen::Ref<const Eigen::VectorXd>& log_likelihood,
              const Eigen::Ref<const Eigen::VectorXd>& log_prior) {
  int best = -1;
  double best_value = -std::numeric_limits<double>::infinity();
  for (Eigen::Index i = 0; i < log_likelihood.size(); ++i) {
    const double value = log_prior[i] + log_likelihood[i];
    if (value > best_value) {
      best_value = value;
      best = static_cast<int>(i);
    }
  }
  return best;
}

namespace {

// Σ W_i θ_i, then Σ W_i (θ_i − m)(θ_i − m)ᵀ (two passes: the centred form does not lose digits
// to cancellation), in particle order, for a compile-time dimension D (0 = run-time).
template <int D>
void weighted_moments(const Eigen::Ref<const Eigen::MatrixXd>& theta,
                      const Eigen::Ref<const Eigen::VectorXd>& W, double* mean_out,
                      Eigen::MatrixXd& covariance) {
  const int d = D > 0 ? D : static_cast<int>(theta.rows());
  const Eigen::Index n = theta.cols();
  const Eigen::Index stride = theta.outerStride();
  // Local accumulators (fixed-size arrays for a compile-time D, so they live in registers
  // instead of forming store-to-load chains through memory).
  constexpr int kPacked = D > 0 ? D * (D + 1) / 2 : 1;
  std::array<double, (D > 0 ? D : 1)> mean_fixed{}, diff_fixed{};
  std::array<double, kPacked> packed_fixed{};
  std::vector<double> mean_dyn, diff_dyn, packed_dyn;
  double* mean = mean_fixed.data();
  double* diff = diff_fixed.data();
  double* packed = packed_fixed.data();
  if constexpr (D == 0) {
    mean_dyn.assign(static_cast<std::size_t>(d), 0.0);
    diff_dyn.assign(static_cast<std::size_t>(d), 0.0);
    packed_dyn.assign(static_cast<std::size_t>(d * (d + 1) / 2), 0.0);
    mean = mean_dyn.data();
    diff = diff_dyn.data();
    packed = packed_dyn.data();
  }
  const double* x = theta.data();
  for (Eigen::Index i = 0; i < n; ++i, x += stride) {
    const double wi = W[i];
    for (int a = 0; a < d; ++a) mean[a] += wi * x[a];
  }
  x = theta.data();
  for (Eigen::Index i = 0; i < n; ++i, x += stride) {
    const double wi = W[i];
    for (int a = 0; a < d; ++a) diff[a] = x[a] - mean[a];
    double* p = packed;
    for (int b = 0; b < d; ++b) {
      const double wb = wi * diff[b];
      for (int a = b; a < d; ++a) *p++ += wb * diff[a];
    }
  }
  for (int a = 0; a < d; ++a) mean_out[a] = mean[a];
  const double* p = packed;
  for (int b = 0; b < d; ++b) {
    for (int a = b; a < d; ++a) covariance(a, b) = covariance(b, a) = *p++;
  }
}

}  // namespace

CloudMoments cloud_moments(const Eigen::Ref<const Eigen::MatrixXd>& theta,
                           const Eigen::Ref<const Eigen::VectorXd>& W) {
  const Eigen::Index d = theta.rows();
  const Eigen::Index n = theta.cols();
  KESSEL_SMC_CHECK(W.size() == n && d > 0, "cloud_moments: sizes differ");
  CloudMoments m;
  // Explicit loops in particle order rather than a matrix product: Eigen may split a large
  // product over OpenMP threads, which would make the rounding depend on the thread count.
  m.mean = Eigen::VectorXd::Zero(d);
  m.covariance.resize(d, d);
  detail::with_dimension(static_cast<int>(d), [&](auto dim) {
    weighted_moments<decltype(dim)::value>(theta, W, m.mean.data(), m.covariance);
  });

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
