#include "lpn/periodic.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>

#include "lpn/assembly.hpp"
#include "lpn/elements/rcr_bc.hpp"
#include "lpn/integrator.hpp"
#include "lpn/lanes.hpp"

namespace kessel::lpn {

namespace {

constexpr int kPlainCycles = 200;  // cycles allowed a model without RCR outlets
constexpr std::size_t kClosedLoopDepth = 3;  // Anderson depth on closed loops (measured, see header)


constexpr int kQuasiStaticIterations = 20;

// The Newton tolerance of steps whose state is not observed to the file's accuracy (the coarse
// grid of step 4, the defect rule's first cycle): kCoarseNewtonFactor times the file's, at
// most the transient cycle's, never below the file's.
double loose_newton_tolerance(const SimulationSettings& s, const PeriodicOptions& options) {
  return std::max(s.absolute_tolerance, std::min(s.absolute_tolerance * kCoarseNewtonFactor,
                                                 options.transient_tolerance));
}

// Relative change of the observables from one cycle to the next.
double observable_change(const std::vector<double>& previous, const double* out,
                         const std::vector<double>& scale) {
  double change = 0.0;
  for (std::size_t k = 0; k < scale.size(); ++k)
    change = std::max(change, std::fabs(out[k] - previous[k]) / std::max(scale[k], 1e-300));
  return change;
}

// The size each observable's errors are relative to: |its value|; for a value at a phase (kAt),
// which passes through 0 where a flow reverses, the largest |value| among its variable's phases.
// largest: scratch kept by the caller across cycles (no allocation per cycle).
void observable_scales(const std::vector<Observable>& observables, const double* out,
                       std::vector<double>& scale, std::vector<double>& largest) {
  const std::size_t n = observables.size();
  scale.resize(n);
  int top = -1;  // the largest variable observed at a phase
  for (std::size_t k = 0; k < n; ++k) {
    scale[k] = std::fabs(out[k]);
    if (observables[k].statistic == Statistic::kAt) top = std::max(top, observables[k].variable);
  }
  if (top < 0) return;
  largest.assign(static_cast<std::size_t>(top) + 1, 0.0);
  for (std::size_t k = 0; k < n; ++k)
    if (observables[k].statistic == Statistic::kAt) {
      double& m = largest[static_cast<std::size_t>(observables[k].variable)];
      m = std::max(m, scale[k]);
    }
  for (std::size_t k = 0; k < n; ++k)
    if (observables[k].statistic == Statistic::kAt) scale[k] = largest[static_cast<std::size_t>(observables[k].variable)];
}

// Periodicity defect of the observed variables over a cycle, relative to their observables:
// catches what the P_c estimate cannot see (vessel L–C ringing that outlives a cycle).
double observed_defect(const std::vector<Observable>& observables, const std::vector<double>& start,
                       const std::vector<double>& end, const std::vector<double>& scale) {
  double defect = 0.0;
  for (std::size_t k = 0; k < observables.size(); ++k) {
    const auto v = static_cast<std::size_t>(observables[k].variable);
    defect = std::max(defect, std::fabs(end[v] - start[v]) / std::max(scale[k], 1e-300));
  }
  return defect;
}

bool finite_values(const ObservableAccumulator& acc, std::size_t n, double* out) {
  if (!acc.values(out)) return false;
  for (std::size_t k = 0; k < n; ++k)
    if (!std::isfinite(out[k])) return false;
  return true;
}

// Two-grid transfer (header, step 4): in the coarse run's checked cycles, the states at the two
// coarse steps around the fine grid's time t_s of the cycle; once converged, the state at t_s by
// cubic Hermite interpolation (y from both ends' y and ẏ, ẏ as its derivative), and the coarse
// cycle-map Jacobian G. Packed as [valid, t_s, y (n), ẏ (n), G (m×m, column-major)].
struct Transfer {
  double t_s = 0.0;    // on [0, T)
  int fine_steps = 0;  // the fine grid's steps per cycle: the coarse run sets t_s from them
  std::vector<double> y_a, yd_a, y_b, yd_b, y_s, yd_s;
  double t_a = 0.0, h = 0.0;  // (y_a, ẏ_a) at t_a, (y_b, ẏ_b) at t_a + h
  bool have = false;
  Eigen::MatrixXd G;

  bool brackets(int phase, double dt) const { return dt * phase <= t_s && t_s < dt * (phase + 1); }
  void before(const Workspace& ws, double t) {
    y_a = ws.y;
    yd_a = ws.ydot;
    t_a = t;
  }
  void after(const Workspace& ws, double dt) {
    y_b = ws.y;
    yd_b = ws.ydot;
    h = dt;
    have = true;
  }
  void finish(const Eigen::MatrixXd& cycle_map) {  // cubic Hermite on [t_a, t_a + h]
    G = cycle_map;
    const double s = (t_s - t_a) / h, s2 = s * s, s3 = s2 * s;
    const double h00 = 2 * s3 - 3 * s2 + 1, h10 = s3 - 2 * s2 + s, h01 = 3 * s2 - 2 * s3, h11 = s3 - s2;
    const double d00 = (6 * s2 - 6 * s) / h, d10 = 3 * s2 - 4 * s + 1, d01 = -d00, d11 = 3 * s2 - 2 * s;
    y_s.resize(y_a.size());
    yd_s.resize(y_a.size());
    for (std::size_t i = 0; i < y_a.size(); ++i) {
      y_s[i] = h00 * y_a[i] + h10 * h * yd_a[i] + h01 * y_b[i] + h11 * h * yd_b[i];
      yd_s[i] = d00 * y_a[i] + d10 * yd_a[i] + d01 * y_b[i] + d11 * yd_b[i];
    }
  }
  void pack(bool valid, std::size_t n, int m, double* out) const {
    std::fill(out, out + 2 + 2 * n + static_cast<std::size_t>(m * m), 0.0);
    if (!valid) return;
    out[0] = 1.0;
    out[1] = t_s;
    std::copy(y_s.begin(), y_s.end(), out + 2);
    std::copy(yd_s.begin(), yd_s.end(), out + 2 + n);
    Eigen::Map<Eigen::MatrixXd>(out + 2 + 2 * n, m, m) = G;
  }
  bool unpack(const double* in, std::size_t n, int m) {
    if (in == nullptr || in[0] != 1.0) return false;
    t_s = in[1];
    y_s.assign(in + 2, in + 2 + n);
    yd_s.assign(in + 2 + n, in + 2 + 2 * n);
    G = Eigen::Map<const Eigen::MatrixXd>(in + 2 + 2 * n, m, m);
    return true;
  }
};

// Advances the state in ws step by step on the T-periodic clock (every input is T-periodic,
// so the clock wraps), from phase step `first`; records failures in result. A run of `count`
// steps is open(), step() for i = 1 … count (each after its step was taken), close(); run()
// takes them all; runs in lanes (ManySolves) take the steps of several at once.
struct CycleRunner {
  const GeneralizedAlpha& integrator;
  const double* params;
  EvalContext ctx;
  double dt;
  int steps;  // per cycle
  int first;  // phase (step index within the cycle) the run starts at
  PeriodicSummary& result;
  Transfer* transfer = nullptr;  // two-grid: records the bracket of transfer->t_s in checked cycles
  long done = 0;

