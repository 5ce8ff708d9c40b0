#include "lpn/activation.hpp"

#include <cmath>
#include <limits>
#include <numbers>

namespace kessel::lpn {

namespace {

// t mod T in [0, T).
double wrap(double t, double T) {
  const double u = std::fmod(t, T);
  return u < 0.0 ? u + T : u;
}

double half_cosine(const double* a, double t, double T) {
  const double t_active = a[0], t_twitch = a[1];
  const double tau = std::fmod(t, T);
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
double two_hill_raw(const double* a, double s) {
  const double g1 = std::pow(s / a[1], a[3]), g2 = std::pow(s / a[2], a[4]);
  return g1 / (1.0 + g1) / (1.0 + g2);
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
  };
  return specs;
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
    case ActivationKind::kHalfCosine: return half_cosine(a, t, T);
    case ActivationKind::kPiecewiseCosine: return piecewise_cosine(a, t, T);
    case ActivationKind::kTwoHill: return normalization * two_hill_raw(a, wrap(wrap(t, T) - a[0], T));
  }
  return 0.0;
}

// d ln(product)/ds · s = m₁/(1 + g₁) − m₂·g₂/(1 + g₂) decreases from m₁ > 0 as s grows: its
// root is the product's only maximum (or the maximum is at T if the root lies beyond it).
double two_hill_normalization(const double* a, double T) {
  auto slope = [a](double s) {
    const double g1 = std::pow(s / a[1], a[3]), g2 = std::pow(s / a[2], a[4]);
    return a[3] / (1.0 + g1) - a[4] * g2 / (1.0 + g2);
  };
  double lo = 0.0, hi = T;
  if (slope(T) < 0.0) {
    for (int k = 0; k < 200 && hi - lo > 1e-15 * T; ++k) {
      const double mid = 0.5 * (lo + hi);
      (slope(mid) > 0.0 ? lo : hi) = mid;
    }
  }
  const double peak = std::fmax(two_hill_raw(a, lo), two_hill_raw(a, hi));
  // Exponents so large that g overflows leave no finite maximum: the solve then fails as a
  // non-finite state, as any other unusable parameter value.
  return peak > 0.0 && std::isfinite(peak) ? 1.0 / peak : std::numeric_limits<double>::quiet_NaN();
}

}  // namespace kessel::lpn
