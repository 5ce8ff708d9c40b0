#pragma once
// ClosedLoopRCR: the three-element Windkessel of rcr_bc.hpp with its distal end returned to the
// closed-loop heart instead of a prescribed P_d (svZeroDSolver's closed-loop outlet):
//
//   P_in ──Rp──┬──Rd── P_out        Q_in →        → Q_out (to the heart's inlet junction)
//              C
//              ⏚
// Internal variable P_c ("P_c:<name>"), the capacitor pressure. Equations:
//   0: C·Ṗ_c − Q_in + Q_out = 0
//   1: P_in − Rp·Q_in − P_c = 0
//   2: P_c − Rd·Q_out − P_out = 0
// Local variables: 0 P_in, 1 Q_in, 2 P_out, 3 Q_out, 4 P_c.
//   E = [0 0 0 0 C; 0; 0],  F = [0 −1 0 1 0; 1 −Rp 0 0 −1; 0 0 −1 −Rd 1],  c = 0
// The steady pre-run keeps C (svZeroDSolver has no steady form of it).
// Parameters: Rp, C, Rd. The file's "closed_loop_outlet" must be true (the loader checks it).
#include "lpn/element.hpp"

namespace kessel::lpn {

class ClosedLoopRcr final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "ClosedLoopRCR"; }
  int num_equations() const override { return 3; }
  std::vector<std::string> internal_variable_names() const override { return {"P_c:" + name()}; }
  std::vector<std::pair<int, int>> structure() const override {
    return {{0, 1}, {0, 3}, {0, 4}, {1, 0}, {1, 1}, {1, 4}, {2, 2}, {2, 3}, {2, 4}};
  }
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override {
    s.E(0, 4, param(kC, p, ctx));
    s.F(0, 1, -1.0);
    s.F(0, 3, 1.0);
    s.F(1, 0, 1.0);
    s.F(1, 1, -param(kRp, p, ctx));
    s.F(1, 4, -1.0);
    s.F(2, 2, -1.0);
    s.F(2, 3, -param(kRd, p, ctx));
    s.F(2, 4, 1.0);
  }

  enum : int { kRp = 0, kC = 1, kRd = 2 };
};

}  // namespace kessel::lpn