  int phase() const { return static_cast<int>((first + done) % steps); }
  // Records the starting state into acc if given.
  void open(const Workspace& ws, ObservableAccumulator* acc) const {
    if (acc == nullptr) return;
    acc->reset();
    acc->set_start_phase(dt * phase());
    acc->record(0.0, ws.y.data(), ws.ydot.data());
  }
  // Whether the next step brackets the transfer time (its states before and after are kept).
  bool brackets(const ObservableAccumulator* acc) const {
    return acc != nullptr && transfer != nullptr && transfer->brackets(phase(), dt);
  }
  // After step i, taken with status st, of a run with m tangent columns: the tangents, the
  // count, the state (y, ẏ) into acc; false (recorded in result) if the step failed.
  bool after_step(SolveStatus st, int i, int m, const double* y, const double* ydot, Workspace& ws,
                  ObservableAccumulator* acc) {
    if (st == SolveStatus::kOk && m > 0 &&
        !integrator.tangent(ws, m, ws.S_y.data(), ws.S_ydot.data()))
      st = SolveStatus::kSingularMatrix;
    if (st != SolveStatus::kOk) {
      result.simulation.status = st;
      result.simulation.failed_at = dt * static_cast<double>(first + done);
      return false;
    }
    ++done;
    if (acc != nullptr) acc->record(dt * i, y, ydot);
    return true;
  }
  void close() { result.cycles = static_cast<int>((done + steps - 1) / steps); }

