#pragma once
// The SMC sampler with adaptive tempering (paper section 2.1.3 and appendix C).
//
// Stage 0 draws N particles from the prior and evaluates them. Stage s ≥ 1:
//   1. chooses ζ_s by the ESS criterion (tempering.hpp) and reweights w_i ← w_i L(θ_i)^δ,
//      adding log Σ W_i L(θ_i)^δ to log Z;
//   2. fits the MCMC proposals to the weighted cloud (cloud.hpp);
//   3. resamples if ESS < resample_threshold·N (resampling.hpp);
//   4. moves every particle with the π_ζs-invariant kernel (mcmc.hpp), adaptively many times;
// until ζ = 1 (the stage at ζ = 1 also moves, so the output is equally weighted when it was
// resampled). See src/smc/README.md.
//
// Multifidelity tempering (SmcOptions::surrogate_tempering, a likelihood with a surrogate ℓ̃):
// the stages above run on ℓ̃ alone (ℓ only where ℓ̃ fails), targeting π̃_ζ ∝ p·L̃^ζ, so they cost
// one ℓ̃ call per proposal. Then, at ζ = 1, a fidelity exponent β takes the cloud from π̃_1 to
// π = π_β=1 through π_β ∝ p·L̃^(1−β)·L^β: the first such stage (the bridge) evaluates ℓ for
// every particle (from its surrogate's handoff); each stage chooses β by the same ESS rule on the
// incremental weights (L/L̃)^δ, adds their log mean to log Z, resamples and moves with delayed
// acceptance at β (mcmc.hpp), until β = 1. Any ℓ̃ gives consistent estimates of the posterior and
// of Z as N grows (an SMC sampler on another path of distributions); a close ℓ̃ reaches β = 1 in
// one stage with ESS ≈ N. The full ℓ is then computed only where ℓ̃ fails, at the bridge and in the
// β stages' moves. The ζ stages call ℓ̃ (and ℓ where it fails) per particle through the default
// batch loop, not through an evaluate_batch() override of either likelihood.
//
// Reproducibility: one seed gives bit-identical results for any thread count (streams per
// (seed, stage, move, particle); reductions on one thread in fixed order), and resume() from the
// state after stage k gives bit-identically the uninterrupted result (timings aside).
//
// Errors: invalid options, a state that does not fit, or a likelihood that fails on every prior
// draw end the run with a status and message; nothing is thrown and nothing is printed.

#include <functional>
#include <string>

#include "smc/likelihood.hpp"
#include "smc/options.hpp"
#include "smc/prior.hpp"
#include "smc/state.hpp"

namespace kessel::smc {

enum class SmcStatus {
  kConverged,       // ζ reached 1
  kStopped,         // the stage callback asked to stop; resume from result.state
  kMaxStages,       // options.max_stages stages without reaching ζ = 1
  kAllFailed,       // every prior draw's likelihood evaluation failed
  kInvalidOptions,  // options.validate() failed
  kInvalidState,    // resume(): the state does not fit the prior or the options
};

std::string_view to_string(SmcStatus status);

struct SmcCallbacks {
  // After every completed stage (including stage 0), e.g. for a progress line.
  std::function<void(const StageRecord&)> progress;
  // After every completed stage with the full state (e.g. to write a checkpoint). Returning
  // false stops the run with SmcStatus::kStopped.
  std::function<bool(const SmcState&)> stage;
};

struct SmcResult {
  SmcStatus status = SmcStatus::kInvalidOptions;
  std::string message;  // why, if not converged
  int threads = 0;      // OpenMP threads used
  SmcState state;       // final (or last completed) state

  bool converged() const { return status == SmcStatus::kConverged; }
  const ParticleCloud& particles() const { return state.particles; }
  double log_evidence() const { return state.log_evidence; }
  const std::vector<StageRecord>& stages() const { return state.records; }
  // One paragraph: status, stages, ζ path length, log Z, evaluations, failures, timings.
  std::string brief_report() const;
  // One line per stage, as a progress callback might print it.
  static std::string stage_line(const StageRecord& record);
};

SmcResult run(const Prior& prior, const LogLikelihood& loglik, const SmcOptions& options,
              const SmcCallbacks& callbacks = {});

// Continues from a state delivered by a stage callback (or result.state of a stopped run). The
// prior, likelihood and options must be those of the original run for the bit-identical
// guarantee. Refused with kInvalidState and a message naming the field: another seed, particle
// count or dimension, a per-particle array without N entries (ℓ̃ and payloads may be absent), or
// another value of an option the path depends on (SmcState::options; threads and max_stages may
// differ).
SmcResult resume(const SmcState& state, const Prior& prior, const LogLikelihood& loglik,
                 const SmcOptions& options, const SmcCallbacks& callbacks = {});

}  // namespace kessel::smc
