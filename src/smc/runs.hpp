#pragma once
// K independent SMC runs of one problem ("chains", for the diagnostics across runs of
// diagnostics.hpp and an error bar on log Z). Run k is an ordinary run (sampler.hpp) with
// options.particles particles and the seed run_seed(options.seed, k): run 0 keeps the seed, so
// one run is the plain run, and every run is reproducible on its own.
//
// The runs go together, one thread each, and their likelihood batches are joined: a run's batch
// call waits until every unfinished run has one, then one evaluator thread evaluates them in run
// order, as one batch per kind (ℓ, the surrogate ℓ̃; with the same payload shapes), with all of
// options.threads — so a batch holds all runs' proposals (K·N prior draws, K·M proposals of a
// move) and the likelihood sees one batch at a time, from one thread's OpenMP team, as from a
// single run. A run's own loops (proposals, acceptance) use ⌊threads/K⌋ threads (at least 1).
// Which batches meet depends only on the runs' sequences of calls, and every evaluation is a
// function of its θ (likelihood.hpp), so every run's result is the one it has alone, bit for
// bit (tested). A merged call carries the first request's stage and move; a merged call that
// throws is redone request by request, and only the run whose own request throws gets the
// exception, from its batch call, as alone. A run's
// StageRecord::likelihood_seconds includes the time its batches waited for the other runs'.
// The callbacks are called one at a time: the stage callback after every completed stage of any
// run, with each run's last completed state; when it returns false, every run stops at its next
// stage boundary. A run that ends without converging leaves the others to finish; the result
// names the first such run (by index). An exception in a run (e.g. from the stage callback)
// stops the others at their next stage boundary and is rethrown after they end.
//
// Resuming: `start` holds a state per run (from the stage callback): a finished run is kept as it
// is, a started one resumed, an empty one (stage −1) run from the beginning.

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "smc/sampler.hpp"

namespace kessel::smc {

// Seed of run k: the seed itself for k = 0, else a stream key of (seed, k) (rng.hpp).
std::uint64_t run_seed(std::uint64_t seed, int k);

struct RunsCallbacks {
  // After every completed stage of run `run` (one call at a time, runs interleaved).
  std::function<void(int run, const StageRecord&)> progress;
  // After every completed stage of any run, with every run's last completed state (finished ones,
  // and empty ones, stage −1, not yet past their prior draws). Returning false stops every run at
  // its next stage boundary, with SmcStatus::kStopped.
  std::function<bool(const std::vector<const SmcState*>&)> stage;
};

struct RunsResult {
  SmcStatus status = SmcStatus::kInvalidOptions;
  std::string message;            // why, if not converged (with the run's index)
  int threads = 0;
  std::vector<SmcState> states;   // one per run

  bool converged() const { return status == SmcStatus::kConverged; }
};

RunsResult run_independent(const Prior& prior, const LogLikelihood& loglik, const SmcOptions& options,
                           int runs, std::vector<SmcState> start = {}, const RunsCallbacks& callbacks = {});

}  // namespace kessel::smc