  // count steps; with m > 0 also propagates the m tangent columns ws.S_y, ws.S_ydot; records
  // every state (the starting one first) into acc if given.
  // with: another integrator for this run (the transient's looser Newton tolerance), or null.
  bool run(Workspace& ws, int count, ObservableAccumulator* acc, int m,
           const GeneralizedAlpha* with = nullptr) {
    open(ws, acc);
    return run_from(ws, 1, count, acc, m, with);
  }
  // Steps i0 … count of an opened run, then close().
  bool run_from(Workspace& ws, int i0, int count, ObservableAccumulator* acc, int m,
                const GeneralizedAlpha* with) {
    for (int i = i0; i <= count; ++i)
      if (!after_step(step(ws, acc, with), i, m, ws.y.data(), ws.ydot.data(), ws, acc))
        return false;
    close();
    return true;
  }
  // Takes the next step alone, the transfer's bracket kept.
  SolveStatus step(Workspace& ws, const ObservableAccumulator* acc, const GeneralizedAlpha* with) {
    const GeneralizedAlpha& stepper = with != nullptr ? *with : integrator;
    const bool bracket = brackets(acc);
    const int at = phase();
    if (bracket) transfer->before(ws, dt * at);
    const SolveStatus st = stepper.step(params, dt * at, ctx, ws);
    if (bracket && st == SolveStatus::kOk) transfer->after(ws, dt);
    return st;
  }
};

// What quietest_phase's answer depends on: the grid, the period, and what the time-dependent
// elements' stamp_time reads (Model::time_parameters, their state constants). A calibration of
// resistances and capacitances leaves it the same for every θ.
std::vector<double> quietest_inputs(const Model& model, const double* params,
                                    const EvalContext& unsteady, int steps, double dt,
                                    const Workspace& ws) {
  std::vector<double> key = {static_cast<double>(steps), dt, unsteady.period,
                             unsteady.steady ? 1.0 : 0.0};
  for (const int k : model.time_parameters()) key.push_back(params[k]);
  for (const int e : model.time_dependent_elements()) {
    const auto c = ws.state_constants.begin() + ws.state_offset[static_cast<std::size_t>(e)];
    key.insert(key.end(), c, c + model.element(e).num_state_constants());
  }
  return key;
}

int quietest_phase_of_changes(const std::vector<double>& change, int steps) {
  const int w = std::max(1, steps / 8);
  double window = 0.0;
  for (int i = 0; i < w; ++i) window += change[static_cast<std::size_t>(steps - w + i)];
  int best = 0;
  double best_window = window;
  for (int i = 0; i < steps; ++i) {  // window of the changes ending at phase i
    window += change[static_cast<std::size_t>((i + steps - 1) % steps)] -
              change[static_cast<std::size_t>((i + steps - 1 - w) % steps)];
    if (window < best_window) {
      best_window = window;
      best = i;
    }
  }
  return best;
}

// The phase step at which the inputs have been quietest: the end of the window of steps/8
// steps over which the time-dependent part of the residual, c(t), changes least (late
// diastole for an inflow waveform). A state started there in quasi-static equilibrium sets
// off almost no L–C ringing in the vessels. The workspace keeps the last answers with their
// inputs (quietest_inputs): a calibration's every evaluation asks the same of two grids.
int quietest_phase(const Model& model, const double* params, const EvalContext& unsteady,
                   int steps, double dt, Workspace& ws) {
  EvalContext at = unsteady;
  std::vector<double> key = quietest_inputs(model, params, unsteady, steps, dt, ws);
  for (const Workspace::QuietestPhase& q : ws.quietest) {
    if (q.model != &model || q.inputs != key) continue;
    at.t = 0.0;  // the same answer; c(t) left at t = 0 as the sweep leaves it
    assemble_time(model, params, at, ws);
    return q.phase;
  }
  std::vector<int> rows;  // the entries of c(t) that can change: the time-dependent elements'
  for (const int e : model.time_dependent_elements())
    for (int q = 0; q < model.element(e).num_equations(); ++q)
      rows.push_back(model.element(e).first_equation() + q);
  std::sort(rows.begin(), rows.end());  // ascending, as the sum over all entries ran
  std::vector<double> previous(rows.size()), change(static_cast<std::size_t>(steps));
  for (int i = 0; i <= steps; ++i) {
    at.t = dt * (i % steps);
    assemble_time(model, params, at, ws);
    double d = 0.0;
    for (std::size_t k = 0; k < rows.size(); ++k) {
      const double c = ws.c_time[static_cast<std::size_t>(rows[k])];
      d += std::fabs(c - previous[k]);
      previous[k] = c;
    }
    if (i > 0) change[static_cast<std::size_t>(i - 1)] = d;
  }
  const int phase = quietest_phase_of_changes(change, steps);
  if (ws.quietest.size() == Workspace::kQuietestKept) ws.quietest.erase(ws.quietest.begin());
  ws.quietest.push_back({&model, std::move(key), phase});
  return phase;
}

// Quasi-static state at ctx.t: the DC equations F·y + c(t) + c_s(y, 0) = 0 (ẏ = 0) with each
// RCR's capacitor equation replaced by P_c = its present value, solved by Newton; with it the
// directions S = ∂y/∂P_c (inflow held), so that perturbing P_c moves the vessels along instead
// of jolting them. Rates: Ṗ_c from the capacitor equations, E_cc·Ṗ_c = −(F·y + c)_c, and
// ẏ = S·Ṗ_c, ∂ẏ/∂P_c = S·∂Ṗ_c/∂P_c: without them the first step's y_{n+1} = yₙ + Δt·ẏₙ + …
// would shift P_c by (1−γ)Δt·Ṗ_c, an offset the shooting would take for a periodicity error.
// Writes ws.y, ws.ydot, ws.S_y, ws.S_ydot (n×m).
bool quasi_static_start(const Model& model, const double* params, const EvalContext& ctx,
                        const std::vector<int>& rcr, double tolerance, Workspace& ws) {
  const int n = model.num_variables(), m = static_cast<int>(rcr.size());
  const CscPattern& A = model.pattern();
  std::vector<int> rows(static_cast<std::size_t>(m)), pc(static_cast<std::size_t>(m)),
      which(static_cast<std::size_t>(n), -1);
  std::vector<double> target(static_cast<std::size_t>(m)), rate(static_cast<std::size_t>(m));
  for (int j = 0; j < m; ++j) {
    const Element& e = model.element(rcr[j]);
    rows[j] = e.first_equation() + 1;
    pc[j] = e.variables()[2];
    target[j] = ws.y[pc[j]];
    which[static_cast<std::size_t>(rows[j])] = j;
  }
  auto E_cc = [&](int j) { return ws.E[static_cast<std::size_t>(A.slot(rows[j], pc[j]))]; };
  assemble_time(model, params, ctx, ws);
  std::fill(ws.ydot.begin(), ws.ydot.end(), 0.0);
  std::vector<double> J(ws.K.size());
  NumericLu lu;
  bool converged = false;
  for (int it = 0; it < kQuasiStaticIterations && !converged; ++it) {
    assemble_solution(model, params, ws.y.data(), ws.ydot.data(), ctx, ws);
    if (std::isnan(assemble_residual(model, ws.y.data(), ws.ydot.data(), ws))) return false;
    double worst = 0.0;
    for (int i = 0; i < n; ++i)
      if (which[static_cast<std::size_t>(i)] < 0) worst = std::max(worst, std::fabs(ws.r[i]));
    for (int j = 0; j < m; ++j) {
      rate[j] = ws.r[rows[j]] / E_cc(j);
      ws.r[rows[j]] = target[j] - ws.y[pc[j]];
    }
    if (!std::isfinite(worst)) return false;
    converged = worst < tolerance && it > 0;
    for (std::size_t k = 0; k < J.size(); ++k)
      J[k] = which[static_cast<std::size_t>(A.row_index()[k])] >= 0 ? 0.0 : ws.F[k] + ws.dc_dy[k];
    for (int j = 0; j < m; ++j) J[static_cast<std::size_t>(A.slot(rows[j], pc[j]))] = 1.0;
    if (!lu.factor(A, model.symbolic_lu(), J.data())) return false;
    if (converged) break;
    if (!lu.solve(ws.r.data())) return false;
    for (int i = 0; i < n; ++i) ws.y[i] += ws.r[i];
  }
  if (!converged) return false;
  const auto nm = static_cast<std::size_t>(n) * static_cast<std::size_t>(m);
  ws.S_y.assign(nm, 0.0);
  ws.S_ydot.assign(nm, 0.0);
  for (int j = 0; j < m; ++j) ws.S_y[static_cast<std::size_t>(rows[j] * m + j)] = 1.0;
  if (!lu.solve(ws.S_y.data(), m)) return false;
  // D(i, j) = ∂Ṗ_c,i/∂P_c,j = −(J_y·S)_{row i, j} / E_cc,i on the capacitor rows.
  Eigen::MatrixXd D = Eigen::MatrixXd::Zero(m, m);
  for (int col = 0; col < n; ++col)
    for (int k = A.col_ptr()[col]; k < A.col_ptr()[col + 1]; ++k) {
      const int i = which[static_cast<std::size_t>(A.row_index()[k])];
      if (i < 0) continue;
      for (int j = 0; j < m; ++j)
        D(i, j) -= (ws.F[k] + ws.dc_dy[k]) * ws.S_y[static_cast<std::size_t>(col * m + j)];
    }
  for (int i = 0; i < m; ++i) D.row(i) /= E_cc(i);
  for (int v = 0; v < n; ++v)
    for (int i = 0; i < m; ++i) {
      const double s_vi = ws.S_y[static_cast<std::size_t>(v * m + i)];
      ws.ydot[v] += s_vi * rate[i];
      for (int j = 0; j < m; ++j) ws.S_ydot[static_cast<std::size_t>(v * m + j)] += s_vi * D(i, j);
    }
  return true;
}

}  // namespace

std::vector<int> capacitor_pressures(const Model& model) {
  std::vector<int> out;
  for (int i = 0; i < model.num_elements(); ++i)
    if (dynamic_cast<const RcrBC*>(&model.element(i)) != nullptr)
      out.push_back(model.element(i).variables()[2]);
  return out;
}

namespace {

bool has_boundary_conditions(const Model& model) {
  for (int i = 0; i < model.num_elements(); ++i)
    if (model.category(i) == Category::kBoundaryCondition) return true;
  return false;
}

// The volume V_c of every heart chamber of a closed loop (no boundary conditions); none if the
// model is open.
std::vector<int> closed_loop_volumes(const Model& model) {
  return has_boundary_conditions(model) ? std::vector<int>{} : chamber_volumes(model);
}

}  // namespace

std::vector<int> slow_states(const Model& model) {
  // Hard valves zero their closed flows after each Newton solve, which the tangent steps do not
  // follow: such models are not shot on (a closed one is Anderson-accelerated, an open one cycles).
  if (!model.hard_valve_elements().empty()) return {};
  std::vector<int> out = capacitor_pressures(model);
  return out.empty() && has_boundary_conditions(model) ? chamber_volumes(model) : out;
}

namespace {

// Newton shooting on the k slow states P_c over the window [t₁, t₁ + T] (header, step 2): the
// cycle map's Jacobian G and the correction directions M = S·A⁻¹ (rows of y, then of ẏ), from the
// window's own tangents; after a two-grid transfer, the coarse G alone.
struct Shooting {
  const std::vector<int>& slow;
  std::size_t n;
  int m;
  Eigen::MatrixXd G;
  Eigen::PartialPivLU<Eigen::MatrixXd> lu_G;
  std::vector<double> M, p_start;
  Eigen::VectorXd delta;

