#pragma once
// PiecewiseValve: a valve whose resistance switches between R_min (open, P_out < P_in) and
// R_max (closed, P_out ≥ P_in), as in Regazzoni et al.'s closed-loop model:
//
//   P_in ──R(P_in, P_out)──▷── P_out        Q_in →            → Q_out
//
//   0: P_in − P_out − R·Q_in = 0,   R = R_min if P_out < P_in, else R_max
//   1: Q_in − Q_out = 0
// Local variables: 0 P_in, 1 Q_in, 2 P_out, 3 Q_out.
//   E = 0,  F = [1 0 −1 0; 0 1 0 −1],  c = [−R·Q_in; 0],  ∂c₀/∂Q_in = −R; R is piecewise constant
//   in the pressures, so ∂c₀/∂P = 0 away from the switch (the Newton matrix ignores the jump).
// Parameters (svZeroDSolver keys, this order): Rmax, Rmin.
#include "lpn/element.hpp"

namespace kessel::lpn {

class PiecewiseValve final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "PiecewiseValve"; }
  int num_equations() const override { return 2; }
  std::vector<std::pair<int, int>> structure() const override {
    return {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 3}};
  }
  void stamp_matrices(const double* /*p*/, const EvalContext& /*ctx*/,
                      const Stamp& s) const override {
    s.F(0, 0, 1.0);
    s.F(0, 2, -1.0);
    s.F(1, 1, 1.0);
    s.F(1, 3, -1.0);
  }
  void stamp_solution(const double* p, const double* y, const double* /*ydot*/,
                      const EvalContext& /*ctx*/, const Stamp& s) const override {
    const double R = y[2] < y[0] ? p[kRmin] : p[kRmax];
    s.c(0, -R * y[1]);
    s.dc_dy(0, 1, -R);
  }
  bool nonlinear(const double* /*p*/) const override { return true; }

  enum : int { kRmax = 0, kRmin = 1 };
};

}  // namespace kessel::lpn
