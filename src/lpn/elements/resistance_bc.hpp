#pragma once
// RESISTANCE boundary condition: a resistance R to a distal pressure P_d.
//   0: P − R·Q − P_d = 0      F = [1 −R], c = −P_d(t)
// Local variables: 0 P, 1 Q. Parameters: R, Pd (Pd constant or periodic over `t`).
#include "lpn/element.hpp"

namespace kessel::lpn {

class ResistanceBC final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "RESISTANCE"; }
  int num_equations() const override { return 1; }
  std::vector<std::pair<int, int>> structure() const override { return {{0, 0}, {0, 1}}; }
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override {
    s.F(0, 0, 1.0);
    s.F(0, 1, -param(kR, p, ctx));
  }
  void stamp_time(const double* p, const EvalContext& ctx, const Stamp& s) const override {
    s.c(0, -param(kPd, p, ctx));
  }
  bool time_dependent() const override { return true; }
  std::vector<int> time_parameters() const override { return {kPd}; }

  enum : int { kR = 0, kPd = 1 };
};

}  // namespace kessel::lpn