  Shooting(const std::vector<int>& slow_states, std::size_t unknowns, int k)
      : slow(slow_states), n(unknowns), m(k), G(k, k), M(2 * unknowns * k), p_start(slow_states.size()),
        delta(k) {}
  std::size_t nm() const { return n * static_cast<std::size_t>(m); }

  void mark_start(const Workspace& ws) {
    for (std::size_t j = 0; j < slow.size(); ++j) p_start[j] = ws.y[slow[j]];
  }
  // G = S_c(t₁+T)·A⁻¹ with A = S_c(t₁), the slow rows of the tangents; M = S(t₁+T)·A⁻¹.
  void from_tangents(const Eigen::MatrixXd& A, const Workspace& ws) {
    const Eigen::MatrixXd A_inv = A.inverse();
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < m; ++j) G(i, j) = ws.S_y[static_cast<std::size_t>(slow[i] * m + j)];
    G = G * A_inv;
    const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>
        S_y(ws.S_y.data(), static_cast<Eigen::Index>(n), m), S_yd(ws.S_ydot.data(), static_cast<Eigen::Index>(n), m);
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> M_y(
        M.data(), static_cast<Eigen::Index>(n), m),
        M_yd(M.data() + nm(), static_cast<Eigen::Index>(n), m);
    M_y.noalias() = S_y * A_inv;
    M_yd.noalias() = S_yd * A_inv;
    lu_G.compute(Eigen::MatrixXd::Identity(m, m) - G);
  }
  void from_cycle_map(const Eigen::MatrixXd& cycle_map) {  // error estimate only: no M
    G = cycle_map;
    lu_G.compute(Eigen::MatrixXd::Identity(m, m) - G);
  }
  // δ = (I − G)⁻¹·(P_c(end) − P_c(start)); x ← x + M·δ if apply; returns max |δ_j|/|P_c,j|.
  double shoot(bool apply, Workspace& ws) {
    for (int j = 0; j < m; ++j) delta(j) = ws.y[slow[j]] - p_start[j];
    delta = lu_G.solve(delta);
    if (!delta.allFinite()) return std::numeric_limits<double>::quiet_NaN();  // std::max drops NaN
    double worst = 0.0;
    for (int j = 0; j < m; ++j)
      worst = std::max(worst, std::fabs(delta(j)) / std::max(std::fabs(ws.y[slow[j]]), 1e-300));
    if (!apply || !std::isfinite(worst)) return worst;
    const std::size_t k = static_cast<std::size_t>(m);
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t j = 0; j < k; ++j) {
        ws.y[i] += M[i * k + j] * delta(static_cast<Eigen::Index>(j));
        ws.ydot[i] += M[nm() + i * k + j] * delta(static_cast<Eigen::Index>(j));
      }
    return worst;
  }
};

// Anderson acceleration (type II, depth D) of a fixed-point iteration x ← g(x) over cycles.
// f = g(x) − x is taken on a few variables: the first `self_scaled` scaled by their own size
// (the P_c, a chamber's volume), the others by the observables' scales; the mixing is applied
// to the whole state (y, ẏ). A mix of states of the same blood volume keeps that volume, so on
// a closed loop the iterates stay on the volume-conserving subspace.
//  - After a chord step (RCR outlets, D = 1): a slow mode the P_c shooting does not hold (vessel
//    capacitors behind large outlet resistances) makes the chord converge only linearly; one
//    secant step along the last two iterates removes its dominant part.
//  - On a closed loop (nothing to shoot on, D = kClosedLoopDepth): the blood volume settles
//    slowly between the compartments; the secant steps over the last cycles extrapolate it.
struct Anderson {
  std::vector<int> vars;
  std::size_t self_scaled, depth;
  std::vector<double> g, g_prev, f, f_prev;  // g(x_k), g(x_{k−1}) (y then ẏ), f_k, f_{k−1}
  std::vector<std::vector<double>> dG, dF;  // the last ≤ D differences, newest last
  bool have_prev = false;

