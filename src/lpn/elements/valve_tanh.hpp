#pragma once
// ValveTanh: a diode-like valve, a resistance that moves smoothly from R_min (open, P_in > P_out)
// to R_max (closed) with the pressure difference (Pfaller et al. 2019, eqs. 16 and 22):
//
//   P_in ──R_v(ΔP)──▷── P_out        Q_in →            → Q_out
//
//   s = ½[1 + tanh(k·(P_out − P_in))]   (the valve status: 0 open, 1 closed)
//   0: P_in − P_out − Q_in·[R_min + (R_max − R_min)·s] = 0
//   1: Q_in − Q_out = 0
//   2: status − s = 0
// Local variables: 0 P_in, 1 Q_in, 2 P_out, 3 Q_out, 4 status ("valve_status:<name>").
//   E = 0,  F = [1 −(R_max + R_min)/2 −1 0 0; 0 1 0 −1 0; 0 0 0 0 1],
//   c = [−½(R_max − R_min)·Q_in·tanh(kΔ); 0; −½(1 + tanh(kΔ))],  Δ = P_out − P_in,
//   ∂c₀/∂P_in = ½k(R_max − R_min)Q_in·sech²(kΔ) = −∂c₀/∂P_out,  ∂c₀/∂Q_in = −½(R_max −
//   R_min)tanh(kΔ), ∂c₂/∂P_in = ½k·sech²(kΔ) = −∂c₂/∂P_out.
// Parameters (svZeroDSolver keys, this order): Rmax, Rmin, Steepness (k).
#include "lpn/element.hpp"

namespace kessel::lpn {

class ValveTanh final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "ValveTanh"; }
  int num_equations() const override { return 3; }
  std::vector<std::string> internal_variable_names() const override {
    return {"valve_status:" + name()};
  }
  std::vector<std::pair<int, int>> structure() const override;
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override;
  void stamp_solution(const double* p, const double* y, const double* ydot,
                      const EvalContext& /*ctx*/, const Stamp& s) const override;
  bool nonlinear(const double* /*p*/) const override { return true; }

  enum : int { kRmax = 0, kRmin = 1, kSteepness = 2 };
};

}  // namespace kessel::lpn
