#pragma once
// Generalized-α time integration with Newton–Raphson (paper appendix B.1; Jansen et al. 2000),
// as svZeroDSolver does it:
//   α_m = (3 − ρ∞)/(2(1 + ρ∞)),  α_f = 1/(1 + ρ∞),  γ = ½ + α_m − α_f,
//   predictor ẏ⁰ = ẏₙ(γ − 1)/γ, y⁰ = yₙ; iterate at (y_{n+α_f}, ẏ_{n+α_m}), time tₙ + α_f·Δt:
//   r = −(E·ẏ + F·y + c) and stop when max|r| < tol (checked before each solve; after a
//   correction only on the nonlinear elements' rows, the others being solved exactly up to
//   round-off, see assemble_nonlinear_residual; with stenosis terms alone from the correction
//   and the factored K, see assemble_stenosis_residual), else
//   K·Δẏ = r with K = α_m(E + ∂c/∂ẏ) + α_f·γ·Δt(F + ∂c/∂y);  ẏ += Δẏ, y += γΔt·Δẏ.
// A linear network's K is constant for fixed Δt: it is factored once per run. With stenosis,
// each step's first correction reuses the previous factorization. A later correction is a
// chord step on that (older) factorization when the chord's last measured contraction ρ
// predicts ρ·max|r| < tol/2, and otherwise refactors at the current iterate (numeric
// refactorization only, see sparse_lu.hpp), exact Newton from there on; a chord step that
// misses is measured and the next correction refactors. Every accepted step satisfies the same
// max|r| < tol as the peer's exact Newton (up to the solve's round-off on the rows whose
// residual after a correction is not assembled afresh). A step whose Newton iteration does not
// converge (it can cycle where a steep valve switches within the step) is taken as two half steps,
// recursively; the peer fails there.
#include "lpn/model.hpp"
#include "lpn/workspace.hpp"

namespace kessel::lpn {

struct IntegratorSettings {
  double rho_infty = 0.5;
  double dt = 0.0;
  double absolute_tolerance = 1e-8;
  int maximum_nonlinear_iterations = 30;
  // Chord corrections on an earlier step's factorization (above); false: every correction
  // after the first refactors at its iterate (exact Newton, the reference the tests compare
  // chords against). Tangent runs need not turn it off: tangent() refactors where needed.
  bool chord = true;
  // A step whose Newton iteration does not converge is taken as two half steps, recursively
  // down to Δt/2^halvings (see GeneralizedAlpha::two_half_steps); 0: it fails.
  int halvings = 10;
};

class GeneralizedAlpha {
 public:
  GeneralizedAlpha(const Model& model, IntegratorSettings settings);
  // Assembles E and F for a phase (steady pre-run or unsteady run) into ws.
  void begin(const double* params, const EvalContext& ctx, Workspace& ws) const;
  // Advances (ws.y, ws.ydot) from t_n to t_n + Δt. On failure ws keeps the last iterate.
  SolveStatus step(const double* params, double t_n, const EvalContext& ctx,
                   Workspace& ws) const;

  // Discrete tangent of the step just accepted (appendix B.1 update, differentiated): m
  // sensitivity columns (δyₙ, δẏₙ), row-major n×m in dy and dydot, become (δy_{n+1}, δẏ_{n+1}):
  //   K·δa = −[J_y·(δyₙ + α_f(1−γ)Δt·δẏₙ) + J_ẏ·(1−α_m)·δẏₙ],
  //   δy_{n+1} = δyₙ + (1−γ)Δt·δẏₙ + γΔt·δa,  δẏ_{n+1} = δa,
  // J_y = F + ∂c/∂y and J_ẏ = E + ∂c/∂ẏ as last assembled (at the accepted iterate), K from the
  // step's last factorization (exact for a linear network, one Newton correction old otherwise;
  // refactored at the accepted iterate first if the step made none, i.e. ended on chords).
  bool tangent(Workspace& ws, int m, double* dy, double* dydot) const;

  const IntegratorSettings& settings() const { return settings_; }
  double alpha_m() const { return alpha_m_; }
  double alpha_f() const { return alpha_f_; }
  double gamma() const { return gamma_; }

 private:
  bool refactor(Workspace& ws) const;
  SolveStatus newton(const double* params, const EvalContext& at, Workspace& ws) const;
  // Zeroes the flows through the hard valves closed at the iterate (Element::closed_flows) in
  // the step's y and its α-level iterate, before the correction is added.
  void close_valves(Workspace& ws) const;
  static constexpr int kHalfStepBudget = 64;  // half steps one step may take (two_half_steps)
  SolveStatus step_within(const double* params, double t_n, const EvalContext& ctx, Workspace& ws, int& budget) const;
  SolveStatus two_half_steps(const double* params, double t_n, const EvalContext& ctx, Workspace& ws,
                             int& budget) const;
  const Model& model_;
  IntegratorSettings settings_;
  double alpha_m_, alpha_f_, gamma_;
};

}  // namespace kessel::lpn