  Anderson(std::vector<int> scaled_vars, const std::vector<Observable>& observables, std::size_t d)
      : vars(std::move(scaled_vars)), self_scaled(vars.size()), depth(d) {
    for (const auto& o : observables) vars.push_back(o.variable);
  }
  // ws holds g(x_k); x0 is x_k. Replaces ws by the accelerated iterate.
  void step(const std::vector<double>& x0, const std::vector<double>& scale, Workspace& ws) {
    const std::size_t n = ws.y.size(), k = vars.size();
    f.resize(k);
    for (std::size_t i = 0; i < k; ++i) {
      const auto v = static_cast<std::size_t>(vars[i]);
      const double s = i < self_scaled ? std::fabs(ws.y[v]) : scale[i - self_scaled];
      f[i] = (ws.y[v] - x0[v]) / std::max(s, 1e-300);
    }
    g.resize(2 * n);
    std::copy(ws.y.begin(), ws.y.end(), g.begin());
    std::copy(ws.ydot.begin(), ws.ydot.end(), g.begin() + static_cast<std::ptrdiff_t>(n));
    if (have_prev) push_differences(n, k);
    if (have_prev && mixing_allowed()) mix(n, k, ws);
    g_prev.swap(g);
    f_prev = f;
    have_prev = true;
  }
 private:
  void push_differences(std::size_t n, std::size_t k) {
    if (dF.size() == depth) {
      dF.erase(dF.begin());
      dG.erase(dG.begin());
    }
    dF.emplace_back(k);
    dG.emplace_back(2 * n);
    for (std::size_t i = 0; i < k; ++i) dF.back()[i] = f[i] - f_prev[i];
    for (std::size_t i = 0; i < 2 * n; ++i) dG.back()[i] = g[i] - g_prev[i];
  }
  // Not once the residual has fallen tenfold in a cycle (the iteration converges fast alone).
  bool mixing_allowed() const {
    double ff = 0.0, fp = 0.0;
    for (std::size_t i = 0; i < f.size(); ++i) {
      ff += f[i] * f[i];
      fp += f_prev[i] * f_prev[i];
    }
    return ff > 0.01 * fp;
  }
  // γ = argmin ‖f − ΔF·γ‖ (normal equations), x ← g − ΔG·γ; skipped if |γ| is large or not
  // finite, and then the history is dropped (nearly collinear differences would block later mixes).
  void mix(std::size_t n, std::size_t k, Workspace& ws) {
    const auto d = static_cast<Eigen::Index>(dF.size());
    Eigen::MatrixXd A(d, d);
    Eigen::VectorXd b(d);
    for (Eigen::Index a = 0; a < d; ++a) {
      const auto& fa = dF[static_cast<std::size_t>(a)];
      double num = 0.0;
      for (std::size_t i = 0; i < k; ++i) num += f[i] * fa[i];
      b(a) = num;
      for (Eigen::Index c = 0; c <= a; ++c) {
        const auto& fc = dF[static_cast<std::size_t>(c)];
        double den = 0.0;
        for (std::size_t i = 0; i < k; ++i) den += fa[i] * fc[i];
        A(a, c) = A(c, a) = den;
      }
    }
    const Eigen::VectorXd gamma = A.ldlt().solve(b);
    if (!gamma.allFinite() || gamma.cwiseAbs().maxCoeff() > 10.0) {
      if (depth > 1) {
        dF.clear();
        dG.clear();
      }
      return;
    }
    for (Eigen::Index a = 0; a < d; ++a) {
      const auto& ga = dG[static_cast<std::size_t>(a)];
      for (std::size_t i = 0; i < n; ++i) {
        ws.y[i] -= gamma(a) * ga[i];
        ws.ydot[i] -= gamma(a) * ga[n + i];
      }
    }
  }
};

PeriodicSummary periodic_solve(const Model& model, const SimulationSettings& s,
                               const double* params, const PeriodicOptions& options,
                               const std::vector<Observable>& observables, Workspace& ws,
                               double* out, Transfer* capture, const Transfer* from);

// The periodic solve (header, steps 1–3) as the runs of cycles it asks for, with its own work
// between them: start() and resume(the run's success) each return the next run to take, or
// done. Two-grid (step 4): `capture` (coarse run) records the state at capture->t_s in the
// converged checked cycle; `from` (fine run) starts there instead of steps 1–2, with the coarse
// G for the error estimate and no chord step.
class PeriodicRun {
 public:
  struct Request {
    bool done = false;  // the solve is over: result
    int count = 0;      // steps of the run
    ObservableAccumulator* acc = nullptr;
    int m = 0;                               // tangent columns
    const GeneralizedAlpha* with = nullptr;  // the integrator, if not the run's own
  };
  PeriodicRun(const Model& model, const SimulationSettings& s, const double* params,
              const PeriodicOptions& options, const std::vector<Observable>& observables,
              Workspace& ws, double* out, Transfer* capture, const Transfer* from)
      : model_(model),
        s_(s),
        params_(params),
        options_(options),
        observables_(observables),
        ws_(ws),
        out_(out),
        capture_(capture),
        from_(from),
        steps_(s.number_of_time_pts_per_cardiac_cycle - 1),
        dt_(s.cardiac_period / steps_),
        integrator_(model,
                    {s.rho_infty, dt_, s.absolute_tolerance, s.maximum_nonlinear_iterations}),
        transient_(model,
                   {s.rho_infty, dt_, std::max(s.absolute_tolerance, options.transient_tolerance),
                    s.maximum_nonlinear_iterations}),
        // Its first cycle, from the steady pre-run or the file's initial state, is never checked
        // (defect rule below): the looser Newton tolerance (8 % less time per 0080_0001
        // evaluation, its observables unchanged to 3e-14).
        first_cycle_(model, {s.rho_infty, dt_, loose_newton_tolerance(s, options),
                             s.maximum_nonlinear_iterations}),
        // Plain cycling (no shooting: a reference) on an open chamber model keeps the rule of
        // chamber models without RCR outlets, the change of the observables per cycle; the RCR
        // rule's bound λ ≤ 0.95 per cycle does not hold for a chamber's filling.
        slow_(options.shooting ? slow_states(model) : capacitor_pressures(model)),
        m_(options.shooting ? static_cast<int>(slow_.size()) : 0),
        n_(ws.y.size()),
        acc_(observables, s.cardiac_period),
        runner_{integrator_, params, unsteady(), dt_, steps_, 0, result, capture},
        shooting_(slow_, n_, m_),
        volumes_(closed_loop_volumes(model)),
        anderson_(m_ > 0 ? slow_ : volumes_, observables, m_ > 0 ? 1 : kClosedLoopDepth) {}
  PeriodicRun(const PeriodicRun&) = delete;
  PeriodicRun& operator=(const PeriodicRun&) = delete;

  Request start();
  Request resume(bool ok);
  bool run(const Request& r) { return runner_.run(ws_, r.count, r.acc, r.m, r.with); }
  CycleRunner& runner() { return runner_; }
  const GeneralizedAlpha& stepper(const Request& r) const {
    return r.with != nullptr ? *r.with : integrator_;
  }
  PeriodicSummary result;

 private:
  EvalContext unsteady() const { return {0.0, false, s_.cardiac_period, nullptr}; }
  Request fail(SolveStatus status) {
    result.simulation.status = status;
    return {true};
  }
  Request initial_runs();
  Request after_window();
  Request next_cycle();
  Request check_cycle();

