#include "lpn/periodic.hpp"

#include <cmath>

#include "lpn/elements/rcr_bc.hpp"
#include "lpn/integrator.hpp"

namespace kessel::lpn {

namespace {

// λ is estimated from cycles 2 and 3: cycle 1 still carries the fast transient of the switch
// from the steady pre-run to pulsatile inflow, which biases the estimate (0.57 against 0.61
// on 0104_0001).
constexpr int kEstimateCycle = 3;

// The capacitor pressure variables of the RCR outlets (the slow states).
std::vector<int> capacitor_pressures(const Model& model) {
  std::vector<int> out;
  for (int i = 0; i < model.num_elements(); ++i)
    if (dynamic_cast<const RcrBC*>(&model.element(i)) != nullptr)
      out.push_back(model.element(i).variables()[2]);
  return out;
}

// Relative change of the observables from one cycle to the next.
double observable_change(const std::vector<double>& previous, const double* out, std::size_t n) {
  double change = 0.0;
  for (std::size_t k = 0; k < n; ++k)
    change = std::max(change, std::fabs(out[k] - previous[k]) / std::max(std::fabs(out[k]), 1e-300));
  return change;
}

}  // namespace

PeriodicSummary simulate_periodic(const Model& model, const SimulationSettings& s,
                                  const double* params, const PeriodicOptions& options,
                                  const std::vector<Observable>& observables, Workspace& ws,
                                  double* out) {
  PeriodicSummary result;
  result.simulation = initialize_state(model, s, params, ws);
  if (result.simulation.status != SolveStatus::kOk) return result;
  const double T = s.cardiac_period;
  const int steps = s.number_of_time_pts_per_cardiac_cycle - 1;
  const double dt = T / steps;
  GeneralizedAlpha integrator(
      model, {s.rho_infty, dt, s.absolute_tolerance, s.maximum_nonlinear_iterations});
  const EvalContext unsteady{0.0, false, T, nullptr};
  integrator.begin(params, unsteady, ws);
  const std::vector<int> slow = capacitor_pressures(model);
  const std::size_t n = ws.y.size();
  std::vector<double> y0(n), yd0(n), delta_prev(slow.size(), 0.0), previous(observables.size());
  double lambda = -1.0;  // estimated slow-mode decay per cycle; < 0 until known
  ObservableAccumulator acc(observables);
  for (int cycle = 1; cycle <= options.max_cycles; ++cycle) {
    y0 = ws.y;
    yd0 = ws.ydot;
    acc.reset();
    acc.record(0.0, ws.y.data(), ws.ydot.data());
    for (int i = 1; i <= steps; ++i) {  // every input is T-periodic: the clock restarts
      const SolveStatus st = integrator.step(params, dt * (i - 1), unsteady, ws);
      if (st != SolveStatus::kOk) {
        result.simulation.status = st;
        result.simulation.failed_at = (cycle - 1) * T + dt * (i - 1);
        return result;
      }
      acc.record(dt * i, ws.y.data(), ws.ydot.data());
    }
    result.cycles = cycle;
    if (!acc.values(out)) break;
    for (std::size_t k = 0; k < observables.size(); ++k)
      if (!std::isfinite(out[k])) {
        result.simulation.status = SolveStatus::kNonFinite;
        return result;
      }
    double predicted = INFINITY;
    if (slow.empty()) {
      if (cycle > 1) predicted = observable_change(previous, out, observables.size());
      previous.assign(out, out + observables.size());
    } else {
      double dot = 0.0, norm_prev = 0.0, worst = 0.0;
      for (std::size_t j = 0; j < slow.size(); ++j) {
        const double d = ws.y[slow[j]] - y0[slow[j]];
        dot += d * delta_prev[j];
        norm_prev += delta_prev[j] * delta_prev[j];
        worst = std::max(worst, std::fabs(d) / std::max(std::fabs(ws.y[slow[j]]), 1e-300));
        delta_prev[j] = d;
      }
      if (cycle == kEstimateCycle && norm_prev > 0.0) lambda = dot / norm_prev;
      const bool usable = options.extrapolate && lambda > 0.0 && lambda < 0.95;
      // Without an estimate yet, be conservative: the file's own convergence assumption.
      const double factor = usable ? lambda / (1.0 - lambda) : 1.0 / (1.0 - 0.95);
      predicted = cycle > 1 ? factor * worst : INFINITY;
      // Extrapolate once: a second jump would amplify the fast modes the first one excited.
      if (usable && cycle == kEstimateCycle && predicted >= options.tolerance)
        for (std::size_t i = 0; i < n; ++i) {
          ws.y[i] += factor * (ws.y[i] - y0[i]);
          ws.ydot[i] += factor * (ws.ydot[i] - yd0[i]);
        }
    }
    result.predicted_error = predicted;
    if (predicted < options.tolerance) {
      result.converged = true;
      return result;
    }
  }
  result.simulation.status = SolveStatus::kNoPeriodicState;
  return result;
}

}  // namespace kessel::lpn
