#include "lpn/simulation.hpp"

#include <cmath>
#include <sstream>

#include "lpn/assembly.hpp"
#include "lpn/elements/rcr_bc.hpp"
#include "lpn/integrator.hpp"

namespace kessel::lpn {

namespace {

constexpr int kSteadySteps = 31;       // svZeroDSolver's steady pre-run: 31 steps of T/10
constexpr int kMaxExtraCycles = 1000;  // guard for the cycle-to-cycle loop

// Largest RCR time constant Rd·C, or 0 without RCR outlets.
double largest_rcr_tau(const Model& model, const double* params) {
  double tau = 0.0;
  for (int i = 0; i < model.num_elements(); ++i) {
    if (dynamic_cast<const RcrBC*>(&model.element(i)) == nullptr) continue;
    const double* p = params + model.element(i).first_parameter();
    tau = std::max(tau, p[RcrBC::kRd] * p[RcrBC::kC]);
  }
  return tau;
}

bool has_rcr(const Model& model) {
  for (int i = 0; i < model.num_elements(); ++i)
    if (dynamic_cast<const RcrBC*>(&model.element(i)) != nullptr) return true;
  return false;
}

// The (flow, pressure) variables of each vessel cap: a vessel with a BC at its inlet only is
// checked at its inlet node, one with a BC at its outlet (or at both ends) at its outlet node.
// A closed-loop outlet (ClosedLoopRCR, a coronary) caps its vessel as the peer counts it. A loop
// through chambers has no caps (the peer's check then passes at once, whatever the state): there
// each chamber's volumes and inlet pressure are checked.
std::vector<int> cap_variables(const Model& model) {
  std::vector<int> vars;
  auto is_bc = [&](int e) {
    return e >= 0 && (model.category(e) == Category::kBoundaryCondition ||
                      model.category(e) == Category::kClosedLoop);
  };
  for (int i = 0; i < model.num_elements(); ++i) {
    if (model.category(i) != Category::kVessel) continue;
    const Element& e = model.element(i);
    const bool inlet = is_bc(model.node_upstream(e.inlet_nodes()[0]));
    const bool outlet = is_bc(model.node_downstream(e.outlet_nodes()[0]));
    if (!inlet && !outlet) continue;
    const int node = outlet ? e.outlet_nodes()[0] : e.inlet_nodes()[0];
    vars.push_back(model.node_flow(node));
    vars.push_back(model.node_pressure(node));
  }
  if (!vars.empty()) return vars;
  for (int i = 0; i < model.num_elements(); ++i) {
    const Element& e = model.element(i);
    const std::vector<int> volumes = e.volume_variables();
    for (const int v : volumes) vars.push_back(e.variables()[v]);
    if (!volumes.empty()) vars.push_back(model.node_pressure(e.inlet_nodes()[0]));
  }
  return vars;
}

// Cycle-to-cycle test on the cap means of the last two cycles (buffer of 2(N_pc−1)+1 states).
bool caps_converged(const std::vector<double>& buffer, std::size_t n_caps, int n_pc, double eps) {
  for (std::size_t v = 0; v < n_caps; ++v) {
    double prev = 0.0, last = 0.0;
    for (int k = 0; k < n_pc; ++k) prev += buffer[static_cast<std::size_t>(k) * n_caps + v];
    for (int k = n_pc - 1; k < 2 * n_pc - 1; ++k)
      last += buffer[static_cast<std::size_t>(k) * n_caps + v];
    const double err = std::fabs((last / n_pc - prev / n_pc) / (prev / n_pc));
    if (err > eps) return false;
  }
  return true;
}

struct Storage {
  const SimulationSettings& s;
  StateObserver& observer;
  int start_last;
  double shift;
  int counter = 0;
  void after_step(int i, double time, const Workspace& ws) {
    ++counter;
    if (counter == s.output_interval || (!s.output_all_cycles && i == start_last)) {
      if (s.output_all_cycles || i >= start_last)
        observer.record(time - shift, ws.y.data(), ws.ydot.data());
      counter = 0;
    }
  }
};

}  // namespace

std::string SimulationSummary::message() const {
  std::ostringstream out;
  out << to_string(status);
  if (status != SolveStatus::kOk)
    out << (in_steady_pre_run ? " in the steady initial run" : "") << " at t = " << failed_at;
  return out.str();
}

SimulationSummary initialize_state(const Model& model, const SimulationSettings& s,
                                   const double* params, Workspace& ws) {
  SimulationSummary summary;
  const int n = model.num_variables();
  const double T = s.cardiac_period;
  for (int i = 0; i < n; ++i) {
    ws.y[i] = s.initial_y.empty() ? 0.0 : s.initial_y[i];
    ws.ydot[i] = s.initial_ydot.empty() ? 0.0 : s.initial_ydot[i];
  }
  if (s.steady_initial) {
    const IntegratorSettings is{s.rho_infty, T / 10.0, s.absolute_tolerance,
                                s.maximum_nonlinear_iterations};
    const EvalContext steady{0.0, true, T, nullptr};
    GeneralizedAlpha pre(model, is);
    pre.begin(params, steady, ws);
    for (int i = 0; i < kSteadySteps; ++i) {
      const SolveStatus st = pre.step(params, is.dt * i, steady, ws);
      if (st != SolveStatus::kOk) {
        summary.status = st;
        summary.failed_at = is.dt * i;
        summary.in_steady_pre_run = true;
        return summary;
      }
    }
  }
  compute_state_constants(model, params, EvalContext{0.0, s.steady_initial, T, nullptr}, ws);
  return summary;
}

SimulationSummary simulate(const Model& model, const SimulationSettings& s, const double* params,
                           Workspace& ws, StateObserver& observer) {
  SimulationSummary summary;
  const double T = s.cardiac_period;
  const int n_pc = s.number_of_time_pts_per_cardiac_cycle;
  const double eps = s.sim_cycle_to_cycle_percent_error / 100.0;
  int n_cyc = s.number_of_cardiac_cycles;
  const bool rcr_rule = s.use_cycle_to_cycle_error && has_rcr(model);
  if (rcr_rule) {  // Pfaller et al. 2021, eq. 21: cycles for the slowest Windkessel to settle
    const double cycles = std::ceil(-largest_rcr_tau(model, params) / T * std::log(eps));
    if (!(cycles * (n_pc - 1) + 1.0 <= static_cast<double>(kMaxTimeSteps))) {
      summary.status = SolveStatus::kTooManySteps;
      return summary;
    }
    n_cyc = static_cast<int>(cycles);
  }
  const int n_steps = (n_pc - 1) * n_cyc + 1;
  const double dt = T / (n_pc - 1);

  summary = initialize_state(model, s, params, ws);
  if (summary.status != SolveStatus::kOk) return summary;
  IntegratorSettings is{s.rho_infty, dt, s.absolute_tolerance, s.maximum_nonlinear_iterations};
  auto fail = [&](SolveStatus status, double t, bool steady) {
    summary.status = status;
    summary.failed_at = t;
    summary.in_steady_pre_run = steady;
    return summary;
  };
  const EvalContext unsteady{0.0, false, T, nullptr};
  GeneralizedAlpha integrator(model, is);
  integrator.begin(params, unsteady, ws);
  const int start_last = n_steps - n_pc;
  Storage storage{s, observer, start_last, s.output_all_cycles ? 0.0 : dt * start_last};
  if (s.output_all_cycles || start_last <= 0) observer.record(0.0, ws.y.data(), ws.ydot.data());

  // Cap states of the last two cycles, for the cycle-to-cycle test without RCR outlets.
  const bool cap_rule = s.use_cycle_to_cycle_error && !rcr_rule;
  const std::vector<int> caps = cap_rule ? cap_variables(model) : std::vector<int>{};
  const int n_buffer = 2 * (n_pc - 1) + 1;
  std::vector<double> buffer(caps.size() * static_cast<std::size_t>(n_buffer), 0.0);
  auto keep = [&](int slot) {
    for (std::size_t v = 0; v < caps.size(); ++v)
      buffer[static_cast<std::size_t>(slot) * caps.size() + v] = ws.y[caps[v]];
  };
  const int first_kept = n_steps - n_buffer;
  if (cap_rule && first_kept == 0) keep(0);

  double time = 0.0;
  // The step that ends each cardiac cycle, where the observer is asked whether to go on.
  for (int i = 1, cycle_end = n_pc - 1; i < n_steps; ++i) {
    const SolveStatus st = integrator.step(params, time, unsteady, ws);
    if (st != SolveStatus::kOk) return fail(st, time, false);
    time = dt * i;
    if (cap_rule && i >= first_kept) keep(i - first_kept);
    storage.after_step(i, time, ws);
    if (i == cycle_end) {
      cycle_end += n_pc - 1;
      if (i + 1 < n_steps && !observer.keep_going()) return fail(SolveStatus::kStopped, time, false);
    }
  }
  summary.cycles = n_cyc;
  if (!cap_rule) return summary;

  while (!caps_converged(buffer, caps.size(), n_pc, eps)) {
    if (summary.extra_cycles == kMaxExtraCycles) return fail(SolveStatus::kNoPeriodicState, time, false);
    if (!observer.keep_going()) return fail(SolveStatus::kStopped, time, false);
    std::copy(buffer.begin() + static_cast<std::ptrdiff_t>((n_pc - 1) * caps.size()), buffer.end(),
              buffer.begin());
    for (int i = 1; i < n_pc; ++i) {
      const SolveStatus st = integrator.step(params, time, unsteady, ws);
      if (st != SolveStatus::kOk) return fail(st, time, false);
      time = dt * i;  // svZeroDSolver restarts the clock in each extra cycle
      keep(n_pc - 1 + i);
      storage.after_step(i, time, ws);
    }
    ++summary.extra_cycles;
    ++summary.cycles;
  }
  return summary;
}

}  // namespace kessel::lpn