  enum class Stage { kTransient, kSettle, kWindow, kCycle };
  const Model& model_;
  const SimulationSettings& s_;
  const double* params_;
  const PeriodicOptions& options_;
  const std::vector<Observable>& observables_;
  Workspace& ws_;
  double* out_;
  Transfer* capture_;
  const Transfer* from_;
  int steps_;
  double dt_;
  GeneralizedAlpha integrator_, transient_, first_cycle_;
  std::vector<int> slow_;
  int m_;
  std::size_t n_;
  ObservableAccumulator acc_;
  CycleRunner runner_;
  Shooting shooting_;
  std::vector<int> volumes_;
  Anderson anderson_;
  Stage stage_ = Stage::kCycle;
  Eigen::MatrixXd A_;  // slow rows of the tangents at the window start
  std::vector<double> previous_, y0_, scale_, largest_;
  bool defect_rule_ = false;
  int restart_after_ = -1, max_cycles_ = 0;
};

PeriodicRun::Request PeriodicRun::start() {
  result.simulation = initialize_state(model_, s_, params_, ws_);
  if (result.simulation.status != SolveStatus::kOk) return {true};
  const EvalContext unsteady = this->unsteady();
  integrator_.begin(params_, unsteady, ws_);
  // t_s: the fine grid's quietest phase (a state taken there carries the least L–C ringing into
  // the fine run), with this θ's state constants.
  if (capture_ != nullptr) {
    const double fine_dt = s_.cardiac_period / capture_->fine_steps;
    capture_->t_s =
        fine_dt * quietest_phase(model_, params_, unsteady, capture_->fine_steps, fine_dt, ws_);
  }
  std::vector<int> rcr;
  for (int i = 0; i < model_.num_elements(); ++i)
    if (dynamic_cast<const RcrBC*>(&model_.element(i)) != nullptr) rcr.push_back(i);
  int first = 0;
  if (from_ != nullptr) {
    first = static_cast<int>(std::lround(from_->t_s / dt_)) % steps_;
    ws_.y = from_->y_s;
    ws_.ydot = from_->yd_s;
  } else if (m_ > 0 && !rcr.empty()) {
    first = quietest_phase(model_, params_, unsteady, steps_, dt_, ws_);
    EvalContext at = unsteady;
    at.t = dt_ * first;
    if (!quasi_static_start(model_, params_, at, rcr, s_.absolute_tolerance, ws_))
      return fail(SolveStatus::kNewtonDidNotConverge);
  } else if (m_ > 0) {  // chamber volumes: from the initial state, each volume's unit direction
    const auto nm = n_ * static_cast<std::size_t>(m_);
    ws_.S_y.assign(nm, 0.0);
    ws_.S_ydot.assign(nm, 0.0);
    for (int j = 0; j < m_; ++j) ws_.S_y[static_cast<std::size_t>(slow_[j] * m_ + j)] = 1.0;
  }
  runner_.first = first;
  return initial_runs();
}

// Before the checked cycles: after a transfer, one unchecked cycle shakes off its fast error;
// cold, the tangents over offset·T to settle, then the shooting window.
PeriodicRun::Request PeriodicRun::initial_runs() {
  if (from_ != nullptr && m_ > 0) {
    shooting_.from_cycle_map(from_->G);
    stage_ = Stage::kTransient;
    return {false, steps_, nullptr, 0, &transient_};
  }
  if (m_ > 0) {
    stage_ = Stage::kSettle;
    return {false, static_cast<int>(std::lround(options_.offset * steps_)), nullptr, m_};
  }
  return after_window();
}

PeriodicRun::Request PeriodicRun::resume(bool ok) {
  if (!ok) return {true};
  switch (stage_) {
    case Stage::kTransient:
      return after_window();
    case Stage::kSettle:
      A_.resize(m_, m_);
      for (int i = 0; i < m_; ++i)
        for (int j = 0; j < m_; ++j)
          A_(i, j) = ws_.S_y[static_cast<std::size_t>(slow_[i] * m_ + j)];
      shooting_.mark_start(ws_);
      stage_ = Stage::kWindow;
      return {false, steps_, nullptr, m_};
    case Stage::kWindow:
      shooting_.from_tangents(A_, ws_);
      if (!std::isfinite(shooting_.shoot(true, ws_))) return fail(SolveStatus::kNonFinite);
      return after_window();
    case Stage::kCycle:
      return check_cycle();
  }
  return {true};
}

PeriodicRun::Request PeriodicRun::after_window() {
  result.transferred = from_ != nullptr;
  previous_.assign(observables_.size(), 0.0);
  y0_.assign(n_, 0.0);
  scale_.assign(observables_.size(), 0.0);
  // Nothing slow to shoot on or to wait for: an open model of vessels and boundary conditions
  // alone (no RCR outlet, heart chamber or hard valve), whose every mode decays within a cycle or
  // two, stops on one cycle's periodicity defect. A chamber's filling changes only ~3e-4 of its
  // distance per cycle; there the change between cycles' observables stays the rule.
  defect_rule_ = slow_.empty() && volumes_.empty() && chamber_volumes(model_).empty() &&
                 model_.hard_valve_elements().empty();
  restart_after_ = from_ != nullptr ? options_.transfer_cycles : -1;
  // Nothing to shoot on (no RCR outlets; a closed loop through heart chambers): cycling, on a
  // closed loop Anderson-accelerated, up to kPlainCycles.
  max_cycles_ = slow_.empty() ? std::max(options_.max_cycles, kPlainCycles) : options_.max_cycles;
  return next_cycle();
}

PeriodicRun::Request PeriodicRun::next_cycle() {
  if (result.cycles >= max_cycles_) return fail(SolveStatus::kNoPeriodicState);
  shooting_.mark_start(ws_);
  y0_ = ws_.y;
  const bool unchecked = defect_rule_ && result.cycles == 0;
  stage_ = Stage::kCycle;
  return {false, steps_, &acc_, 0, unchecked ? &first_cycle_ : nullptr};
}

