#pragma once
// Options of an SMC run (paper section 2.1.3 and appendix C). Every field has its default here;
// validate() checks them once before a run and names the offending field.

#include <cstdint>
#include <string>
#include <string_view>

#include "smc/resampling.hpp"

namespace kessel::smc {

// The rejuvenation kernel K (paper appendix C, "Rejuvenate"); each is π_ζ-invariant Metropolis–
// Hastings, and a proposal outside the prior support is rejected without a likelihood call.
enum class KernelType {
  // Gaussian random walk θ' = θ + λ L z, L Lᵀ = weighted cloud covariance, z ~ N(0, I); the
  // scale λ starts at 2.38/√d and is adapted towards rw_target_acceptance.
  kRandomWalk,
  // Independent MH: θ' ~ N(m, h² S) truncated to the prior support (by up to 8 tries), with
  // (m, S) the weighted cloud mean and covariance, h = imh_inflation.
  kIndependent,
  // Per particle and move, independent MH with probability p, else random walk (a mixture of
  // π-invariant kernels with state-independent weights is π-invariant). p is adapted after
  // every move to the kernels' measured jump distance per likelihood evaluation, within
  // [min_kernel_share, 1 − min_kernel_share]: near 1 on unimodal targets, where the fitted
  // Gaussian is an excellent proposal, lower where it is poor (multimodal, curved). An
  // independent proposal is Student-t t_5(m, h²S) with probability τ, else N(m, h²S); τ follows
  // the same rule between the two families (higher on heavy-tailed targets).
  kMixture,
};

std::string_view to_string(KernelType kernel);
// Parses "rw", "independent", "mixture"; false for anything else.
bool parse_kernel_type(std::string_view name, KernelType* kernel);

struct SmcOptions {
  // N, the number of particles.
  int particles = 10000;
  // α: the next exponent makes the conditional ESS of the incremental weights α·N.
  double ess_target = 0.5;
  // Resample when ESS < resample_threshold·N after reweighting; 1 resamples at every stage (as
  // `particles` does). In (0, 1].
  double resample_threshold = 1.0;
  ResamplingScheme resampling = ResamplingScheme::kSystematic;
  KernelType kernel = KernelType::kMixture;

  // Waste-free SMC (Dau & Chopin 2022, JRSS-B 84:114): P = waste_free ≥ 2 resamples
  // M = ⌈N/P⌉ particles at every stage and runs each for P − 1 MCMC moves, keeping every state
  // (chain j's states are particles jP … jP + P − 1; the last chain is cut at N): the next cloud
  // is the N states, equally weighted. Every stage then makes P − 1 moves of M particles, and the
  // adaptive-move fields below and resample_threshold do not apply. 0 = the standard stage:
  // resample N, then mcmc_steps moves of all N.
  int waste_free = 0;
  // MCMC moves per stage: 0 = adaptive, > 0 = exactly that many (the peer uses 2).
  int mcmc_steps = 0;
  // Adaptive moves: after each move the stage's decorrelation D = Σ_moves mean_i J_i is updated,
  // J_i = ‖L⁻¹(θ_i' − θ_i)‖² / (2d) for an accepted move and 0 otherwise (L from the stage's
  // weighted cloud covariance; an independent fresh draw has E[J] = 1). The stage stops moving
  // when D ≥ decorrelation_target (or final_decorrelation_target at ζ = 1, whose particles are
  // the output), after at least min_mcmc_steps and at most max_mcmc_steps moves.
  double decorrelation_target = 0.5;
  double final_decorrelation_target = 1.5;
  int min_mcmc_steps = 1;
  int max_mcmc_steps = 20;

  // Random walk: acceptance rate the scale λ is steered to (after every move,
  // λ ← λ · Φ⁻¹(a*/2) / Φ⁻¹(a/2), the ratio clipped to [1/2, 2]); in (0, 1).
  double rw_target_acceptance = 0.3;
  // Independent MH: proposal N(m, h² S) with h = imh_inflation ≥ 1. Inflation costs acceptance
  // fast as d grows, which increases the error of log Z and its spread over seeds (measured,
  // 10-D Gaussian, N = 3000, one move per stage: log Z error +0.03 ± 0.05 at h = 1,
  // −0.20 ± 0.22 at h = 1.1, −0.6 ± 0.6 at h = 1.2); a light-tailed
  // proposal only slows mixing in heavier tails, where the random-walk share takes over.
  double imh_inflation = 1.0;
  // Mixture: each kernel's share never drops below this; in [0, 0.5].
  double min_kernel_share = 0.05;

  // Multifidelity tempering (needs a likelihood with a surrogate ℓ̃; ignored without one): ζ runs
  // 0 → 1 on π̃_ζ ∝ p·L̃^ζ with ℓ̃ alone, then the fidelity exponent β runs 0 → 1 at ζ = 1 on
  // π_β ∝ p·L̃^(1−β)·L^β by the same ESS rule (incremental weights (L/L̃)^δβ), moving with delayed
  // acceptance; see sampler.hpp. false: every stage targets p·L^ζ (β = 1 throughout). With it,
  // final_decorrelation_target applies to the ζ = 1 stage on ℓ̃ and to the stage that reaches
  // β = 1, unless that stage is a bridge straight to β = 1 whose resampling copied ≤ 5 % of
  // the particles.
  bool surrogate_tempering = false;

  // Seed of every random stream (see rng.hpp).
  std::uint64_t seed = 1;
  // OpenMP threads for the proposals and the default batch evaluation; 0 = omp_get_max_threads().
  int threads = 0;
  // Stop with SmcStatus::kMaxStages if ζ has not reached 1 after this many stages.
  int max_stages = 500;

  // True iff every field is in range; otherwise writes "field = value: rule" to *why (if
  // non-null).
  bool validate(std::string* why) const;
};

}  // namespace kessel::smc
