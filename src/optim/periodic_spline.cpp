#include "optim/periodic_spline.hpp"

#include <algorithm>
#include <cmath>

#include "optim/check.hpp"

namespace kessel::optim {

namespace {

// Solves the tridiagonal system with sub-diagonal a (a[0] unused), LU-modified diagonal d and
// multipliers from factor(), super-diagonal c, in place on x.
void thomas_solve(const std::vector<double>& a, const std::vector<double>& d,
                  const std::vector<double>& c, double* x) {
  const int n = static_cast<int>(d.size());
  for (int i = 1; i < n; ++i) x[i] -= a[i] / d[i - 1] * x[i - 1];
  x[n - 1] /= d[n - 1];
  for (int i = n - 2; i >= 0; --i) x[i] = (x[i] - c[i] * x[i + 1]) / d[i];
}

}  // namespace

PeriodicSpline::PeriodicSpline(std::vector<double> knots, double period)
    : t_(std::move(knots)), period_(period) {
  const int n = num_knots();
  KESSEL_OPTIM_CHECK(n >= 3, "a periodic spline needs at least 3 knots");
  KESSEL_OPTIM_CHECK(period > 0.0 && t_.back() < t_.front() + period,
                     "knots must lie within one period");
  h_.resize(n);
  for (int k = 0; k + 1 < n; ++k) {
    h_[k] = t_[k + 1] - t_[k];
    KESSEL_OPTIM_CHECK(h_[k] > 0.0, "knots must be strictly increasing");
  }
  h_[n - 1] = t_.front() + period - t_.back();
  // Row k: h_{k−1} M_{k−1} + 2(h_{k−1} + h_k) M_k + h_k M_{k+1} = 6(Δ_k − Δ_{k−1}), cyclic; the
  // corners A(0, n−1) = A(n−1, 0) = h_{n−1}. Sherman–Morrison: A = T + u vᵀ with
  // u = (γ, 0, …, 0, corner), v = (1, 0, …, 0, corner/γ).
  lower_.assign(n, 0.0);
  upper_.assign(n, 0.0);
  diag_.assign(n, 0.0);
  for (int k = 0; k < n; ++k) {
    const double hm = h_[(k + n - 1) % n], hk = h_[k];
    diag_[k] = 2.0 * (hm + hk);
    lower_[k] = hm;
    upper_[k] = hk;
  }
  corner_ = h_[n - 1];
  gamma_ = -diag_[0];
  diag_[0] -= gamma_;
  diag_[n - 1] -= corner_ * corner_ / gamma_;
  // LU of the tridiagonal part (diag_ becomes the pivots).
  for (int i = 1; i < n; ++i) diag_[i] -= lower_[i] / diag_[i - 1] * upper_[i - 1];
  z_.assign(n, 0.0);
  z_[0] = gamma_;
  z_[n - 1] = corner_;
  thomas_solve(lower_, diag_, upper_, z_.data());
}

void PeriodicSpline::moments(const double* v, double* M) const {
  const int n = num_knots();
  for (int k = 0; k < n; ++k) {
    const int km = (k + n - 1) % n, kp = (k + 1) % n;
    M[k] = 6.0 * ((v[kp] - v[k]) / h_[k] - (v[k] - v[km]) / h_[km]);
  }
  thomas_solve(lower_, diag_, upper_, M);
  const double f =
      (M[0] + corner_ * M[n - 1] / gamma_) / (1.0 + z_[0] + corner_ * z_[n - 1] / gamma_);
  for (int k = 0; k < n; ++k) M[k] -= f * z_[k];
}

void PeriodicSpline::resample(const double* v, const std::vector<double>& at, double* value_out,
                              double* derivative_out) const {
  const int n = num_knots();
  std::vector<double> M(n);
  moments(v, M.data());
  for (std::size_t p = 0; p < at.size(); ++p) {
    double t = t_.front() + std::fmod(at[p] - t_.front(), period_);
    if (t < t_.front()) t += period_;
    // Interval k: [t_k, t_k + h_k), the last one wrapping to t_0 + T.
    const int k =
        std::max(0, static_cast<int>(std::upper_bound(t_.begin(), t_.end(), t) - t_.begin()) - 1);
    const int kp = (k + 1) % n;
    const double h = h_[k];
    const double B = (t - t_[k]) / h, A = 1.0 - B;
    if (value_out)
      value_out[p] =
          A * v[k] + B * v[kp] + ((A * A * A - A) * M[k] + (B * B * B - B) * M[kp]) * h * h / 6.0;
    if (derivative_out)
      derivative_out[p] = (v[kp] - v[k]) / h - (3.0 * A * A - 1.0) / 6.0 * h * M[k] +
                          (3.0 * B * B - 1.0) / 6.0 * h * M[kp];
  }
}

}  // namespace kessel::optim