// The error estimate of the cycle just run: done if converged (or restarted cold when a
// transfer was too far off), else the chord step and Anderson's mix, and the next cycle.
PeriodicRun::Request PeriodicRun::check_cycle() {
  const std::size_t n_obs = observables_.size();
  if (!finite_values(acc_, n_obs, out_)) return fail(SolveStatus::kNonFinite);
  observable_scales(observables_, out_, scale_, largest_);
  double predicted = INFINITY;
  if (m_ > 0) {
    predicted =
        std::max(shooting_.shoot(false, ws_), observed_defect(observables_, y0_, ws_.y, scale_));
    if (!std::isfinite(predicted)) return fail(SolveStatus::kNonFinite);
  } else if (!slow_.empty()) {  // plain cycling, assuming the slow decay λ ≤ 0.95 per cycle
    predicted = 0.0;
    for (int v : slow_) {
      if (!std::isfinite(ws_.y[v])) return fail(SolveStatus::kNonFinite);
      predicted = std::max(predicted, std::fabs(ws_.y[v] - y0_[v]) /
                                          std::max(std::fabs(ws_.y[v]), 1e-300) / (1.0 - 0.95));
    }
  } else if (defect_rule_) {
    // The cycle's periodicity defect, from the second cycle on (the first runs from the steady
    // pre-run; the change between two cycles' observables would need a third).
    if (result.cycles > 1) predicted = observed_defect(observables_, y0_, ws_.y, scale_);
  } else {
    // On a closed loop the cycles start from mixed states: their change between cycles is
    // the step of the iteration, not its residual, so the periodicity defect is checked too.
    if (result.cycles > 1) predicted = observable_change(previous_, out_, scale_);
    if (!volumes_.empty())
      predicted = std::max(predicted, observed_defect(observables_, y0_, ws_.y, scale_));
    previous_.assign(out_, out_ + n_obs);
  }
  result.predicted_error = predicted;
  if (predicted < options_.tolerance) {
    result.converged = true;
    if (capture_ != nullptr && capture_->have) capture_->finish(shooting_.G);
    return {true};
  }
  if (restart_after_ >= 0 && result.cycles >= restart_after_) {  // too far off: start cold
    result =
        periodic_solve(model_, s_, params_, options_, observables_, ws_, out_, capture_, nullptr);
    result.transfer_failed = from_ != nullptr;
    return {true};
  }
  if (m_ > 0) {
    if (from_ == nullptr) shooting_.shoot(true, ws_);  // chord step: the window's G and M
    anderson_.step(y0_, scale_, ws_);
  } else if (!volumes_.empty() && options_.shooting) {
    anderson_.step(y0_, scale_, ws_);
  }
  return next_cycle();
}

PeriodicSummary periodic_solve(const Model& model, const SimulationSettings& s,
                               const double* params, const PeriodicOptions& options,
                               const std::vector<Observable>& observables, Workspace& ws,
                               double* out, Transfer* capture, const Transfer* from) {
  PeriodicRun solve(model, s, params, options, observables, ws, out, capture, from);
  for (PeriodicRun::Request r = solve.start(); !r.done; r = solve.resume(solve.run(r))) {
  }
  return solve.result;
}

// A group of W solves' plain runs as run_lanes' client.
class CycleLanes final : public LaneClient {
 public:
  PeriodicRun* run[Lanes::W];
  const PeriodicRun::Request* req[Lanes::W];
  Workspace* ws[Lanes::W];
  double next_time(int l) override {
    const CycleRunner& c = run[l]->runner();
    return c.dt * c.phase();
  }
  bool alone_only(int l) override { return run[l]->runner().brackets(req[l]->acc); }
  bool wants_states(int l) override { return req[l]->acc != nullptr; }
  SolveStatus step_alone(int l) override {
    return run[l]->runner().step(*ws[l], req[l]->acc, req[l]->with);
  }
  bool after_step(int l, int i, SolveStatus st, const double* y, const double* ydot) override {
    return run[l]->runner().after_step(st, i, 0, y, ydot, *ws[l], req[l]->acc);
  }
};

// Solves whose next runs can share lanes: a plain run of the same length and integrator
// settings, taken from the same step, on the same pivot order.
struct LaneGroupKey {
  std::uint64_t order;
  int count, begun;
  double dt, tolerance;
  bool observed;
  auto operator<=>(const LaneGroupKey&) const = default;
};

// periodic_solve for every run, their plain runs in lanes where four share a LaneGroupKey. A run
// whose workspace has no factorization of its phase yet takes its first step alone (its pivot
// order is then known).
class ManySolves {
 public:
  ManySolves(const Model& model, std::vector<std::unique_ptr<PeriodicRun>>& runs,
             Workspace* const* ws)
      : model_(model), runs_(runs), ws_(ws), req_(runs.size()), begun_(runs.size(), 0) {}
  LaneSteps solve() {
    for (std::size_t i = 0; i < runs_.size(); ++i) req_[i] = runs_[i]->start();
    while (true) {
      std::map<LaneGroupKey, std::vector<std::size_t>> groups;
      for (std::size_t i = 0; i < runs_.size(); ++i) {
        while (!req_[i].done && !laneable(i)) finish_alone(i);
        if (req_[i].done || (begun_[i] == 0 && !probe(i))) continue;
        const GeneralizedAlpha& g = runs_[i]->stepper(req_[i]);
        groups[{Lanes::order_key(*ws_[i]), req_[i].count, begun_[i], g.settings().dt,
                g.settings().absolute_tolerance, req_[i].acc != nullptr}]
            .push_back(i);
      }
      if (groups.empty()) return count_;
      for (const auto& [key, members] : groups) {
        std::size_t k = 0;
        for (; k + Lanes::W <= members.size(); k += Lanes::W) in_lanes(&members[k]);
        for (; k < members.size(); ++k) finish_alone(members[k]);
      }
    }
  }

 private:
  bool laneable(std::size_t i) const {
    return req_[i].m == 0 && req_[i].count > 1 && Lanes::supports(model_, *ws_[i]);
  }
  // The run's first step alone where no factorization of this phase exists; false: it ended.
  bool probe(std::size_t i) {
    if (ws_[i]->lu.has_factor()) return true;
    CycleRunner& c = runs_[i]->runner();
    c.open(*ws_[i], req_[i].acc);
    begun_[i] = 1;
    const SolveStatus st = c.step(*ws_[i], req_[i].acc, req_[i].with);
    if (c.after_step(st, 1, 0, ws_[i]->y.data(), ws_[i]->ydot.data(), *ws_[i], req_[i].acc))
      return true;
    begun_[i] = 0;
    req_[i] = runs_[i]->resume(false);
    return false;
  }
  void finish_alone(std::size_t i) {
    const PeriodicRun::Request& r = req_[i];
    CycleRunner& c = runs_[i]->runner();
    const bool ok = begun_[i] == 0
                        ? runs_[i]->run(r)
                        : c.run_from(*ws_[i], begun_[i] + 1, r.count, r.acc, r.m, r.with);
    begun_[i] = 0;
    req_[i] = runs_[i]->resume(ok);
  }
  void in_lanes(const std::size_t* group) {
    CycleLanes client;
    const double* params[Lanes::W];
    Workspace* ws[Lanes::W];
    bool alive[Lanes::W];
    for (int l = 0; l < Lanes::W; ++l) {
      const std::size_t i = group[l];
      client.run[l] = runs_[i].get();
      client.req[l] = &req_[i];
      client.ws[l] = ws[l] = ws_[i];
      params[l] = runs_[i]->runner().params;
      alive[l] = true;
      if (begun_[i] == 0) runs_[i]->runner().open(*ws_[i], req_[i].acc);
    }
    const std::size_t i0 = group[0];
    const GeneralizedAlpha& g = runs_[i0]->stepper(req_[i0]);
    const LaneSteps c = run_lanes(model_, g.settings(), params, runs_[i0]->runner().ctx, ws,
                                  begun_[i0] + 1, req_[i0].count, client, alive);
    count_.in_lanes += c.in_lanes;
    count_.handed_back += c.handed_back;
    for (int l = 0; l < Lanes::W; ++l) {
      const std::size_t i = group[l];
      if (alive[l]) runs_[i]->runner().close();
      begun_[i] = 0;
      req_[i] = runs_[i]->resume(alive[l]);
    }
  }

