#pragma once
// resistive_junction: every port joined to a common internal pressure P_c by a resistance.
//
//   P_in,k ──R_k──┐          ┌──R_j── P_out,j
//                 P_c ───────┤
// Equations (n_i inlets, n_o outlets, ports numbered inlets first):
//   k < n_i:          P_in,k − R_k·Q_in,k − P_c = 0
//   n_i ≤ k < n:      P_c − R_k·Q_out,k − P_out,k = 0
//   n:                Σ Q_in − Σ Q_out = 0
// Local variables: (P, Q) per port, then P_c (internal "pressure_c:<name>").
// Parameter R: one value per port (inlets then outlets); a scalar R applies to every port.
// (svZeroDSolver declares one scalar R but reads one per port, past its end: it crashes.)
#include "lpn/element.hpp"

namespace kessel::lpn {

class ResistiveJunction final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "resistive_junction"; }
  int num_equations() const override { return n_inlets() + n_outlets() + 1; }
  std::vector<std::string> internal_variable_names() const override {
    return {"pressure_c:" + name()};
  }
  std::vector<std::pair<int, int>> structure() const override;
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override;
};

}  // namespace kessel::lpn
