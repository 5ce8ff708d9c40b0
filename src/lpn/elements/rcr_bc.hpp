#pragma once
// RCR (three-element Windkessel, paper appendix B.4, Fig. B.3):
//
//   P ──Rp──┬──Rd── P_d            Q → (into the Windkessel)
//           C
//           ⏚
// Internal variable P_c ("pressure_c:<name>"), the capacitor pressure. Equations:
//   0: P − Rp·Q − P_c = 0
//   1: Rd·Q − P_c + P_d − Rd·C·Ṗ_c = 0
// Local variables: 0 P, 1 Q, 2 P_c.
//   E = [0 0 0; 0 0 −Rd·C],  F = [1 −Rp −1; 0 Rd −1],  c = [0; P_d(t)]
// Steady pre-run: C = 0 (P = (Rp + Rd)·Q + P_d).
// Parameters: Rp, C, Rd, Pd (Pd constant or periodic over `t`).
#include "lpn/element.hpp"

namespace kessel::lpn {

class RcrBC final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "RCR"; }
  int num_equations() const override { return 2; }
  std::vector<std::string> internal_variable_names() const override {
    return {"pressure_c:" + name()};
  }
  std::vector<std::pair<int, int>> structure() const override {
    return {{0, 0}, {0, 1}, {0, 2}, {1, 1}, {1, 2}};
  }
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override {
    const double Rd = param(kRd, p, ctx), C = ctx.steady ? 0.0 : param(kC, p, ctx);
    s.F(0, 0, 1.0);
    s.F(0, 1, -param(kRp, p, ctx));
    s.F(0, 2, -1.0);
    s.F(1, 1, Rd);
    s.F(1, 2, -1.0);
    s.E(1, 2, -Rd * C);
  }
  void stamp_time(const double* p, const EvalContext& ctx, const Stamp& s) const override {
    s.c(1, param(kPd, p, ctx));
  }
  bool time_dependent() const override { return true; }
  std::vector<int> time_parameters() const override { return {kPd}; }

  enum : int { kRp = 0, kC = 1, kRd = 2, kPd = 3 };
};

}  // namespace kessel::lpn
