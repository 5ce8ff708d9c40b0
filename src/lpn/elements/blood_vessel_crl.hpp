#pragma once
// BloodVesselCRL: a vessel with the capacitor at its inlet.
//
//   P_in ──┬──R──S(|Q_out|)──L── P_out
//          C
//          ⏚
// Equations:
//   0: P_in − P_out − (R + S|Q_out|)·Q_out − L·Q̇_out = 0
//   1: Q_in − Q_out − C·Ṗ_in = 0
// Local variables: 0 P_in, 1 Q_in, 2 P_out, 3 Q_out.
//   E = [0 0 0 −L; −C 0 0 0],  F = [1 0 −1 −R; 0 1 0 −1],  c = [−S|Q_out|Q_out; 0]
// Parameters: R_poiseuille, C, L, stenosis_coefficient. (The peer puts the stenosis derivative
// in the Q_in column; here it is in Q_out, where it belongs. Converged results are the same.)
#include "lpn/element.hpp"

namespace kessel::lpn {

class BloodVesselCRL final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "BloodVesselCRL"; }
  int num_equations() const override { return 2; }
  std::vector<std::pair<int, int>> structure() const override;
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override;
  void stamp_solution(const double* p, const double* y, const double* ydot,
                      const EvalContext& /*ctx*/, const Stamp& s) const override;
  bool nonlinear(const double* p) const override { return p[kS] != 0.0; }

  enum : int { kR = 0, kC = 1, kL = 2, kS = 3 };
};

}  // namespace kessel::lpn
