#include "lpn/activation.hpp"

#include <cmath>
#include <limits>
#include <numbers>
#include <utility>

#include "lpn/time_wrap.hpp"

namespace kessel::lpn {

namespace {

// t mod T in [0, T).
double wrap(double t, double T) {
  const double u = fmod_period(t, T);
  return u < 0.0 ? u + T : u;
}

double half_cosine(const double* a, double t, double T) {
  const double t_active = a[0], t_twitch = a[1];
  const double tau = fmod_period(t, T);
  const double tc = tau >= t_active ? tau - t_active : 0.0;
  return tc <= t_twitch ? 0.5 * (1.0 - std::cos(2.0 * std::numbers::pi * tc / t_twitch)) : 0.0;
}

double piecewise_cosine(const double* a, double t, double T) {
  const double tC = a[0], tR = a[1], TC = a[2], TR = a[3];
  const double u = wrap(t - tC, T);
  if (u < TC) return 0.5 * (1.0 - std::cos(std::numbers::pi * u / TC));
  const double v = wrap(t - tR, T);
  return v < TR ? 0.5 * (1.0 + std::cos(std::numbers::pi * v / TR)) : 0.0;
}

// The unnormalized two-hill product g₁/(1 + g₁)·1/(1 + g₂) at s ≥ 0.
// Written as 1/(1 + g₁⁻¹)·1/(1 + g₂), which stays finite where a power overflows.
double two_hill_raw(const double* a, double s) {
  return 1.0 / (1.0 + std::pow(a[1] / s, a[3])) / (1.0 + std::pow(s / a[2], a[4]));
}

double wrapping_cosine(const double* a, double t, double T) {
  const double Tsa = T * a[0], tp = T / a[1], tau = fmod_period(t, T);
  const double two_pi = 2.0 * std::numbers::pi;
  if (tau <= tp) return 0.5 * (1.0 - std::cos(two_pi * (tau - tp + Tsa) / Tsa));
  if (tau >= T - Tsa + tp && tau < T)
    return 0.5 * (1.0 - std::cos(two_pi * (tau - tp - (T - Tsa)) / Tsa));
  return 0.0;
}

// The series' coefficients (aₖ, bₖ), k = 0 … 24.
constexpr FourierMode kFourier[25] = {
    {0.283748803, 0.000000000},  {0.031830626, -0.374299825},  {-0.209472400, -0.018127770},
    {0.020520047, 0.073971113},  {0.008316883, -0.047249597},  {-0.041677660, 0.003212163},
    {0.000867323, 0.019441411},  {-0.001675379, -0.005565534}, {-0.011252277, 0.003401432},
    {-0.000414677, 0.008376795}, {0.000253749, -0.000071880},  {-0.002584966, 0.001566861},
    {0.000584752, 0.003143555},  {0.000028502, -0.000024787},  {0.000022961, -0.000007476},
    {0.000018735, -0.000001281}, {0.000015573, 0.000001781},   {0.000013133, 0.000003494},
    {0.000011199, 0.000004507},  {0.000009634, 0.000005117},   {0.000008343, 0.000005481},
    {0.000007265, 0.000005687},  {0.000006354, 0.000005789},   {0.000005575, 0.000005821},
    {0.000004903, 0.000005805}};

// f(θ), with cos kθ and sin kθ by the angle-addition recurrence.
double fourier_series(double theta) {
  const double c1 = std::cos(theta), s1 = std::sin(theta);
  double c = 1.0, s = 0.0, f = 0.0;
  for (const auto& [a, b] : kFourier) {
    f += a * c - b * s;
    const double next_c = c * c1 - s * s1;
    s = s * c1 + c * s1;
    c = next_c;
  }
  return f;
}

// min f and max f − min f over the scan θ = 2πk/10⁴, k = 0 … 10⁴ − 1.
std::pair<double, double> fourier_range() {
  constexpr int kScan = 10000;
  double mn = fourier_series(0.0), mx = mn;
  for (int k = 1; k < kScan; ++k) {
    const double f = fourier_series(2.0 * std::numbers::pi * k / kScan);
    mn = std::fmin(mn, f);
    mx = std::fmax(mx, f);
  }
  return {mn, mx - mn};
}

double fourier(double t, double T) {
  static const std::pair<double, double> range = fourier_range();
  const double theta = 2.0 * std::numbers::pi * fmod_period(t, T) / T;
  return (fourier_series(theta) - range.first) / range.second;
}

}  // namespace

const std::vector<ActivationSpec>& activation_specs() {
  static const std::vector<ActivationSpec> specs = {
      {"half_cosine", ActivationKind::kHalfCosine, {"t_active", "t_twitch"}, {false, true}},
      {"piecewise_cosine",
       ActivationKind::kPiecewiseCosine,
       {"contract_start", "relax_start", "contract_duration", "relax_duration"},
       {false, false, true, true}},
      {"two_hill",
       ActivationKind::kTwoHill,
       {"t_shift", "tau_1", "tau_2", "m1", "m2"},
       {false, true, true, true, true}},
      {"wrapping_cosine", ActivationKind::kWrappingCosine, {"Tsa", "tpwave"}, {true, true}},
      {"fourier", ActivationKind::kFourier, {}, {}},
  };
  return specs;
}

std::span<const FourierMode> fourier_modes() { return kFourier; }

double fourier_elastance(double t, double T) {
  return fourier_series(2.0 * std::numbers::pi * fmod_period(t, T) / T);
}

const ActivationSpec* find_activation(const std::string& type) {
  for (const auto& s : activation_specs())
    if (s.type == type) return &s;
  return nullptr;
}

std::string activation_types() {
  std::string out;
  for (const auto& s : activation_specs()) out += (out.empty() ? "" : ", ") + s.type;
  return out;
}

double activation(ActivationKind kind, const double* a, double t, double T, double normalization) {
  switch (kind) {
    case ActivationKind::kHalfCosine:
      return half_cosine(a, t, T);
    case ActivationKind::kPiecewiseCosine:
      return piecewise_cosine(a, t, T);
    case ActivationKind::kTwoHill:
      return normalization * two_hill_raw(a, wrap(wrap(t, T) - a[0], T));
    case ActivationKind::kWrappingCosine:
      return wrapping_cosine(a, t, T);
    case ActivationKind::kFourier:
      return fourier(t, T);
  }
  return 0.0;
}

void two_hill_constants(const double* a, double T, double* c) {
  c[0] = two_hill_normalization(a, T);
  c[1] = std::log(a[1]);
  c[2] = std::log(a[2]);
}

// (τ₁/s)^m₁ = e^{m₁(ln τ₁ − ln s)}, (s/τ₂)^m₂ = e^{m₂(ln s − ln τ₂)}; s = 0 gives ln s = −∞,
// hence A = 0 as with the powers.
double two_hill_activation(const double* a, const double* c, double t, double T) {
  const double ln_s = std::log(wrap(wrap(t, T) - a[0], T));
  return c[0] / (1.0 + std::exp(a[3] * (c[1] - ln_s))) / (1.0 + std::exp(a[4] * (ln_s - c[2])));
}

// d ln(product)/ds · s = m₁/(1 + g₁) − m₂·g₂/(1 + g₂) decreases from m₁ > 0 as s grows: its
// root is the product's only maximum (or the maximum is at T if the root lies beyond it).
double two_hill_normalization(const double* a, double T) {
  auto slope = [a](double s) {  // m₁·(1 − g₁/(1 + g₁)) − m₂·(1 − 1/(1 + g₂)), overflow-safe
    return a[3] / (1.0 + std::pow(s / a[1], a[3])) - a[4] / (1.0 + std::pow(a[2] / s, a[4]));
  };
  double lo = 0.0, hi = T;
  if (slope(T) < 0.0) {
    for (int k = 0; k < 200 && hi - lo > 1e-15 * T; ++k) {
      const double mid = 0.5 * (lo + hi);
      (slope(mid) > 0.0 ? lo : hi) = mid;
    }
  }
  const double peak = std::fmax(two_hill_raw(a, lo), two_hill_raw(a, hi));
  // A peak that underflows to 0 (tau_1 far beyond the beat with a large m1) has no usable
  // normalization: the loader refuses it, a sampled one fails its solve as non-finite.
  return peak > 0.0 && std::isfinite(peak) ? 1.0 / peak : std::numeric_limits<double>::quiet_NaN();
}

}  // namespace kessel::lpn
