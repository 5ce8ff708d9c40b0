#pragma once
// CORONARY: open-loop coronary outlet (Kim et al. 2010), svZeroDSolver's OpenLoopCoronaryBC.
//
//   P ──Ra──┬──Ram──┬──Rv── P_v           Q → (into the outlet)
//           Ca      Cim (to P_im(t))
//           ⏚
// Internal variable V_im ("volume_im:<name>"), the volume of the intramyocardial capacitor.
// Unsteady equations (P_im,0 and P_cim,0 are fixed from the initial state, see below):
//   0: Cim·Rv·Q − V_im − Ca·Cim·Rv·Ṗ + Ra·Ca·Cim·Rv·Q̇ − Cim·Rv·V̇_im
//        + Cim·(−P_im + P_v + P_im,0 − P_cim,0) = 0
//   1: Cim·Rv·P − Cim·Rv·Ra·Q − (Rv + Ram)·V_im − Cim·Rv·Ram·V̇_im + Ram·Cim·P_v
//        − Cim·(Rv + Ram)·(P_im + P_cim,0 − P_im,0) = 0
// Steady equations (pre-run):  0: V_im = 0,  1: −P + (Ra + Ram + Rv)·Q + P_v = 0.
// Initial-state constants, from (P, Q, Ṗ, Q̇) at the start of the unsteady run:
//   P_Ca = P − Ra·Q,  Q_am = Q − Ca·(Ṗ − Ra·Q̇),  P_cim,0 = P_Ca − Ram·Q_am,
//   P_im,0 = P_im (its mean after a steady pre-run, P_im(0) otherwise).
// Local variables: 0 P, 1 Q, 2 V_im.
// Parameters: Ra1 (Ra), Ra2 (Ram), Rv1 (Rv), Ca, Cc (Cim), Pim (periodic over `t`), P_v.
#include "lpn/element.hpp"

namespace kessel::lpn {

// Shared by CORONARY and CORONARY_VAR_RES, which differ only in how Ram depends on time.
class OpenLoopCoronary : public Element {
 public:
  using Element::Element;
  int num_equations() const override { return 2; }
  std::vector<std::string> internal_variable_names() const override {
    return {"volume_im:" + name()};
  }
  std::vector<std::pair<int, int>> structure() const override;
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override;
  void stamp_time(const double* p, const EvalContext& ctx, const Stamp& s) const override;
  bool time_dependent() const override { return true; }
  int num_state_constants() const override { return 2; }
  void compute_state_constants(const double* p, const double* y, const double* ydot,
                               const EvalContext& ctx, double* out) const override;

 protected:
  struct Values {
    double Ra, Ram, Rv, Ca, Cim, Pim, Pv;
  };
  // The parameter values at ctx (Ram at ctx.t for the variable-resistance variant).
  virtual Values values(const double* p, const EvalContext& ctx) const = 0;
  // The Ram used for P_cim,0 and in the steady equations.
  virtual double Ram_initial(const double* p, const EvalContext& ctx) const = 0;

 private:
  void stamp_Ram_terms(const Values& v, const Stamp& s) const;
};

class CoronaryBC final : public OpenLoopCoronary {
 public:
  using OpenLoopCoronary::OpenLoopCoronary;
  const char* type() const override { return "CORONARY"; }
  enum : int { kRa = 0, kRam = 1, kRv = 2, kCa = 3, kCim = 4, kPim = 5, kPv = 6 };

 private:
  Values values(const double* p, const EvalContext& ctx) const override;
  double Ram_initial(const double* p, const EvalContext& ctx) const override {
    return param(kRam, p, ctx);
  }
};

}  // namespace kessel::lpn
