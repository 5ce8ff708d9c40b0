// The chambers' activation functions (lpn/activation.hpp) against their defining formulas at
// chosen points, their periodicity, and the normalizations (two_hill's peak, fourier's range)
// against independent scans.
#include <doctest/doctest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "lpn/activation.hpp"

namespace {

using namespace kessel::lpn;
constexpr double kPi = std::numbers::pi;

double A(ActivationKind kind, const std::vector<double>& a, double t, double T = 1.0,
         double N = 1.0) {
  return activation(kind, a.data(), t, T, N);
}

}  // namespace

TEST_CASE("activation: half_cosine rises from t_active to 1 at half the twitch and back to 0") {
  const std::vector<double> a = {0.2, 0.3};
  const auto k = ActivationKind::kHalfCosine;
  CHECK(A(k, a, 0.1) == 0.0);
  CHECK(A(k, a, 0.2) == doctest::Approx(0.0));
  CHECK(A(k, a, 0.2 + 0.075) == doctest::Approx(0.5));
  CHECK(A(k, a, 0.35) == doctest::Approx(1.0));
  CHECK(A(k, a, 0.5) == doctest::Approx(0.0).epsilon(1e-15));
  CHECK(A(k, a, 0.7) == 0.0);
  for (double t : {0.05, 0.26, 0.41, 0.77})
    CHECK(A(k, a, t + 3.0) == doctest::Approx(A(k, a, t)).epsilon(1e-12));
}

TEST_CASE("activation: piecewise_cosine contracts over T_C, relaxes over T_R, wraps the beat") {
  const auto k = ActivationKind::kPiecewiseCosine;
  const std::vector<double> a = {0.1, 0.25, 0.15, 0.3};  // t_C, t_R, T_C, T_R
  CHECK(A(k, a, 0.1) == doctest::Approx(0.0));
  CHECK(A(k, a, 0.175) == doctest::Approx(0.5));
  CHECK(A(k, a, 0.25) == doctest::Approx(1.0));
  CHECK(A(k, a, 0.4) == doctest::Approx(0.5));
  CHECK(A(k, a, 0.6) == 0.0);
  CHECK(A(k, a, 0.05) == 0.0);
  // A contraction from 0.9 over 0.2 s crosses the end of the beat: the first beat already has
  // its tail at t = 0.05 (u = 0.15), as every later beat does.
  const std::vector<double> w = {0.9, 1.1 - 1.0, 0.2, 0.3};
  CHECK(A(k, w, 0.05) == doctest::Approx(0.5 * (1.0 - std::cos(kPi * 0.15 / 0.2))));
  CHECK(A(k, w, 1.05) == doctest::Approx(A(k, w, 0.05)));
}

TEST_CASE("activation: two_hill normalized to a peak of 1 (exact maximum against a dense scan)") {
  const std::vector<double> a = {0.207, 0.1855, 0.3117, 1.32, 27.4};
  const double T = 0.689655;
  const double N = two_hill_normalization(a.data(), T);
  double peak = 0.0;
  for (int i = 0; i < 2000000; ++i)
    peak = std::max(peak, A(ActivationKind::kTwoHill, a, a[0] + i * T / 2e6, T, N));
  CHECK(peak <= 1.0 + 1e-12);
  CHECK(peak >= 1.0 - 1e-10);
  // The defining formula at one time, and the shift by t_shift modulo T.
  const double s = 0.3, g1 = std::pow(s / a[1], a[3]), g2 = std::pow(s / a[2], a[4]);
  CHECK(A(ActivationKind::kTwoHill, a, a[0] + s, T, N) ==
        doctest::Approx(N * g1 / (1 + g1) / (1 + g2)));
  CHECK(A(ActivationKind::kTwoHill, a, a[0] + s + 2 * T, T, N) ==
        doctest::Approx(A(ActivationKind::kTwoHill, a, a[0] + s, T, N)).epsilon(1e-12));
  CHECK(A(ActivationKind::kTwoHill, a, a[0] - 0.05, T, N) ==
        doctest::Approx(A(ActivationKind::kTwoHill, a, a[0] - 0.05 + T, T, N)).epsilon(1e-12));
}