  const Model& model_;
  std::vector<std::unique_ptr<PeriodicRun>>& runs_;
  Workspace* const* ws_;
  std::vector<PeriodicRun::Request> req_;
  std::vector<int> begun_;  // steps of the current run already taken (a probe's first)
  LaneSteps count_;
};

}  // namespace

std::size_t transfer_size(const Model& model) {
  const std::size_t m = slow_states(model).size();
  return 2 + 2 * static_cast<std::size_t>(model.num_variables()) + m * m;
}

PeriodicSummary simulate_periodic_coarse(const Model& model, const SimulationSettings& s, int k,
                                         const double* params, const PeriodicOptions& options,
                                         const std::vector<Observable>& observables, Workspace& ws,
                                         double* out, double* transfer) {
  const int m = static_cast<int>(slow_states(model).size());
  SimulationSettings coarse = s;
  coarse.number_of_time_pts_per_cardiac_cycle = (s.number_of_time_pts_per_cardiac_cycle - 1) / k + 1;
  coarse.absolute_tolerance = loose_newton_tolerance(s, options);
  PeriodicOptions coarse_options = options;
  coarse_options.two_grid = 0;
  // Looser already: its own loose_newton_tolerance must not loosen it again.
  coarse_options.transient_tolerance = coarse.absolute_tolerance;
  Transfer capture;
  capture.fine_steps = s.number_of_time_pts_per_cardiac_cycle - 1;
  const bool shooting = options.shooting && m > 0 && coarse.number_of_time_pts_per_cardiac_cycle > 10;
  const PeriodicSummary c = periodic_solve(model, coarse, params, coarse_options, observables, ws,
                                           out, shooting ? &capture : nullptr, nullptr);
  // An open chamber's filling does not transfer (header, step 4): its fine solve starts cold.
  const bool valid =
      shooting && c.converged && !capture.y_s.empty() && !capacitor_pressures(model).empty();
  if (transfer != nullptr) capture.pack(valid, ws.y.size(), m, transfer);
  return c;
}

PeriodicSummary simulate_periodic_from(const Model& model, const SimulationSettings& s,
                                       const double* params, const PeriodicOptions& options,
                                       const std::vector<Observable>& observables, Workspace& ws,
                                       double* out, const double* transfer) {
  Transfer from;
  const bool usable = from.unpack(transfer, static_cast<std::size_t>(model.num_variables()),
                                  static_cast<int>(slow_states(model).size()));
  PeriodicOptions fine = options;
  fine.two_grid = 0;
  PeriodicSummary result =
      periodic_solve(model, s, params, fine, observables, ws, out, nullptr, usable ? &from : nullptr);
  result.transfer_failed = result.transfer_failed || !usable;
  return result;
}

PeriodicSummary simulate_periodic(const Model& model, const SimulationSettings& s,
                                  const double* params, const PeriodicOptions& options,
                                  const std::vector<Observable>& observables, Workspace& ws,
                                  double* out) {
  const int coarse_steps = (s.number_of_time_pts_per_cardiac_cycle - 1) / std::max(options.two_grid, 1);
  // Two grids only with RCR outlets: the fine half does not shoot, and the coarse state's error
  // in an open chamber's filling decays by only ~3e-4 per fine cycle, so the fine solve restarts
  // cold after transfer_cycles (test `periodic: an open chamber's two-grid request is its cold
  // solve`).
  const bool two_grid = options.two_grid >= 2 && options.shooting && coarse_steps >= 10 &&
                        !capacitor_pressures(model).empty();
  if (!two_grid) return periodic_solve(model, s, params, options, observables, ws, out, nullptr, nullptr);
  std::vector<double> transfer(transfer_size(model));
  const PeriodicSummary c = simulate_periodic_coarse(model, s, options.two_grid, params, options,
                                                     observables, ws, out, transfer.data());
  PeriodicSummary result = simulate_periodic_from(model, s, params, options, observables, ws, out,
                                                  transfer.data());
  result.coarse_cycles = c.cycles;
  return result;
}

LaneSteps simulate_periodic_from_many(const Model& model, const SimulationSettings& s,
                                      std::size_t count, const double* const* params,
                                      const PeriodicOptions& options,
                                      const std::vector<Observable>& observables,
                                      Workspace* const* ws, double* const* out,
                                      const double* const* transfer, PeriodicSummary* results) {
  PeriodicOptions fine = options;
  fine.two_grid = 0;
  const auto n = static_cast<std::size_t>(model.num_variables());
  const int m = static_cast<int>(slow_states(model).size());
  std::vector<Transfer> from(count);
  std::vector<char> usable(count);
  std::vector<std::unique_ptr<PeriodicRun>> runs;
  for (std::size_t k = 0; k < count; ++k) {
    usable[k] = from[k].unpack(transfer[k], n, m);
    runs.push_back(std::make_unique<PeriodicRun>(model, s, params[k], fine, observables, *ws[k],
                                                 out[k], nullptr, usable[k] ? &from[k] : nullptr));
  }
  const LaneSteps lanes = ManySolves(model, runs, ws).solve();
  for (std::size_t k = 0; k < count; ++k) {
    results[k] = runs[k]->result;
    results[k].transfer_failed = results[k].transfer_failed || !usable[k];
  }
  return lanes;
}

}  // namespace kessel::lpn
