#pragma once
// BloodVessel (paper appendix B.2, Fig. B.1):
//
//   P_in ──R──S(|Q_in|)──┬──L── P_out        Q_in →            → Q_out
//                        C
//                        ⏚
// Equations (S the stenosis coefficient; the capacitor sits between the resistive part and L):
//   0: P_in − P_out − (R + S|Q_in|)·Q_in − L·Q̇_out = 0
//   1: Q_in − Q_out − C·Ṗ_in + C·(R + 2S|Q_in|)·Q̇_in = 0     (= Q_in − Q_out − C·dP_c/dt)
// Local variables: 0 P_in, 1 Q_in, 2 P_out, 3 Q_out.
//   E = [0 0 0 −L; −C CR 0 0],  F = [1 −R −1 0; 0 1 0 −1],  c = S|Q_in|·[−Q_in; 2C·Q̇_in]
// Parameters (svZeroDSolver keys, this order): R_poiseuille, C, L, stenosis_coefficient.
// Parameter Jacobian (appendix B.2.2) in that order:
//   row 0: [−Q_in, 0, −Q̇_out, −|Q_in|Q_in]
//   row 1: [C·Q̇_in, −Ṗ_in + (R + 2S|Q_in|)·Q̇_in, 0, 2C|Q_in|Q̇_in]
#include "lpn/element.hpp"

namespace kessel::lpn {

class BloodVessel final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "BloodVessel"; }
  int num_equations() const override { return 2; }
  std::vector<std::pair<int, int>> structure() const override;
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override;
  void stamp_solution(const double* p, const double* y, const double* ydot,
                      const Stamp& s) const override;
  bool nonlinear(const double* p) const override { return p[kS] != 0.0; }
  bool parameter_jacobian(const double* p, const double* y, const double* ydot,
                          const ParameterJacobian& J) const override;

  enum : int { kR = 0, kC = 1, kL = 2, kS = 3 };
};

}  // namespace kessel::lpn
