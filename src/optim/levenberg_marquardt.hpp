#pragma once
// Levenberg–Marquardt for S(x) = Σᵢ rᵢ(x)² (paper section 2.4, appendix B.1), on the
// LeastSquaresProblem interface; knows nothing about what the residuals mean.
//
// Step: solve (JᵀJ + λ·M) δ = Jᵀr and set x ← P(x − δ), with M = diag(JᵀJ) (Marquardt) and P
// the projection onto optional bounds. Two step controls:
//   kGradientRatio — the paper's eq. B.1 and svZeroDSolver's calibrator: every step is taken,
//     and from the second iteration on λ ← λ·‖g‖/‖g_prev‖ (g = Jᵀr). With the default
//     CholeskyMode::kEigenLlt this reproduces the peer step by step (see normal_equations.hpp).
//   kAcceptReject — a trial point is kept only if it lowers S; the damping follows the gain
//     ratio ρ = (S − S_trial)/(S − ‖r + J·h‖²) (Nielsen 1999): accepted, λ ← λ·max(1/3,
//     1 − (2ρ − 1)³), ν ← 2; rejected, λ ← λ·ν, ν ← 2ν, and the step is recomputed from the
//     same linearization. A step whose predicted decrease is below cost_resolution·S (beyond
//     what comparing two rounded values of S can resolve) is taken unless S grows by more
//     than that. Ends with kNoFurtherDecrease when λ exceeds max_damping (no step can lower S
//     at working precision, the stagnation the paper reports for three coronary models).
// Both stop when, after a step, ‖g‖₂ < gradient_tolerance and ‖δ‖₂ < increment_tolerance
// (eq. B.2, g taken where the step was computed), or after max_iterations steps.
// Bounds: a parameter on a bound whose gradient points outwards is held (δ = 0) for that step
// and its gradient entry is left out of ‖g‖ (projected gradient).
//
// minimize() allocates its workspace once per call and calls the problem from the calling
// thread only; it never prints (progress goes to the optional callback) and never throws.
#include <functional>
#include <string>
#include <vector>

#include "optim/least_squares.hpp"
#include "optim/normal_equations.hpp"

namespace kessel::optim {

enum class StepControl { kGradientRatio, kAcceptReject };

struct LmOptions {
  // Stop when ‖Jᵀr‖₂ < gradient_tolerance and ‖δ‖₂ < increment_tolerance; ≥ 0.
  double gradient_tolerance = 1e-5;
  double increment_tolerance = 1e-10;
  // Steps (linearizations) at most; ≥ 1.
  int max_iterations = 100;
  // λ₀; ≥ 0 for kGradientRatio, > 0 for kAcceptReject.
  double initial_damping = 1.0;
  StepControl step_control = StepControl::kGradientRatio;
  CholeskyMode cholesky = CholeskyMode::kEigenLlt;
  // M = diag(d²) with d_j = max over iterations of ‖J_:,j‖₂ (MINPACK's scaling) instead of
  // diag(JᵀJ): a column that has temporarily shrunk stays damped. Stopping tests unchanged.
  bool scale_columns = false;
  // Bounds l ≤ x ≤ u, each empty (none) or one entry per parameter (±inf for a free side).
  std::vector<double> lower_bounds, upper_bounds;
  // kAcceptReject gives up (kNoFurtherDecrease) once λ exceeds this; > initial_damping.
  double max_damping = 1e32;
  // kAcceptReject: relative resolution of S comparisons (see above); in [0, 1e-3).
  double cost_resolution = 1e-12;

  // True iff every field is in range; otherwise writes "field = value: rule" to *why.
  bool validate(std::string* why) const;
};

enum class Termination {
  kConverged,          // ‖g‖ < gradient_tolerance and ‖δ‖ < increment_tolerance
  kNoFurtherDecrease,  // kAcceptReject: no step lowers S (λ > max_damping)
  kMaxIterations,      // max_iterations steps taken without meeting the tolerances
  kNonFinite,          // r, J or δ not finite (or evaluate() failed): x is the last good one
  kInvalidOptions,     // validate() failed or bounds of the wrong size; x untouched
};
const char* to_string(Termination t);

struct LmIteration {
  int iteration = 0;    // 1-based
  double cost = 0.0;    // S where the step was computed
  double lambda = 0.0;  // damping used for the (accepted) step
  double gradient_norm = 0.0;
  double step_norm = 0.0;                // ‖x_new − x‖₂
  int rejected = 0;                      // trial steps rejected before this one (kAcceptReject)
  int held = 0;                          // parameters held on a bound
  bool eigen_llt_pivot_failure = false;  // the factorization stopped early (kEigenLlt)
};
using IterationCallback = std::function<void(const LmIteration&)>;

struct LmSummary {
  Termination termination = Termination::kInvalidOptions;
  std::string message;  // why it stopped, with the numbers
  int iterations = 0;   // steps taken
  int rejected_steps = 0;
  int residual_evaluations = 0;
  int jacobian_evaluations = 0;
  int eigen_llt_pivot_failures = 0;  // steps whose factorization stopped early
  double initial_cost = 0.0;         // S(x₀)
  double final_cost = 0.0;           // S(x) at the returned x
  double gradient_norm = 0.0;        // of the last step
  double step_norm = 0.0;            // of the last step
  double lambda = 0.0;               // last damping used
  int parameters = 0, residuals = 0, largest_group = 0;
  std::vector<LmIteration> history;

  // Converged, no further decrease or iteration limit: x is a usable result.
  bool usable() const {
    return termination == Termination::kConverged ||
           termination == Termination::kNoFurtherDecrease ||
           termination == Termination::kMaxIterations;
  }
  // One line: termination, iterations, cost before → after.
  std::string brief_report() const;
};

// Minimizes S from x (size num_parameters(); overwritten with the result).
LmSummary minimize(const LeastSquaresProblem& problem, const LmOptions& options, double* x,
                   const IterationCallback& callback = {});

}  // namespace kessel::optim
