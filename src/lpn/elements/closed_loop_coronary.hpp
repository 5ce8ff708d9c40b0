#pragma once
// ClosedLoopCoronaryLeft / ClosedLoopCoronaryRight: a coronary bed whose outlet returns to the
// closed-loop heart and whose intramyocardial pressure is the heart's own ventricular pressure,
// P_im = im·P_V (left: iml·P_LV, right: imr·P_RV of ClosedLoopHeartAndPulmonary):
//
//   P_in ──Ra──┬──Ram──┬──Rv── P_out        Q_in →        → Q_out (to the heart's inlet junction)
//              Ca      Cim (V_im)
//              ⏚       P_im
// Internal variable V_im ("volume_im:<name>"), the intramyocardial volume. With the arterial
// capacitor's pressure P_in − Ra·Q_in and the intramyocardial node's P_out + Rv·Q_out:
//   0: −Ram·Ca·Ṗ_in + Ram·Ra·Ca·Q̇_in − P_in + (Ra + Ram)·Q_in + P_out + Rv·Q_out = 0
//   1: −Ca·Ṗ_in + Ra·Ca·Q̇_in − V̇_im + Q_in − Q_out = 0
//   2: Cim·(P_out + Rv·Q_out − im·P_V) − V_im = 0
// Local variables: 0 P_in, 1 Q_in, 2 P_out, 3 Q_out, 4 V_im, 5 P_V (the heart's, coupled).
// The equations are linear, but svZeroDSolver adds −Cim·im·P_V to c without its derivative, and
// with the heart's hard valves the converged states depend on the Newton path: with the exact
// derivative (an F entry) closedLoopHeart_withCoronaries's aortic flow Q differs from the peer's
// by up to 0.034·(1 + |Q|) within the first beat. The term is therefore the solution-dependent c₂ =
// −Cim·im·P_V with ∂c₂/∂P_V left out, as the peer has it, so that its results are reproduced.
// Parameters (svZeroDSolver keys, this order): Ra, Ram, Rv, Ca, Cim; im is the heart's.
#include "lpn/element.hpp"
#include "lpn/elements/closed_loop_heart_pulmonary.hpp"

namespace kessel::lpn {

class ClosedLoopCoronary : public Element {
 public:
  int num_equations() const override { return 3; }
  std::vector<std::string> internal_variable_names() const override {
    return {"volume_im:" + name()};
  }
  std::vector<std::pair<int, int>> structure() const override {
    return {{0, 0}, {0, 1}, {0, 2}, {0, 3}, {1, 0}, {1, 1}, {1, 3}, {1, 4}, {2, 2}, {2, 3}, {2, 4}};
  }
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override {
    const double Ra = param(kRa, p, ctx), Ram = param(kRam, p, ctx), Rv = param(kRv, p, ctx);
    const double Ca = param(kCa, p, ctx), Cim = param(kCim, p, ctx);
    s.E(0, 0, -Ram * Ca);
    s.E(0, 1, Ram * Ra * Ca);
    s.F(0, 0, -1.0);
    s.F(0, 1, Ra + Ram);
    s.F(0, 2, 1.0);
    s.F(0, 3, Rv);
    s.E(1, 0, -Ca);
    s.E(1, 1, Ca * Ra);
    s.E(1, 4, -1.0);
    s.F(1, 1, 1.0);
    s.F(1, 3, -1.0);
    s.F(2, 2, Cim);
    s.F(2, 3, Cim * Rv);
    s.F(2, 4, -1.0);
  }
  void stamp_solution(const double* p, const double* y, const double* /*ydot*/,
                      const EvalContext& ctx, const Stamp& s) const override {
    s.c(2, -param(kCim, p, ctx) * coupled_param(p, 0) * y[kPv]);  // no ∂/∂P_V (header)
  }
  bool nonlinear(const double* /*p*/) const override { return true; }
  std::vector<std::pair<int, int>> solution_structure() const override { return {}; }  // no ∂c
  std::vector<std::string> coupled_variable_names() const override {
    return {std::string(left_ ? "P_LV:" : "P_RV:") + kClosedLoopHeartName};
  }
  std::vector<std::string> coupled_parameter_names() const override {
    return {std::string(kClosedLoopHeartName) + (left_ ? ".iml" : ".imr")};
  }

  enum : int { kRa = 0, kRam = 1, kRv = 2, kCa = 3, kCim = 4 };
  static constexpr int kPv = 5;  // local index of the coupled ventricular pressure

 protected:
  ClosedLoopCoronary(Connections c, std::vector<TimeFunction> p, bool left)
      : Element(std::move(c), std::move(p)), left_(left) {}

 private:
  bool left_ = true;
};

class ClosedLoopCoronaryLeft final : public ClosedLoopCoronary {
 public:
  ClosedLoopCoronaryLeft(Connections c, std::vector<TimeFunction> p)
      : ClosedLoopCoronary(std::move(c), std::move(p), true) {}
  const char* type() const override { return "ClosedLoopCoronaryLeft"; }
};

class ClosedLoopCoronaryRight final : public ClosedLoopCoronary {
 public:
  ClosedLoopCoronaryRight(Connections c, std::vector<TimeFunction> p)
      : ClosedLoopCoronary(std::move(c), std::move(p), false) {}
  const char* type() const override { return "ClosedLoopCoronaryRight"; }
};

}  // namespace kessel::lpn
