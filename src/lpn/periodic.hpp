#pragma once
// Periodic steady state for samplers: the observables of the periodic solution in about two
// cardiac cycles instead of the model file's fixed count.
//
// The transient towards the periodic state is dominated by the slow states, the k RCR
// capacitor pressures P_c (τ = R_d·C ≈ 2 s against T ≈ 1 s: plain cycling shrinks their error
// only by λ ≈ 0.6 per cycle). So the periodic state is found by Newton shooting on P_c:
//  1. Start: from the steady pre-run's P_c, the quasi-static state (DC equations, ẏ = 0 but
//     Ṗ_c from the capacitor equations, ẏ = S·Ṗ_c) at the phase t₀ where the inputs have been
//     quietest (late diastole), and its directions S = ∂y/∂P_c. Starting anywhere else jolts the
//     lightly damped vessel L–C modes, which then outlive several cycles.
//  2. Tangents: integrate with the k discrete tangents (GeneralizedAlpha::tangent) for
//     offset·T (they settle), then one cycle, the shooting window [t₁, t₁ + T]. With
//     A = ∂P_c(t₁)/∂(start), G = ∂P_c(t₁+T)/∂(start)·A⁻¹:
//       δ = (I − G)⁻¹·(P_c(t₁+T) − P_c(t₁)),   x(t₁+T) ← x(t₁+T) + S(t₁+T)·A⁻¹·δ,
//     to first order the state at t₁+T of the trajectory started from P_c(t₁) + δ, whose
//     P_c(t₁+T) = P_c(t₁) + δ: periodic in the slow states.
//  3. A checked cycle from there gives the observables (min, max and means over any window of
//     one period are those of the period). Its error estimate is the larger of the Newton
//     estimate (I − G)⁻¹·(P_c(end) − P_c(start)) relative to P_c and the periodicity defect of
//     the observed variables relative to their observables (this one sees ringing that the P_c
//     do not). At or above the tolerance a chord step (same G, S) and another cycle follow,
//     Anderson-accelerated (depth 1) over the successive iterates: behind large outlet
//     resistances (the edges of the SMC's prior box) vessel capacitors become slow modes that
//     the P_c shooting does not hold, and the plain chord then converges only linearly.
//  4. Two-grid start (options.two_grid = k; with RCR outlets only): the same solve (steps 1–3, same
//     periodic tolerance) on a grid of every k-th step, about 1/k of the cost, its steps solved to
//     kCoarseNewtonFactor times the file's Newton tolerance, at most transient_tolerance (saves
//     10 % of the coarse solve; its observables move by ~3e-11 relative, the grid's own error being
//     4e-3 or more on 0104_0001), then its periodic state at the fine grid's quietest phase t_s
//     (cubic Hermite between the two coarse steps around t_s) starts the fine run directly: one
//     unchecked cycle (Newton tolerance transient_tolerance: it only damps the transfer's error),
//     then checked cycles at the file's tolerance, with the coarse G in the error estimate and
//     Anderson acceleration but no chord step (there is no fine M). The coarse orbit differs from
//     the fine one by the coarse grid's error; that difference decays within a fine cycle or two
//     (the slow P_c are accurate to ~1e-5: what remains is fast and damped; its observed-variable
//     defect is ~5e-3 after one cycle, ~1e-6 after two), so ≈ 2 fine cycles plus the coarse run
//     replace ≈ 3.4 cycle costs. Not converged after transfer_cycles: cold.
// An open model without RCR outlets but with heart chambers shoots the same way on the chambers'
// volumes (slow_states; from the initial state, unit directions as the tangents' start): behind
// valves that leak little a chamber's filling closes ~3e-4 of its distance per cycle, so plain
// cycling would stop on a small change per cycle long before periodic (the peer's
// chamber_elastance_inductor: 1.4 % off after 3 cycles; shooting: 4–7 cycles, within 4.4e-6).
// Other models without RCR outlets cycle, for up to 200 cycles whatever max_cycles says. An
// open model of vessels and boundary conditions alone (no heart chamber, no hard valve; its
// modes all decay within a cycle or two) stops once the observed variables' periodicity defect
// over a cycle (end state against start, relative to the observables) is below the tolerance,
// from the second cycle on (the first, from the steady pre-run or the file's initial state, at
// the looser Newton tolerance of step 4's coarse grid): 2 cycles on 0080_0001 (resistance
// outlets) and the peer's coronary, stenosis and CRL cases, within 1.1e-8 of long runs (the
// change between two cycles' observables needs a third). Other models that cycle (hard valves,
// or plain cycling on a chamber model) stop on that change. A closed loop through heart
// chambers conserves its blood volume, which settles slowly between the compartments (plain
// cycling: 46–71 cycles to a 1e-11 change on the peer's closed_loop_two_hill over LV
// Emax·e^θ, θ ∈ [−1, 1]); there the cycle map is Anderson-accelerated (depth 3, on the
// chambers' volumes and the observed variables, mixing whole states: a mix of states of one
// blood volume keeps that volume): 7–9 cycles on closed_loop_two_hill and
// closedLoopHeart_singleVessel_decomposed, within 4.5e-5 of the plain runs (14–30 cycles,
// within 6.0e-5, without the acceleration).
// Verified against 60-cycle runs in tests/lpn/test_periodic.cpp (1e-4 relative on the VMR models
// over θ ∈ [−1, 1] and at the edges of the prior box).
#include <vector>

