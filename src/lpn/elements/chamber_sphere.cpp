#include "lpn/elements/chamber_sphere.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "lpn/time_wrap.hpp"

namespace kessel::lpn {

std::vector<std::string> ChamberSphere::internal_variable_names() const {
  return {"radius:" + name(), "velo:" + name(), "stress:" + name(), "tau:" + name(),
          "volume:" + name()};
}

std::vector<std::pair<int, int>> ChamberSphere::structure() const {
  return {{0, kVelo},   {0, kPout},   {0, kRadius}, {0, kStress}, {1, kStress}, {1, kTau},
          {1, kRadius}, {2, kVolume}, {2, kRadius}, {2, kVelo},   {3, kTau},    {4, kRadius},
          {4, kVelo},   {5, kQin},    {5, kQout},   {5, kVolume}, {6, kPin},    {6, kPout}};
}

void ChamberSphere::stamp_matrices(const double* p, const EvalContext& /*ctx*/,
                                   const Stamp& s) const {
  s.E(0, kVelo, p[kRho] * p[kThick0]);
  s.F(1, kStress, -1.0);
  s.F(1, kTau, 1.0);
  s.E(2, kVolume, -1.0);
  s.E(3, kTau, 1.0);
  s.E(4, kRadius, 1.0);
  s.F(4, kVelo, -1.0);
  s.F(5, kQin, 1.0);
  s.F(5, kQout, -1.0);
  s.E(5, kVolume, -1.0);
  s.F(6, kPin, 1.0);
  s.F(6, kPout, -1.0);
}

double ChamberSphere::activation_rate(const double* p, const EvalContext& ctx) {
  const double t = fmod_period(ctx.t, ctx.period);
  const double s_plus = 0.5 * (1.0 + std::tanh((t - p[kTsys]) / p[kSteepness]));
  const double s_minus = 0.5 * (1.0 - std::tanh((t - p[kTdias]) / p[kSteepness]));
  const double f = s_plus * s_minus;
  return p[kAlphaMax] * f + p[kAlphaMin] * (1.0 - f);
}

void ChamberSphere::stamp_time(const double* p, const EvalContext& ctx, const Stamp& s) const {
  const double a = activation_rate(p, ctx);
  s.F(3, kTau, std::fabs(a));
  s.c(3, -p[kSigmaMax] * std::max(a, 0.0));
}

void ChamberSphere::stamp_solution(const double* p, const double* y, const double* ydot,
                                   const EvalContext& /*ctx*/, const Stamp& s) const {
  constexpr double pi = std::numbers::pi;
  const double r0 = p[kRadius0], d0 = p[kThick0], W1 = p[kW1], W2 = p[kW2], eta = p[kEta];
  const double u = 1.0 + y[kRadius] / r0, C = u * u, rdot = ydot[kRadius];
  const double C_dot = 2.0 * u * rdot / r0, dC_dr = 2.0 * u / r0;
  const double C3 = 1.0 / (C * C * C), C6 = C3 * C3;
  const double S = y[kStress], Pout = y[kPout], v = y[kVelo];
  // 0: balance of momentum
  s.c(0, d0 / r0 * u * S - Pout * C);
  s.dc_dy(0, kPout, -C);
  s.dc_dy(0, kRadius, (d0 / r0 * S - 2.0 * Pout * u) / r0);
  s.dc_dy(0, kStress, d0 / r0 * u);
  // 1: spherical stress
  s.c(1, 4.0 * (1.0 - C3) * (W1 + C * W2) + eta * C_dot * (1.0 + 2.0 * C6));
  const double d_dC =
      12.0 * C3 / C * (W1 + C * W2) + 4.0 * (1.0 - C3) * W2 - 12.0 * eta * C_dot * C6 / C;
  s.dc_dy(1, kRadius, dC_dr * d_dC + eta * 2.0 * rdot / (r0 * r0) * (1.0 + 2.0 * C6));
  s.dc_dydot(1, kRadius, eta * dC_dr * (1.0 + 2.0 * C6));
  // 2: volume change
  s.c(2, 4.0 * pi * r0 * r0 * C * v);
  s.dc_dy(2, kRadius, 8.0 * pi * r0 * u * v);
  s.dc_dy(2, kVelo, 4.0 * pi * r0 * r0 * C);
}

}  // namespace kessel::lpn
