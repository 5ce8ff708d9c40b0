#pragma once
// ChamberSphere: a spherical heart chamber whose wall (thickness d₀, reference radius r₀) is a
// hyperelastic, viscous membrane with an active stress τ (Caruel et al. 2013, eqs. 13a–b, without
// length dependence; the active-stress law of Pfaller et al. 2019, eqs. 12–16). It sits in
// `vessels` like a vessel, between its inlet and outlet valves:
//
//   P_in ═══ (r, v, S, τ, V) ═══ P_out        Q_in →            → Q_out
//
// With u = 1 + r/r₀ and the stretch C = u² (Ċ = 2u·ṙ/r₀):
//   0: ρ·d₀·v̇ + (d₀/r₀)·u·S − P_out·C = 0                               (balance of momentum)
//   1: −S + τ + 4(1 − C⁻³)(W₁ + C·W₂) + η·Ċ·(1 + 2C⁻⁶) = 0              (spherical stress)
//   2: 4π·r₀²·C·v − V̇ = 0                                                (volume change)
//   3: τ̇ + |a(t)|·τ − σ_max·a₊(t) = 0                                      (active stress)
//   4: ṙ − v = 0
//   5: Q_in − Q_out − V̇ = 0
//   6: P_in − P_out = 0
// with a(t) = α_max·f + α_min·(1 − f), a₊ = max(a, 0), f = S₊·S₋,
// S± = ½[1 ± tanh((t mod T − t_sys|dias)/γ)]. The relaxation rate is |a| (Pfaller et al.'s law,
// and svZeroDSolver's code; its documentation writes a).
// Local variables: 0 P_in, 1 Q_in, 2 P_out, 3 Q_out, then 4 r ("radius:<name>"), 5 v ("velo:"),
// 6 S ("stress:"), 7 τ ("tau:"), 8 V ("volume:", relative to the initial state).
//   E: (0, v) = ρ·d₀, (2, V) = −1, (3, τ) = 1, (4, r) = 1, (5, V) = −1;
//   F: (1, S) = −1, (1, τ) = 1, (3, τ) = |a(t)|, (4, v) = −1, (5, Q_in) = 1, (5, Q_out) = −1,
//      (6, P_in) = 1, (6, P_out) = −1;
//   c₀ = (d₀/r₀)·u·S − P_out·u², c₁ = the stress terms of 1, c₂ = 4π·r₀²·u²·v, c₃ = −σ_max·a₊(t);
//   ∂c₀/∂P_out = −u², ∂c₀/∂r = [(d₀/r₀)·S − 2·P_out·u]/r₀, ∂c₀/∂S = (d₀/r₀)·u,
//   ∂c₁/∂r = (2u/r₀)·[12C⁻⁴(W₁ + C·W₂) + 4(1 − C⁻³)·W₂ − 12·η·Ċ·C⁻⁷] + η·(2ṙ/r₀²)·(1 + 2C⁻⁶),
//   ∂c₁/∂ṙ = η·(2u/r₀)·(1 + 2C⁻⁶),  ∂c₂/∂r = 8π·r₀·u·v,  ∂c₂/∂v = 4π·r₀²·u².
// The steady pre-run keeps a(t) at its time (as the elastance chambers do).
// The peer's case (chamber_sphere: vessels of C = 1e-9, absolute tolerance 1e-9) leaves its
// pressures under-determined: a pressure error of 1 moves a residual by 8e-10, so the converged
// step is the predictor's. A model with this block therefore takes the peer's Newton path
// (peer_newton_path: kessel's own predictor gave a scaled error of 3.3 against the reference).
// Parameters (svZeroDSolver keys, this order): rho, thick0, radius0, W1, W2, eta, sigma_max,
// alpha_max, alpha_min, tsys, tdias, steepness.
#include "lpn/element.hpp"

namespace kessel::lpn {

class ChamberSphere final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "ChamberSphere"; }
  int num_equations() const override { return 7; }
  std::vector<std::string> internal_variable_names() const override;
  std::vector<std::pair<int, int>> structure() const override;
  std::vector<std::pair<int, int>> time_structure() const override { return {{3, kTau}}; }
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override;
  void stamp_time(const double* p, const EvalContext& ctx, const Stamp& s) const override;
  void stamp_solution(const double* p, const double* y, const double* ydot, const EvalContext& ctx,
                      const Stamp& s) const override;
  bool time_dependent() const override { return true; }
  bool time_varying_matrix() const override { return true; }
  bool nonlinear(const double* /*p*/) const override { return true; }
  bool peer_newton_path() const override { return true; }
  // a(t) of equation 3 at ctx.t.
  static double activation_rate(const double* p, const EvalContext& ctx);

  enum : int {
    kRho = 0,
    kThick0,
    kRadius0,
    kW1,
    kW2,
    kEta,
    kSigmaMax,
    kAlphaMax,
    kAlphaMin,
    kTsys,
    kTdias,
    kSteepness
  };
  enum : int {
    kPin = 0,
    kQin = 1,
    kPout = 2,
    kQout = 3,
    kRadius = 4,
    kVelo = 5,
    kStress = 6,
    kTau = 7,
    kVolume = 8
  };
};

}  // namespace kessel::lpn
