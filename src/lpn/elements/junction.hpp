#pragma once
// NORMAL_JUNCTION: an ideal connection of n_i inlets and n_o outlets (no parameters).
//   k = 0 … n−2:  P_0 − P_{k+1} = 0        (every pressure equals the first inlet's)
//   n−1:          Σ Q_inlets − Σ Q_outlets = 0
// Local variables: (P, Q) of each inlet node, then of each outlet node; n = n_i + n_o.
// All terms are in F; E = 0, c = 0.
#include "lpn/element.hpp"

namespace kessel::lpn {

class Junction final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "NORMAL_JUNCTION"; }
  int num_equations() const override { return n_inlets() + n_outlets(); }
  std::vector<std::pair<int, int>> structure() const override;
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override;
  // No parameters: its residual does not depend on α.
  bool parameter_jacobian(const double*, const double*, const double*,
                          const ParameterJacobian&) const override {
    return true;
  }
};

// A NORMAL_JUNCTION of one inlet and one outlet whose two nodes the Model merged
// (ModelOptions): both nodes are one (P, Q), so the junction has no equation left.
class MergedConnection final : public Element {
 public:
  explicit MergedConnection(Connections connections) : Element(std::move(connections), {}) {}
  const char* type() const override { return "NORMAL_JUNCTION"; }
  int num_equations() const override { return 0; }
  std::vector<std::pair<int, int>> structure() const override { return {}; }
  void stamp_matrices(const double*, const EvalContext&, const Stamp&) const override {}
  bool parameter_jacobian(const double*, const double*, const double*,
                          const ParameterJacobian&) const override {
    return true;
  }
};

}  // namespace kessel::lpn
