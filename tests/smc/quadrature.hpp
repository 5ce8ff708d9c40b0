#pragma once
// Reference posteriors of 2-D targets by quadrature, independent of the sampler.

#include <Eigen/Core>
#include <cmath>

namespace kessel::smc::test {

// Composite Simpson's rule on the box [lo₀, hi₀] × [lo₁, hi₁] (n intervals per axis, n even) for
// the unnormalized log posterior log_f(x, y) = log p + ℓ: log Z = log ∫ exp(log_f) and the
// per-coordinate mean, variance and fourth central moment.
struct GridMoments {
  double log_z = 0.0;
  Eigen::Vector2d mean, var, mu4;
};

template <class LogDensity>
GridMoments simpson_moments(const LogDensity& log_f, Eigen::Vector2d lo, Eigen::Vector2d hi, int n) {
  const Eigen::Vector2d h = (hi - lo) / n;
  auto weight = [n](int k) { return k == 0 || k == n ? 1.0 : (k % 2 == 1 ? 4.0 : 2.0); };
  Eigen::MatrixXd lf(n + 1, n + 1);
  for (int i = 0; i <= n; ++i)
    for (int j = 0; j <= n; ++j) lf(i, j) = log_f(lo[0] + i * h[0], lo[1] + j * h[1]);
  const double top = lf.maxCoeff();
  double mass = 0.0;
  Eigen::Vector2d m1 = Eigen::Vector2d::Zero(), m2 = m1, m3 = m1, m4 = m1;
  for (int i = 0; i <= n; ++i) {
    for (int j = 0; j <= n; ++j) {
      const double w = weight(i) * weight(j) * std::exp(lf(i, j) - top);
      const Eigen::Vector2d x(lo[0] + i * h[0], lo[1] + j * h[1]);
      mass += w;
      m1 += w * x;
      m2 += w * x.cwiseProduct(x);
      m3 += w * x.cwiseProduct(x).cwiseProduct(x);
      m4 += w * x.cwiseProduct(x).cwiseProduct(x).cwiseProduct(x);
    }
  }
  GridMoments r;
  r.log_z = top + std::log(mass * h[0] * h[1] / 9.0);
  m1 /= mass, m2 /= mass, m3 /= mass, m4 /= mass;
  r.mean = m1;
  r.var = m2 - m1.cwiseProduct(m1);
  for (int a = 0; a < 2; ++a) {  // E(x − μ)⁴ from raw moments
    const double mu = m1[a];
    r.mu4[a] = m4[a] - 4 * mu * m3[a] + 6 * mu * mu * m2[a] - 3 * mu * mu * mu * mu;
  }
  return r;
}

}  // namespace kessel::smc::test
