#pragma once
// CORONARY_VAR_RES: the open-loop coronary outlet of coronary_bc.hpp with a time-varying
// intramyocardial resistance (svZeroDSolver's OpenLoopCoronaryVarResBC):
//   Ram(t) = [√Ram_min + (√Ram_max − √Ram_min)·e(τ)]²,  τ = fmod(t, T)  (T the cardiac period)
//   e(τ) = ½(1 − cos(πτ/T_vc))            for τ ≤ T_vc,
//          ½(1 + cos(π(τ − T_vc)/T_vr))   for T_vc < τ ≤ T_vc + T_vr,  0 otherwise.
// Ram_min is used in the steady equations and in P_cim,0. E and F change with time.
// Parameters: Ra1, Ra2_min, Ra2_max, Rv1, Ca, Cc, Pim (periodic over `t`), P_v, T_vc, T_vr.
#include "lpn/elements/coronary_bc.hpp"

namespace kessel::lpn {

class CoronaryVarResBC final : public OpenLoopCoronary {
 public:
  using OpenLoopCoronary::OpenLoopCoronary;
  const char* type() const override { return "CORONARY_VAR_RES"; }
  bool time_varying_matrix() const override { return true; }
  enum : int {
    kRa = 0, kRamMin = 1, kRamMax = 2, kRv = 3, kCa = 4, kCim = 5, kPim = 6, kPv = 7,
    kTvc = 8, kTvr = 9
  };

 private:
  Values values(const double* p, const EvalContext& ctx) const override;
  double Ram_initial(const double* p, const EvalContext& ctx) const override {
    return param(kRamMin, p, ctx);
  }
};

}  // namespace kessel::lpn