#include "lpn/lanes.hpp"
#include "lpn/model.hpp"
#include "lpn/observables.hpp"
#include "lpn/simulation.hpp"
#include "lpn/workspace.hpp"

namespace kessel::lpn {

inline constexpr double kCoarseNewtonFactor = 1e3;  // step 4's Newton tolerance, per the file's

struct PeriodicOptions {
  double tolerance = 3e-5;  // error estimate (see above) of the last cycle's starting state
  int max_cycles = 20;      // then the run fails (status kNoPeriodicState)
  bool shooting = true;     // false: plain cycling until the tolerance is met (reference)
  double offset = 0.2;      // tangents settle over offset·T before the shooting window
  int two_grid = 0;         // ≥ 2: start from the periodic state on every k-th step (step 4)
  int transfer_cycles = 5;  // a two-grid start not converged after this many cycles restarts cold
  // Newton tolerance (max |r|) of the unchecked fine cycle after a two-grid transfer: it only
  // damps the transfer's error, so one chord correction per step mostly does (the file's 1e-8
  // is kept in every checked cycle).
  double transient_tolerance = 1e-3;
};

struct PeriodicSummary {
  SimulationSummary simulation;
  int cycles = 0;                // cardiac cycles integrated after the steady pre-run, rounded up
  double predicted_error = 0.0;  // error estimate of the last cycle (see above)
  bool converged = false;
  bool transferred = false;      // the observables come from a two-grid start (step 4)
  bool transfer_failed = false;  // a two-grid start was asked for but gave way to a cold one
  int coarse_cycles = 0;         // two-grid: cycles of the coarse run
};

// Runs cycles from the steady pre-run (or the file's initial state) until periodic and writes
// the observables of the last cycle into out (one per observable). The result depends on params
// alone, never on what the workspace held before. Thread-safe for distinct Workspaces; a failure
// is a status in the summary, never an exception.
PeriodicSummary simulate_periodic(const Model& model, const SimulationSettings& settings,
                                  const double* params, const PeriodicOptions& options,
                                  const std::vector<Observable>& observables, Workspace& ws,
                                  double* out);

// Step 4 in two halves, for a caller that keeps the coarse result (delayed acceptance: the
// surrogate's coarse solve starts the full solve of the same θ). The coarse half solves on every
// k-th step of `settings` (options.tolerance, cold), writes its observables to out and the
// transfer (transfer_size(model) doubles; marked invalid if the coarse solve did not converge).
// The fine half starts from a valid transfer, else solves cold (summary.transfer_failed).
std::size_t transfer_size(const Model& model);
PeriodicSummary simulate_periodic_coarse(const Model& model, const SimulationSettings& settings, int k,
                                         const double* params, const PeriodicOptions& options,
                                         const std::vector<Observable>& observables, Workspace& ws,
                                         double* out, double* transfer);
PeriodicSummary simulate_periodic_from(const Model& model, const SimulationSettings& settings,
                                       const double* params, const PeriodicOptions& options,
                                       const std::vector<Observable>& observables, Workspace& ws,
                                       double* out, const double* transfer);

// simulate_periodic_from for count parameter vectors at once (params[k], ws[k], out[k],
// transfer[k] → results[k]), each result that of its own call to the bit. The solves whose
// plain cycles (no tangents) share a pivot order and ask for the same run take them four at a
// time in lanes (lanes.hpp); the others alone. Returns how many steps went through lanes.
LaneSteps simulate_periodic_from_many(const Model& model, const SimulationSettings& settings,
                                      std::size_t count, const double* const* params,
                                      const PeriodicOptions& options,
                                      const std::vector<Observable>& observables,
                                      Workspace* const* ws, double* const* out,
                                      const double* const* transfer, PeriodicSummary* results);

// The RCR capacitor pressure variables, in element order.
std::vector<int> capacitor_pressures(const Model& model);
// The slow states the shooting iterates on: the RCR capacitor pressures; in an open model
// without RCR outlets, its heart chambers' volumes V_c (behind valves that leak little, a
// chamber's filling settles over thousands of cycles); none on a closed loop, and none in a
// model with hard valves (Element::has_hard_valves: the tangents do not follow their zeroing).
std::vector<int> slow_states(const Model& model);

}  // namespace kessel::lpn