TEST_CASE("activation: two_hill from its per-solve constants equals the defining powers") {
  const double T = 0.689655;
  for (const std::vector<double>& a : {std::vector<double>{0.207, 0.1855, 0.3117, 1.32, 27.4},
                                       std::vector<double>{0.025, 0.0759, 0.1241, 1.32, 13.1}}) {
    double c[kTwoHillConstants];
    two_hill_constants(a.data(), T, c);
    const double N = two_hill_normalization(a.data(), T);
    CHECK(c[0] == N);
    double worst = 0.0;
    for (int i = 0; i <= 100000; ++i) {
      const double t = 3.0 * T * i / 1e5;  // three beats, both sides of t_shift
      const double s = std::fmod(std::fmod(t, T) - a[0] + T, T);
      const double g1 = std::pow(s / a[1], a[3]), g2 = std::pow(s / a[2], a[4]);
      const double expected = s == 0.0 ? 0.0 : N * g1 / (1.0 + g1) / (1.0 + g2);
      const double got = two_hill_activation(a.data(), c, t, T);
      REQUIRE(std::isfinite(got));
      worst = std::max(worst, std::fabs(got - expected));
    }
    CHECK(worst <= 1e-13);                                    // A ∈ [0, 1]
    CHECK(two_hill_activation(a.data(), c, a[0], T) == 0.0);  // s = 0
  }
}

TEST_CASE("activation: wrapping_cosine is one raised cosine of T_sa ending at T/tpwave, across 0") {
  const auto k = ActivationKind::kWrappingCosine;
  const std::vector<double> a = {0.4, 8.0};  // T_sa = 0.4 T, t_p = T/8
  const double T = 1.0, tp = 0.125, Tsa = 0.4;
  CHECK(A(k, a, tp) == doctest::Approx(0.0).epsilon(1e-15));
  CHECK(A(k, a, T - Tsa + tp) == doctest::Approx(0.0).epsilon(1e-15));
  CHECK(A(k, a, tp - Tsa / 2 + T) == doctest::Approx(1.0));  // the peak, in the previous beat's end
  CHECK(A(k, a, 0.5) == 0.0);
  // One cosine across the beat's end: its phase at τ = T − d and at τ = d runs on.
  for (double d : {0.01, 0.05, 0.1}) {
    const double late = (T - d) - (T - Tsa + tp), early = d + Tsa - tp;
    CHECK(A(k, a, T - d) == doctest::Approx(0.5 * (1 - std::cos(2 * kPi * late / Tsa))));
    CHECK(A(k, a, d) == doctest::Approx(0.5 * (1 - std::cos(2 * kPi * early / Tsa))));
  }
  CHECK(A(k, a, T - 1e-9) == doctest::Approx(A(k, a, 0.0)).epsilon(1e-7));
}

TEST_CASE("activation: fourier is the 25-mode series scaled to [0, 1] on the 10⁴-point scan") {
  const auto k = ActivationKind::kFourier;
  const std::vector<double> none;
  // The series summed directly (cos kθ, sin kθ from the library), scaled by its own scan.
  auto series = [](double theta) {
    double f = 0.0, kk = 0.0;
    for (const FourierMode& m : fourier_modes()) {
      f += m.a * std::cos(kk * theta) - m.b * std::sin(kk * theta);
      kk += 1.0;
    }
    return f;
  };
  REQUIRE(fourier_modes().size() == 25);
  double f_lo = 1e300, f_hi = -1e300;
  for (int i = 0; i < 10000; ++i) {
    f_lo = std::min(f_lo, series(2 * kPi * i / 1e4));
    f_hi = std::max(f_hi, series(2 * kPi * i / 1e4));
  }
  for (double t : {0.0, 0.13, 0.31, 0.5, 0.77})
    CHECK(A(k, none, t) ==
          doctest::Approx((series(2 * kPi * t) - f_lo) / (f_hi - f_lo)).epsilon(1e-12));
  // Periodic in T, whatever T.
  for (double t : {0.1, 0.45, 0.8}) {
    CHECK(A(k, none, t, 1.0) == doctest::Approx(A(k, none, t + 1.0, 1.0)).epsilon(1e-12));
    CHECK(A(k, none, 2.0 * t, 2.0) == doctest::Approx(A(k, none, t, 1.0)).epsilon(1e-12));
  }
}
