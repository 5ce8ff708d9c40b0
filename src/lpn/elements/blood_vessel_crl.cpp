#include "lpn/elements/blood_vessel_crl.hpp"

#include <cmath>

namespace kessel::lpn {

namespace {
enum : int { Pin = 0, Qin = 1, Pout = 2, Qout = 3 };
}  // namespace

std::vector<std::pair<int, int>> BloodVesselCRL::structure() const {
  return {{0, Pin}, {0, Pout}, {0, Qout}, {1, Pin}, {1, Qin}, {1, Qout}};
}

void BloodVesselCRL::stamp_matrices(const double* p, const EvalContext& ctx,
                                    const Stamp& s) const {
  const double R = param(kR, p, ctx), C = param(kC, p, ctx), L = param(kL, p, ctx);
  s.F(0, Pin, 1.0);
  s.F(0, Pout, -1.0);
  s.F(0, Qout, -R);
  s.E(0, Qout, -L);
  s.E(1, Pin, -C);
  s.F(1, Qin, 1.0);
  s.F(1, Qout, -1.0);
}

void BloodVesselCRL::stamp_solution(const double* p, const double* y, const double* /*ydot*/,
                                    const EvalContext& /*ctx*/, const Stamp& s) const {
  const double S = p[kS], Q = y[Qout];
  s.c(0, -S * std::fabs(Q) * Q);
  s.dc_dy(0, Qout, -2.0 * S * std::fabs(Q));
}

}  // namespace kessel::lpn
