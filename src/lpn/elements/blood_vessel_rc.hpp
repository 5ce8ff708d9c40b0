#pragma once
// BloodVesselRC: the flow-through RC Windkessel of the pulmonary circulation of Sankaran et al.
// 2012 (their X₆′ = X₄ − X₇):
//
//   P_in ──Rpd── P_out        Q_in →            → Q_out
//     Cp
//     ⏚
//   0: Cp·Ṗ_in + (P_in − P_out)/Rpd − Q_in = 0
//   1: Q_in − Q_out = 0
// The capacitor holds pressure but no volume (Q_out = Q_in): as in the reference model, it does
// not conserve the volume that Cp·Ṗ_in would store; the loop's volume is then conserved by the
// flows alone.
// Local variables: 0 P_in, 1 Q_in, 2 P_out, 3 Q_out.
//   E = [Cp 0 0 0; 0 0 0 0],  F = [1/Rpd −1 −1/Rpd 0; 0 1 0 −1],  c = 0.
// Parameters (svZeroDSolver keys, this order): Rpd (> 0), Cp.
#include "lpn/element.hpp"

namespace kessel::lpn {

class BloodVesselRC final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "BloodVesselRC"; }
  int num_equations() const override { return 2; }
  std::vector<std::pair<int, int>> structure() const override {
    return {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 3}};
  }
  void stamp_matrices(const double* p, const EvalContext& /*ctx*/, const Stamp& s) const override {
    s.E(0, 0, p[kCp]);
    s.F(0, 0, 1.0 / p[kRpd]);
    s.F(0, 1, -1.0);
    s.F(0, 2, -1.0 / p[kRpd]);
    s.F(1, 1, 1.0);
    s.F(1, 3, -1.0);
  }
  enum : int { kRpd = 0, kCp = 1 };
};

}  // namespace kessel::lpn
