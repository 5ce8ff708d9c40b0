#include "lpn/elements/blood_vessel.hpp"

#include <cmath>

namespace kessel::lpn {

namespace {
enum : int { Pin = 0, Qin = 1, Pout = 2, Qout = 3 };
}  // namespace

std::vector<std::pair<int, int>> BloodVessel::structure() const {
  return {{0, Pin}, {0, Qin}, {0, Pout}, {0, Qout}, {1, Pin}, {1, Qin}, {1, Qout}};
}

void BloodVessel::stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const {
  const double R = param(kR, p, ctx), C = param(kC, p, ctx), L = param(kL, p, ctx);
  s.F(0, Pin, 1.0);
  s.F(0, Qin, -R);
  s.F(0, Pout, -1.0);
  s.E(0, Qout, -L);
  s.E(1, Pin, -C);
  s.E(1, Qin, C * R);
  s.F(1, Qin, 1.0);
  s.F(1, Qout, -1.0);
}

void BloodVessel::stamp_solution(const double* p, const double* y, const double* ydot,
                                 const EvalContext& /*ctx*/, const Stamp& s) const {
  const StenosisTerm::Values v = StenosisTerm::terms(p[kC], p[kS], y[Qin], ydot[Qin]);
  s.c(0, v.c0);
  s.c(1, v.c1);
  s.dc_dy(0, Qin, v.dc0_dQ);
  s.dc_dy(1, Qin, v.dc1_dQ);
  s.dc_dydot(1, Qin, v.dc1_ddQ);
}

StenosisTerm BloodVessel::stenosis_term(const double* p, const int* slots) const {
  constexpr int n_vars = 4;
  return {variables()[Qin], first_equation(), slots[Qin], slots[n_vars + Qin],
          slots[n_vars + Qin], p[kC], p[kS]};
}

bool BloodVessel::parameter_jacobian(const double* p, const double* y, const double* ydot,
                                     const ParameterJacobian& J) const {
  const double R = p[kR], C = p[kC], S = p[kS];
  const double Q = y[Qin], absQ = std::fabs(Q);
  J(0, kR) = -Q;
  J(0, kC) = 0.0;
  J(0, kL) = -ydot[Qout];
  J(0, kS) = -absQ * Q;
  J(1, kR) = C * ydot[Qin];
  J(1, kC) = -ydot[Pin] + (R + 2.0 * S * absQ) * ydot[Qin];
  J(1, kL) = 0.0;
  J(1, kS) = 2.0 * C * absQ * ydot[Qin];
  return true;
}

}  // namespace kessel::lpn
