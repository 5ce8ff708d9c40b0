#pragma once
// The complete state of an SMC run after a completed stage: everything the remaining stages
// depend on, so that resume(state) continues bit for bit as the uninterrupted run would
// (sampler.hpp). A plain value type; a checkpoint writer stores every field.

#include <cstdint>
#include <vector>

#include "smc/cloud.hpp"
#include "smc/mcmc.hpp"
#include "smc/options.hpp"
#include "smc/rng.hpp"

namespace kessel::smc {

// What one stage did. Stage 0 is the draw from the prior (ζ = 0, no moves).
struct StageRecord {
  int stage = 0;
  double zeta = 0.0;                   // ζ after this stage's reweighting
  double beta = 1.0;                   // fidelity exponent β after it (SmcOptions::surrogate_tempering)
  double ess = 0.0;                    // ESS after reweighting, before resampling
  bool resampled = false;
  int mcmc_steps = 0;                  // moves made
  double acceptance_rate = 0.0;        // accepted / proposals over the stage's moves
  double rw_acceptance = 0.0;          // per kernel (0 if the kernel made no proposal)
  double imh_acceptance = 0.0;
  double imh_share = 0.0;              // share of independent proposals over the stage
  double rw_scale = 0.0;               // λ used by the last move
  double decorrelation = 0.0;          // D, see SmcOptions::decorrelation_target
  long evaluations = 0;                // likelihood calls
  long failed_evaluations = 0;         // of which failed
  long outside_support = 0;            // proposals rejected without a call
  long surrogate_evaluations = 0;      // delayed acceptance: calls of the surrogate ℓ̃
  long screened = 0;                   // ... proposals it rejected (no call of ℓ)
  double log_evidence_increment = 0.0; // log of the mean incremental weight
  double log_evidence = 0.0;           // running log Z after this stage
  double seconds = 0.0;                // wall time of the stage
  double likelihood_seconds = 0.0;     // of which inside evaluate_batch() (joined runs: waits included)
};

struct SmcState {
  int stage = -1;  // last completed stage (0 = prior draw); −1 = empty state
  double zeta = 0.0;
  // Fidelity exponent: the target is p·L̃^(ζ(1−β))·L^(ζβ) (SmcOptions::surrogate_tempering); 1
  // without surrogate tempering. While β = 0 the cloud's log_likelihood holds ℓ̃ (ℓ where ℓ̃
  // failed) and surrogate_log_likelihood is unused; from the bridge on they hold ℓ and ℓ̃.
  double beta = 1.0;
  double log_evidence = 0.0;  // Σ of the stages' increments
  ParticleCloud particles;
  KernelAdaptation adaptation;
  // RNG derivation: every stream is a pure function of (seed, purpose, stage, move, index), so
  // the seed and the derivation version are all the RNG state there is.
  std::uint64_t seed = 0;
  int stream_version = kStreamDerivationVersion;
  // The options of the run that made this state; resume() refuses other values of those the
  // path depends on (all but threads and max_stages).
  SmcOptions options;
  std::vector<StageRecord> records;  // one per completed stage, in order

  bool finished() const { return stage >= 1 && zeta >= 1.0 && beta >= 1.0; }
  long evaluations() const;
  long failed_evaluations() const;
  long outside_support() const;
  long surrogate_evaluations() const;
  double seconds() const;
  double likelihood_seconds() const;
};

}  // namespace kessel::smc
