#pragma once
// Adaptive tempering (paper appendix C, "Tempering"): the next exponent ζ' = ζ + δ of
// π_ζ'(θ) ∝ p(θ) L(θ)^ζ' is chosen so that the conditional effective sample size of the
// incremental weights u_i = L(θ_i)^δ,
//     CESS(δ) = N (Σ_i W_i u_i)² / Σ_i W_i u_i²            (Zhou, Johansen & Aston 2016),
// equals α·N. With equal weights W_i = 1/N (after resampling) CESS is the ordinary ESS of the
// incremental weights, the criterion of the paper and of `particles`' AdaptiveTempering.
// If δ = 1 − ζ keeps CESS ≥ α·N the step jumps straight to ζ' = 1.
//
// Failed particles (ℓ = −∞) get u = 0 for every δ > 0, so CESS(0⁺) = N·s with s the weight held
// by particles whose ℓ is finite; the target is then α·s·N (α of what survives), which keeps the
// step well defined when part of the prior has zero likelihood.
//
// The root of log CESS(δ) − log(α s N) is found by Halley's method safeguarded by bisection on a
// bracket [lo, hi] that always contains it (CESS(lo) > target ≥ CESS(hi)), starting from the
// small-δ expansion CESS/(sN) ≈ 1/(1 + δ² Var_W ℓ). Each iterate costs one pass with one exp per
// particle; it stops when CESS matches the target to 1e-6 relative (ESS = 5000 ± 0.005 for
// N = 10⁴), typically after 3 passes.

#include <Eigen/Core>

namespace kessel::smc {

struct TemperingStep {
  bool ok = false;             // false iff no particle with W_i > 0 has a finite ℓ
  double delta = 0.0;          // ζ' − ζ, in (0, max_delta]
  bool reached_max = false;    // δ = max_delta (ζ' = 1 when max_delta = 1 − ζ)
  double cess_fraction = 0.0;  // CESS(δ)/N
  double log_increment = 0.0;  // log Σ_i W_i exp(δ ℓ_i): this step's log-evidence increment
  int iterations = 0;          // passes over the particles
};

// W: normalized weights (Σ W = 1). loglik: ℓ_i (−∞ or NaN = failed). alpha ∈ (0, 1).
// If W_next is non-null it receives the normalized weights after the step,
// W_i L(θ_i)^δ / Σ_j W_j L(θ_j)^δ (0 for failed particles), from the last pass's exps.
TemperingStep next_tempering_step(const Eigen::Ref<const Eigen::VectorXd>& W,
                                  const Eigen::Ref<const Eigen::VectorXd>& loglik,
                                  double max_delta, double alpha,
                                  Eigen::VectorXd* W_next = nullptr);

}  // namespace kessel::smc
