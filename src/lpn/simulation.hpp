#pragma once
// A whole forward run as svZeroDSolver performs it: optional steady pre-run (time functions at
// their sample mean, RCR C = 0, coronary steady equations; 31 steps of T/10), then
// N_cyc·(N_pc − 1) steps of Δt = T/(N_pc − 1), storing the states its output rules select
// (the last cycle by default) through an observer. Thread-safe for distinct Workspaces.
#include <string>
#include <vector>

#include "lpn/model.hpp"
#include "lpn/workspace.hpp"

namespace kessel::lpn {

// Time steps of one run at most, N_cyc·(N_pc − 1) + 1: checked when a file is read, and for the
// cycles the cycle-to-cycle rule computes (SolveStatus::kTooManySteps).
inline constexpr long kMaxTimeSteps = 1000000000;

struct SimulationSettings {
  int number_of_cardiac_cycles = 1;
  int number_of_time_pts_per_cardiac_cycle = 2;
  double cardiac_period = 1.0;  // resolved T (see io::load_model)
  double absolute_tolerance = 1e-8;
  int maximum_nonlinear_iterations = 30;
  bool steady_initial = true;
  double rho_infty = 0.5;
  bool output_all_cycles = false;
  int output_interval = 1;
  bool use_cycle_to_cycle_error = false;
  double sim_cycle_to_cycle_percent_error = 1.0;
  std::vector<double> initial_y, initial_ydot;  // empty = zeros
};

// Receives the stored states, in time order. t is the time as svZeroDSolver writes it.
class StateObserver {
 public:
  virtual ~StateObserver() = default;
  virtual void record(double t, const double* y, const double* ydot) = 0;
  // Asked at the end of every cardiac cycle; false ends the run with SolveStatus::kStopped.
  virtual bool keep_going() { return true; }
};

struct SimulationSummary {
  SolveStatus status = SolveStatus::kOk;
  double failed_at = 0.0;    // start time of the step that failed
  bool in_steady_pre_run = false;
  int cycles = 0;            // cardiac cycles integrated (after the steady pre-run)
  int extra_cycles = 0;      // added by the cycle-to-cycle error test (no RCR outlet)
  std::string message() const;
};

SimulationSummary simulate(const Model& model, const SimulationSettings& settings,
                           const double* params, Workspace& ws, StateObserver& observer);

// The state the unsteady run starts from: the file's initial condition (or zeros), then the
// steady pre-run if settings.steady_initial, then the elements' initial-state constants.
SimulationSummary initialize_state(const Model& model, const SimulationSettings& settings,
                                   const double* params, Workspace& ws);

}  // namespace kessel::lpn
