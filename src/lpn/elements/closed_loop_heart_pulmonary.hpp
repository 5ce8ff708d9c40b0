#pragma once
// ClosedLoopHeartAndPulmonary: the four-chamber heart with a pulmonary compliance of
// svZeroDSolver's closed loops (Sankaran et al. 2012; Menon et al. 2023), as the peer's
// equations define it. Venous return enters the right atrium at the inlet (P_in = P_RA, from
// the junction J_heart_inlet that every closed-loop outlet feeds); the left ventricle ejects
// into the aortic capacitance Cpa at the outlet (P_out, to J_heart_outlet):
//
//   Q_in → RA ─(tricuspid)─ Lra_v,Rra_v → RV ─(pulmonary)─ Lrv_a,Rrv_a → P_pul (Cp, Rpd to P_LA)
//          LA ─(mitral)─ Lla_v,Rla_v → LV ─(aortic)─ Llv_a,Rlv_ao → P_out (Cpa) → Q_out
//
// Local variables: 0 P_in, 1 Q_in, 2 P_out, 3 Q_out, then internal 4 V_RA, 5 Q_RA, 6 P_RV,
// 7 V_RV, 8 Q_RV, 9 P_pul, 10 P_LA, 11 V_LA, 12 Q_LA, 13 P_LV, 14 V_LV, 15 Q_LV ("V_RA:<name>",
// ...). With the valves' states v_t, v_p, v_m, v_a ∈ {0, 1} (open = 1):
//   0: P_in = A·Emax_ra·(V_RA − Vaso_ra) + (1 − A)·ψ_ra(V_RA)           (right atrium)
//   1: Cpa·Ṗ_out = v_a·Q_LV − Q_out                                      (aorta)
//   2: V̇_RA = Q_in − v_t·Q_RA
//   3: Lra_v·Q̇_RA = P_in − P_RV − Rra_v·v_t·Q_RA
//   4: P_RV = E_rv(t)·(V_RV − Vrv_u)
//   5: V̇_RV = v_t·Q_RA − v_p·Q_RV
//   6: Lrv_a·Q̇_RV = P_RV − P_pul − Rrv_a·v_p·Q_RV
//   7: Cp·Ṗ_pul = v_p·Q_RV − (P_pul − P_LA)/Rpd
//   8: P_LA = A·Emax_la·(V_LA − Vaso_la) + (1 − A)·ψ_la(V_LA)           (left atrium)
//   9: V̇_LA = v_p·Q_RV − v_m·Q_LA
//  10: Lla_v·Q̇_LA = P_LA − P_LV − Rla_v·v_m·Q_LA
//  11: P_LV = E_lv(t)·(V_LV − Vlv_u)
//  12: V̇_LV = v_m·Q_LA − v_a·Q_LV
//  13: Llv_a·Q̇_LV = P_LV − P_out − Rlv_ao·v_a·Q_LV
// with ψ(V) = Kxp·(exp(Kxv·(V − Vaso)) − 1), the atrial activation A(t) = wrapping_cosine with
// (Tsa, tpwave), and E_lv = Elv_s·e(t), E_rv = Erv_s·e(t) with e(t) the fourier activation's
// 25-mode series unscaled (lpn/activation.hpp: fourier_elastance, between 0.051 and 0.987).
//
// The valves are hard: a valve is closed while the downstream pressure is at least the
// upstream one and its flow is not positive, at each Newton iterate; its terms are then absent,
// the linearization treats the states as constants, and after each Newton solve the flow
// through a closed valve is set to zero before the correction is added (closed_flows), as the
// peer does. The equations are the peer's, so that its results are reproduced, including two of
// its choices a user should know: the left atrium fills with the right ventricle's outflow Q_RV
// itself, not with the pulmonary flow (P_pul − P_LA)/Rpd, so the pulmonary compliance holds no
// blood of the loop (the conserved volume is V_RA + V_RV + V_LA + V_LV + Cpa·P_out plus the
// systemic compliances' volumes, without Cp·P_pul); and iml, imr only scale the intramyocardial
// pressure of closed-loop coronary outlets. Models that need a conserving pulmonary circulation
// or smooth valves are built from the separate blocks (ChamberElastanceInductor, ValveTanh,
// BloodVesselRC), as in closedLoopHeart_singleVessel_decomposed.
//
// Parameters (svZeroDSolver keys, this order): Tsa, tpwave, Erv_s, Elv_s, iml, imr, Lra_v, Rra_v,
// Lrv_a, Rrv_a, Lla_v, Rla_v, Llv_a, Rlv_ao, Vrv_u, Vlv_u, Rpd, Cp, Cpa, Kxp_ra, Kxv_ra, Kxp_la,
// Kxv_la, Emax_ra, Emax_la, Vaso_ra, Vaso_la.
#include "lpn/element.hpp"

namespace kessel::lpn {

// svZeroDSolver's name for the one closed-loop heart of a model.
inline constexpr const char* kClosedLoopHeartName = "CLH";

class ClosedLoopHeartPulmonary final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "ClosedLoopHeartAndPulmonary"; }
  int num_equations() const override { return 14; }
  std::vector<std::string> internal_variable_names() const override;
  std::vector<std::pair<int, int>> structure() const override;
  std::vector<std::pair<int, int>> time_structure() const override;
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override;
  void stamp_time(const double* p, const EvalContext& ctx, const Stamp& s) const override;
  void stamp_solution(const double* p, const double* y, const double* ydot, const EvalContext& ctx,
                      const Stamp& s) const override;
  bool time_dependent() const override { return true; }
  int num_time_values() const override { return 1; }  // the atrial activation A(t)
  // The atria's passive slopes and the valves' terms (valves switch between iterates too).
  std::vector<std::pair<int, int>> solution_structure() const override {
    return {{0, kVra}, {8, kVla}, {2, kQra}, {6, kQrv}, {10, kQla}, {13, kQlv}};
  }
  bool time_varying_matrix() const override { return true; }
  bool nonlinear(const double* /*p*/) const override { return true; }
  bool has_hard_valves() const override { return true; }
  int closed_flows(const double* y, int* out) const override;
  std::vector<int> volume_variables() const override { return {kVra, kVrv, kVla, kVlv}; }

  enum : int {
    kTsa,
    kTpwave,
    kErvS,
    kElvS,
    kIml,
    kImr,
    kLraV,
    kRraV,
    kLrvA,
    kRrvA,
    kLlaV,
    kRlaV,
    kLlvA,
    kRlvAo,
    kVrvU,
    kVlvU,
    kRpd,
    kCp,
    kCpa,
    kKxpRa,
    kKxvRa,
    kKxpLa,
    kKxvLa,
    kEmaxRa,
    kEmaxLa,
    kVasoRa,
    kVasoLa
  };
  // Local variables.
  enum : int {
    kPin,
    kQin,
    kPout,
    kQout,
    kVra,
    kQra,
    kPrv,
    kVrv,
    kQrv,
    kPpul,
    kPla,
    kVla,
    kQla,
    kPlv,
    kVlv,
    kQlv
  };
  // The atrial activation A(t) and the normalized ventricular elastance e(t), t in the beat.
  static double atrial_activation(const double* p, double t, double T);
  static double ventricular_elastance(double t, double T);
};

}  // namespace kessel::lpn
