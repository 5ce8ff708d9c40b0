#pragma once
// BloodVesselJunction (paper appendix B.3, Fig. B.2): one inlet, n outlets, each outlet i
// joined to the inlet by R_i, a stenosis S_i and an inductance L_i (no capacitance).
//   0:     Q_in − Σ_i Q_out,i = 0
//   1 + i: P_in − P_out,i − (R_i + S_i|Q_out,i|)·Q_out,i − L_i·Q̇_out,i = 0
// Local variables: 0 P_in, 1 Q_in, then 2+2i P_out,i and 3+2i Q_out,i.
//   E(1+i, Q_out,i) = −L_i;  F(0, Q_in) = 1, F(0, Q_out,i) = −1;
//   F(1+i, P_in) = 1, F(1+i, P_out,i) = −1, F(1+i, Q_out,i) = −R_i;  c_{1+i} = −S_i|Q_out,i|Q_out,i
// Parameters (junction_values lists, one entry per outlet): R_poiseuille[n], L[n],
// stenosis_coefficient[n], stored in that order (all R, then all L, then all S).
// Parameter Jacobian: row 1+i: ∂/∂R_i = −Q_out,i, ∂/∂L_i = −Q̇_out,i, ∂/∂S_i = −|Q_out,i|Q_out,i.
#include "lpn/element.hpp"

namespace kessel::lpn {

class BloodVesselJunction final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "BloodVesselJunction"; }
  int num_equations() const override { return 1 + n_outlets(); }
  std::vector<std::pair<int, int>> structure() const override;
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override;
  void stamp_solution(const double* p, const double* y, const double* ydot,
                      const EvalContext& /*ctx*/, const Stamp& s) const override;
  bool nonlinear(const double* p) const override;
  bool parameter_jacobian(const double* p, const double* y, const double* ydot,
                          const ParameterJacobian& J) const override;

 private:
  int R(int i) const { return i; }
  int L(int i) const { return n_outlets() + i; }
  int S(int i) const { return 2 * n_outlets() + i; }
};

}  // namespace kessel::lpn
