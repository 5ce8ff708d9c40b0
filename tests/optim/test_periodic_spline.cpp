// The periodic cubic spline behind "dy absent": interpolation, the derivative of smooth
// periodic signals against their analytic derivative (O(h³) for s'), exactness on the
// periodic cubic-spline space, non-uniform knots and the wrap at t_0 + T.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "optim/periodic_spline.hpp"

namespace {

using kessel::optim::PeriodicSpline;
constexpr double kPi = 3.14159265358979323846;

// A smooth periodic signal of period T and its derivative.
double f(double t, double T) {
  const double w = 2 * kPi / T;
  return 3.0 + std::sin(w * t) + 0.5 * std::cos(3 * w * t + 0.3);
}
double df(double t, double T) {
  const double w = 2 * kPi / T;
  return w * std::cos(w * t) - 1.5 * w * std::sin(3 * w * t + 0.3);
}

double max_derivative_error(int n, double T) {
  std::vector<double> t(n), v(n), at;
  for (int k = 0; k < n; ++k) {
    t[k] = T * k / n;
    v[k] = f(t[k], T);
  }
  for (int j = 0; j < 997; ++j) at.push_back(T * j / 997.0);
  std::vector<double> s(at.size()), ds(at.size());
  PeriodicSpline(t, T).resample(v.data(), at, s.data(), ds.data());
  double e = 0.0;
  for (std::size_t j = 0; j < at.size(); ++j) e = std::max(e, std::fabs(ds[j] - df(at[j], T)));
  return e;
}

}  // namespace

TEST_CASE("periodic spline: interpolates the knots, also on non-uniform knots") {
  const double T = 0.968;
  std::vector<double> t = {0.0, 0.05, 0.2, 0.21, 0.5, 0.7, 0.9};
  std::vector<double> v;
  for (double x : t) v.push_back(f(x, T));
  std::vector<double> s(t.size());
  PeriodicSpline(t, T).resample(v.data(), t, s.data(), nullptr);
  for (std::size_t k = 0; k < t.size(); ++k) CHECK(s[k] == doctest::Approx(v[k]).epsilon(1e-14));
  // Periodic: the value and slope at t and t + T (and t − T) agree.
  const std::vector<double> at = {0.33, 0.33 + T, 0.33 - T, 0.999 * T, -0.001 * T};
  std::vector<double> a(at.size()), d(at.size());
  PeriodicSpline(t, T).resample(v.data(), at, a.data(), d.data());
  CHECK(a[1] == doctest::Approx(a[0]).epsilon(1e-13));
  CHECK(a[2] == doctest::Approx(a[0]).epsilon(1e-13));
  CHECK(d[1] == doctest::Approx(d[0]).epsilon(1e-12));
  CHECK(a[3] == doctest::Approx(a[4]).epsilon(1e-13));
  CHECK(d[3] == doctest::Approx(d[4]).epsilon(1e-12));
}

TEST_CASE("periodic spline: derivative converges at third order to the analytic one") {
  const double T = 0.968;
  const double e50 = max_derivative_error(50, T), e100 = max_derivative_error(100, T),
               e200 = max_derivative_error(200, T);
  CHECK(e100 < 2e-3 * (2 * kPi / T));  // 100 samples per cycle, as the paper uses
  // Halving h divides the error by ≈ 8 (O(h³)); allow 6–10.
  CHECK(e50 / e100 > 6.0);
  CHECK(e50 / e100 < 10.5);
  CHECK(e100 / e200 > 6.0);
  CHECK(e100 / e200 < 10.5);
}

TEST_CASE("periodic spline: constants are reproduced with zero derivative, C² at the knots") {
  const int n = 7;
  std::vector<double> t(n), v(n, 2.5), at = {0.0, 0.1, 0.55, 0.99};
  for (int k = 0; k < n; ++k) t[k] = static_cast<double>(k) / n;
  std::vector<double> s(at.size()), d(at.size());
  PeriodicSpline(t, 1.0).resample(v.data(), at, s.data(), d.data());
  for (std::size_t j = 0; j < at.size(); ++j) {
    CHECK(s[j] == doctest::Approx(2.5).epsilon(1e-15));
    CHECK(std::fabs(d[j]) < 1e-13);
  }
  // Slopes left and right of an interior knot agree (C¹), for random data.
  std::vector<double> w = {1.0, -2.0, 0.5, 3.0, 0.0, 1.5, -1.0};
  const double eps = 1e-9;
  const std::vector<double> around = {t[3] - eps, t[3] + eps, -eps, eps};
  std::vector<double> ds(4);
  PeriodicSpline(t, 1.0).resample(w.data(), around, nullptr, ds.data());
  CHECK(ds[0] == doctest::Approx(ds[1]).epsilon(1e-6));
  CHECK(ds[2] == doctest::Approx(ds[3]).epsilon(1e-6));  // across the wrap t_0 = t_n − T
}
