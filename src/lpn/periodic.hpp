#pragma once
// Periodic steady state for samplers: the observables of the periodic solution, reached in a
// few cardiac cycles instead of the model file's fixed count.
//
// After the steady pre-run, the transient towards the periodic state is dominated by one slow
// mode, the Windkessel capacitors discharging through R_d (τ = R_d·C ≈ 2 s against T ≈ 1 s:
// the error shrinks only by λ ≈ 0.6 per cycle; the file's 9 cycles leave ~1e-3). Faster modes
// die within a cycle. So, with x_k the state at the start of cycle k:
//   cycles 2, 3:  λ = (δ₃·δ₂)/(δ₂·δ₂) on the RCR capacitor pressures, δ_k = x_k − x_{k−1}
//   (cycle 1 still carries the switch-on transient);
//   then, once, x ← x + λ/(1−λ)·δ (the limit of the geometric series) for the whole state, and
//   plain cycles follow (a second jump would amplify the fast modes the first excited). A cycle
//   ends the run when its predicted remaining error
//   λ/(1−λ)·|δ|/|P_c| is below the tolerance for every capacitor; its observables are returned.
// Models without RCR outlets cycle until the observables change less than the tolerance.
// Verified against 60-cycle runs in tests/lpn/test_periodic.cpp.
#include <vector>

#include "lpn/model.hpp"
#include "lpn/observables.hpp"
#include "lpn/simulation.hpp"
#include "lpn/workspace.hpp"

namespace kessel::lpn {

struct PeriodicOptions {
  double tolerance = 3e-5;  // predicted relative error of every P_c after the last cycle
  int max_cycles = 50;      // then the run fails (status kNoPeriodicState)
  bool extrapolate = true;  // false: plain cycling until the tolerance is met
};

struct PeriodicSummary {
  SimulationSummary simulation;
  int cycles = 0;                 // cardiac cycles integrated after the steady pre-run
  double predicted_error = 0.0;   // max over outlets of λ/(1−λ)·|δ|/|P_c| of the last cycle
  bool converged = false;
};

// Runs cycles from the steady pre-run (or the file's initial state) until periodic and writes
// the observables of the last cycle into out (one per observable).
PeriodicSummary simulate_periodic(const Model& model, const SimulationSettings& settings,
                                  const double* params, const PeriodicOptions& options,
                                  const std::vector<Observable>& observables, Workspace& ws,
                                  double* out);

}  // namespace kessel::lpn
