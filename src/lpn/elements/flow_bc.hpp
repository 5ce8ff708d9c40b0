#pragma once
// FLOW boundary condition: prescribes the flow through its node.
//   0: Q − Q̂(t) = 0          F = [0 1], c = −Q̂(t)
// Local variables: 0 P, 1 Q (Q positive from upstream to downstream).
// Parameters: Q (constant or periodic over `t`).
#include "lpn/element.hpp"

namespace kessel::lpn {

class FlowBC final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "FLOW"; }
  int num_equations() const override { return 1; }
  std::vector<std::pair<int, int>> structure() const override { return {{0, 1}}; }
  void stamp_matrices(const double*, const EvalContext&, const Stamp& s) const override {
    s.F(0, 1, 1.0);
  }
  void stamp_time(const double* p, const EvalContext& ctx, const Stamp& s) const override {
    s.c(0, -param(0, p, ctx));
  }
  bool time_dependent() const override { return true; }
};

}  // namespace kessel::lpn
