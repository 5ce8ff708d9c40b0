#include "lpn/integrator.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>

#include "lpn/assembly.hpp"

namespace kessel::lpn {

GeneralizedAlpha::GeneralizedAlpha(const Model& model, IntegratorSettings settings)
    : model_(model), settings_(settings) {
  const double rho = settings.rho_infty;
  alpha_m_ = (3.0 - rho) / (2.0 * (1.0 + rho));  // appendix B.1 (Jansen et al.)
  alpha_f_ = 1.0 / (1.0 + rho);
  gamma_ = 0.5 + alpha_m_ - alpha_f_;
}

void GeneralizedAlpha::begin(const double* params, const EvalContext& ctx, Workspace& ws) const {
  assemble_matrices(model_, params, ctx, ws);
  ws.lu.reset();
  ws.chord_rate = 0.0;
}

bool GeneralizedAlpha::refactor(Workspace& ws) const {
  const double a = alpha_m_, b = alpha_f_ * gamma_ * settings_.dt;
  const std::size_t nnz = ws.K.size();
  for (std::size_t k = 0; k < nnz; ++k)
    ws.K[k] = a * (ws.E[k] + ws.dc_dydot[k]) + b * (ws.F[k] + ws.dc_dy[k]);
  ws.stenosis_k.resize(2 * ws.stenosis.size());
  double* k = ws.stenosis_k.data();
  for (const StenosisTerm& t : ws.stenosis) {  // K − K_lin (assemble_stenosis_residual)
    *k++ = a * ws.dc_dydot[static_cast<std::size_t>(t.dy0)] +
           b * ws.dc_dy[static_cast<std::size_t>(t.dy0)];
    *k++ = a * ws.dc_dydot[static_cast<std::size_t>(t.dydot1)] +
           b * ws.dc_dy[static_cast<std::size_t>(t.dy1)];
  }
  ws.factor_current = ws.lu.factor(model_.pattern(), model_.symbolic_lu(), ws.K.data());
  ++(ws.lu.last_was_update() ? ws.counters.updates : ws.counters.factorizations);
  ws.chord_rate = 0.0;
  return ws.factor_current;
}

namespace {

// Predictor: constant ẏ (y⁰ = yₙ + Δt·ẏₙ, consistent with the Newmark relation; closer to the
// solution than the paper's ẏ⁰ = ẏₙ(γ−1)/γ, y⁰ = yₙ, the converged step is the same), and the
// α-level iterate at it. Restrict-qualified arrays and scalar arguments (not members) let the
// loops vectorize.
void predict(int n, double dt, double am, double af, const double* __restrict y,
             const double* __restrict yd, double* __restrict y1, double* __restrict yd1,
             double* __restrict yd_am, double* __restrict y_af) {
  for (int i = 0; i < n; ++i) {
    y1[i] = y[i] + dt * yd[i];
    yd1[i] = yd[i];
    yd_am[i] = yd[i] + am * (yd1[i] - yd[i]);
    y_af[i] = y[i] + af * (y1[i] - y[i]);
  }
}

// The paper's predictor y⁰ = yₙ, ẏ⁰ = ẏₙ·(γ−1)/γ, for models on the peer's Newton path
// (Model::peer_newton_path: hard valves, whose converged step depends on the path, and
// ChamberSphere's case, which the tolerance leaves to the predictor): Newton then follows
// svZeroDSolver's exactly (this predictor, a fresh Jacobian at every iterate).
void predict_constant_y(int n, double gamma, double am, const double* __restrict y,
                        const double* __restrict yd, double* __restrict y1, double* __restrict yd1,
                        double* __restrict yd_am, double* __restrict y_af) {
  const double c = (gamma - 1.0) / gamma;
  for (int i = 0; i < n; ++i) {
    y1[i] = y[i];
    yd1[i] = c * yd[i];
    yd_am[i] = yd[i] + am * (yd1[i] - yd[i]);
    y_af[i] = y[i];
  }
}

// Whether no entry is infinite or NaN, i.e. has all exponent bits set: adding the exponent's
// lowest bit to the exponent bits carries into the sign bit exactly then. Integer ANDs, adds and
// ORs vectorize (a floating-point sum to test would be one chain of dependent adds).
bool all_finite(int n, const double* __restrict d) {
  constexpr std::uint64_t kExponent = 0x7ff0000000000000ULL, kLowest = 0x0010000000000000ULL;
  std::uint64_t seen = 0;
  for (int i = 0; i < n; ++i) seen |= (std::bit_cast<std::uint64_t>(d[i]) & kExponent) + kLowest;
  return (seen >> 63) == 0;
}

// Appendix B.1 update ẏ += Δẏ, y += γΔt·Δẏ, and the α-level iterate with it.
void correct(int n, double dy_step, double am, double dyaf_step, const double* __restrict d,
             double* __restrict y1, double* __restrict yd1, double* __restrict yd_am,
             double* __restrict y_af) {
  for (int i = 0; i < n; ++i) {
    yd1[i] += d[i];
    y1[i] += dy_step * d[i];
    yd_am[i] += am * d[i];
    y_af[i] += dyaf_step * d[i];
  }
}

}  // namespace

SolveStatus GeneralizedAlpha::step(const double* params, double t_n, const EvalContext& ctx,
                                   Workspace& ws) const {
  int budget = kHalfStepBudget;
  return step_within(params, t_n, ctx, ws, budget);
}

SolveStatus GeneralizedAlpha::step_within(const double* params, double t_n, const EvalContext& ctx, Workspace& ws,
                                          int& budget) const {
  const int n = model_.num_variables();
  const double dt = settings_.dt;
  if (!model_.peer_newton_path())
    predict(n, dt, alpha_m_, alpha_f_, ws.y.data(), ws.ydot.data(), ws.y_next.data(),
            ws.ydot_next.data(), ws.z.data(), ws.z.data() + n);
  else
    predict_constant_y(n, gamma_, alpha_m_, ws.y.data(), ws.ydot.data(), ws.y_next.data(),
                       ws.ydot_next.data(), ws.z.data(), ws.z.data() + n);
  EvalContext at = ctx;
  at.t = t_n + alpha_f_ * dt;
  assemble_time(model_, params, at, ws);
  const SolveStatus status = newton(params, at, ws);
  if (status != SolveStatus::kNewtonDidNotConverge || settings_.halvings <= 0 || budget < 2) return status;
  budget -= 2;
  return two_half_steps(params, t_n, ctx, ws, budget);
}

// Where a steep valve switches within the step (ValveTanh's Steepness 1e4/mmHg switches within
// 1e-4 mmHg), Newton from the predictor can cycle between two iterates and never converge: the
// step is taken as two steps of Δt/2, each halved again if it fails, down to Δt/2^halvings and
// at most kHalfStepBudget half steps in all (a step fails fast where no step size helps).
// ws's factorization is then of the half step's K: marked stale, the next step and tangent()
// refactor; tangent() then linearizes one full step at the second half's state (an
// approximation the shooting's chord and Anderson iterations absorb). On failure ws may hold
// the first half step's state.
SolveStatus GeneralizedAlpha::two_half_steps(const double* params, double t_n, const EvalContext& ctx,
                                             Workspace& ws, int& budget) const {
  IntegratorSettings half = settings_;
  half.dt *= 0.5;
  half.halvings -= 1;
  const GeneralizedAlpha h(model_, half);
  ws.factor_current = false;
  SolveStatus status = h.step_within(params, t_n, ctx, ws, budget);
  if (status == SolveStatus::kOk) status = h.step_within(params, t_n + half.dt, ctx, ws, budget);
  ws.factor_current = ws.factor_fresh = false;
  if (status == SolveStatus::kOk) {
    --ws.counters.steps;  // two half steps, one step
    ++ws.counters.halved_steps;
  }
  return status;
}

void GeneralizedAlpha::close_valves(Workspace& ws) const {
  const int n = model_.num_variables();
  double* y_af = ws.z.data() + n;
  int closed[8];
  for (const int i : model_.hard_valve_elements()) {
    const auto& vars = model_.element(i).variables();
    for (std::size_t k = 0; k < vars.size(); ++k) ws.local_y[k] = y_af[vars[k]];
    const int count = model_.element(i).closed_flows(ws.local_y.data(), closed);
    for (int k = 0; k < count; ++k) {
      const int v = vars[static_cast<std::size_t>(closed[k])];
      ws.y_next[static_cast<std::size_t>(v)] = 0.0;  // y_af = yₙ + α_f·(y − yₙ) at y = 0
      y_af[v] = (1.0 - alpha_f_) * ws.y[static_cast<std::size_t>(v)];
    }
  }
}

// Newton on the step's α-level iterate (ws.z, ws.y_next, ws.ydot_next hold the predictor).
SolveStatus GeneralizedAlpha::newton(const double* params, const EvalContext& at, Workspace& ws) const {
  const int n = model_.num_variables();
  const double dt = settings_.dt;
  double* y1 = ws.y_next.data();
  double* yd1 = ws.ydot_next.data();
  double* yd_am = ws.z.data();
  double* y_af = ws.z.data() + n;
  const bool nonlinear = !ws.nonlinear.empty();
  const bool peer_path = model_.peer_newton_path();  // a fresh Jacobian at each iterate
  const bool hard_valves = !model_.hard_valve_elements().empty();
  // Stenosis terms alone: the residual after a correction from K_f·d = r (assembly.hpp).
  const bool stenosis_only = nonlinear && ws.nonlinear_other.empty() && !hard_valves && !peer_path;
  const double dy_step = gamma_ * dt, dyaf_step = alpha_f_ * gamma_ * dt;
  bool d_finite = true;  // every entry of the last correction
  bool fresh = false;  // refactored in this step: exact Newton from then on
  double res_chord = 0.0;  // max|r| before the last correction, if that was a chord step
  for (int k = 0; k < settings_.maximum_nonlinear_iterations; ++k) {
    // After a correction only the nonlinear rows can be off (assembly.hpp), unless the
    // correction itself was not finite.
    double res = std::numeric_limits<double>::quiet_NaN();
    if (k > 0 && stenosis_only) {
      if (d_finite) res = assemble_stenosis_residual(ws.z.data(), n, ws.correction.data(), ws);
    } else {
      if (nonlinear) assemble_solution(model_, params, y_af, yd_am, at, ws);
      if (k == 0)
        res = assemble_residual(model_, ws.z.data(), ws);
      else if (d_finite)
        res = assemble_nonlinear_residual(ws.z.data(), ws);
    }
    if (std::isnan(res) || std::isinf(res)) return SolveStatus::kNonFinite;
    if (res_chord > 0.0) ws.chord_rate = res / res_chord;
    if (res < settings_.absolute_tolerance) {
      std::copy(y1, y1 + n, ws.y.begin());
      std::copy(yd1, yd1 + n, ws.ydot.begin());
      ws.factor_fresh = fresh;
      ++ws.counters.steps;
      return SolveStatus::kOk;
    }
    if (k + 1 == settings_.maximum_nonlinear_iterations) break;
    // The first correction reuses the last factorization (K changes little between steps).
    const bool chord = k > 0 && nonlinear && !fresh && ws.factor_current && settings_.chord &&
                       !peer_path && ws.chord_rate * res < 0.5 * settings_.absolute_tolerance;
    res_chord = chord ? res : 0.0;
    if (!ws.factor_current || peer_path || (nonlinear && k > 0 && !chord)) {
      if (!refactor(ws)) return SolveStatus::kSingularMatrix;
      fresh = true;
    }
    ++ws.counters.newton_iterations;
    if (!ws.lu.solve(ws.r.data())) return SolveStatus::kSingularMatrix;
    if (hard_valves) close_valves(ws);
    if (stenosis_only) std::swap(ws.r, ws.correction);  // r is formed anew from d
    const double* d = stenosis_only ? ws.correction.data() : ws.r.data();
    d_finite = all_finite(n, d);
    correct(n, dy_step, alpha_m_, dyaf_step, d, y1, yd1, yd_am, y_af);
  }
  return SolveStatus::kNewtonDidNotConverge;
}

namespace {

// rhs = −[J_y·u + J_ẏ·w_ẏ] with u = δyₙ + cu·δẏₙ, w_ẏ = cw·δẏₙ, row-major n×m: the rows of
// [E F] (ws.M_rows) times w = [w_ẏ; u], then ∂c/∂y, ∂c/∂ẏ on the nonlinear
// elements' entries. The column count is a template parameter for the counts shooting uses
// (one per RCR outlet), so the inner loops unroll; M = 0 reads it from m.
template <int M>
void tangent_rhs(const Workspace& ws, int n, int m_runtime, const double* w, double* rhs) {
  const int m = M > 0 ? M : m_runtime;
  const auto um = static_cast<std::size_t>(m);
  const int* ptr = ws.M_rows.ptr.data();
  const int* col = ws.M_rows.col.data();
  const double* val = ws.M_rows.val.data();
  for (int i = 0; i < n; ++i) {
    double* out = rhs + static_cast<std::size_t>(i) * um;
    if constexpr (M > 0) {
      double acc[M] = {};
      for (int k = ptr[i]; k < ptr[i + 1]; ++k) {
        const double v = val[k];
        const double* wk = w + static_cast<std::size_t>(col[k]) * um;
        for (int c = 0; c < M; ++c) acc[c] += v * wk[c];
      }
      for (int c = 0; c < M; ++c) out[c] = -acc[c];
    } else {
      std::fill(out, out + m, 0.0);
      for (int k = ptr[i]; k < ptr[i + 1]; ++k) {
        const double v = val[k];
        const double* wk = w + static_cast<std::size_t>(col[k]) * um;
        for (int c = 0; c < m; ++c) out[c] -= v * wk[c];
      }
    }
  }
  const double* w_u = w + static_cast<std::size_t>(n) * um;
  for (const Workspace::Entry& e : ws.nonlinear_entries) {
    const double gy = ws.dc_dy[static_cast<std::size_t>(e.slot)];
    const double gyd = ws.dc_dydot[static_cast<std::size_t>(e.slot)];
    double* out = rhs + static_cast<std::size_t>(e.row) * um;
    const double* wu = w_u + static_cast<std::size_t>(e.col) * um;
    const double* wd = w + static_cast<std::size_t>(e.col) * um;
    for (int c = 0; c < (M > 0 ? M : m); ++c) out[c] -= gy * wu[c] + gyd * wd[c];
  }
}

}  // namespace

bool GeneralizedAlpha::tangent(Workspace& ws, int m, double* dy, double* dydot) const {
  const int n = model_.num_variables();
  const double dt = settings_.dt;
  const auto size = static_cast<std::size_t>(n) * static_cast<std::size_t>(m);
  if (ws.tangent_rhs.size() < size) ws.tangent_rhs.assign(size, 0.0);  // once per Workspace
  if (ws.tangent_w.size() < 2 * size) ws.tangent_w.assign(2 * size, 0.0);
  if (!ws.factor_fresh && !ws.nonlinear.empty() && !refactor(ws)) return false;
  ws.factor_fresh = true;
  double* rhs = ws.tangent_rhs.data();
  double* w = ws.tangent_w.data();
  const double cu = alpha_f_ * (1.0 - gamma_) * dt, cw = 1.0 - alpha_m_;
  for (std::size_t i = 0; i < size; ++i) {  // w = [cw·δẏₙ; δyₙ + cu·δẏₙ]
    w[i] = cw * dydot[i];
    w[size + i] = dy[i] + cu * dydot[i];
  }
  switch (m) {
    case 1: tangent_rhs<1>(ws, n, m, w, rhs); break;
    case 2: tangent_rhs<2>(ws, n, m, w, rhs); break;
    case 3: tangent_rhs<3>(ws, n, m, w, rhs); break;
    case 4: tangent_rhs<4>(ws, n, m, w, rhs); break;
    case 5: tangent_rhs<5>(ws, n, m, w, rhs); break;
    case 6: tangent_rhs<6>(ws, n, m, w, rhs); break;
    case 7: tangent_rhs<7>(ws, n, m, w, rhs); break;
    case 8: tangent_rhs<8>(ws, n, m, w, rhs); break;
    case 10: tangent_rhs<10>(ws, n, m, w, rhs); break;
    default: tangent_rhs<0>(ws, n, m, w, rhs); break;
  }
  if (!ws.lu.solve(rhs, m)) return false;
  ++ws.counters.tangent_steps;
  const double c1 = (1.0 - gamma_) * dt, c2 = gamma_ * dt;
  for (std::size_t i = 0; i < size; ++i) {
    dy[i] += c1 * dydot[i] + c2 * rhs[i];
    dydot[i] = rhs[i];
  }
  return true;
}

}  // namespace kessel::lpn
