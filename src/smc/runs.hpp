#pragma once
// K independent SMC runs of one problem ("chains", for the diagnostics across runs of
// diagnostics.hpp and an error bar on log Z). Run k is an ordinary run (sampler.hpp) with
// options.particles particles and the seed run_seed(options.seed, k): run 0 keeps the seed, so
// one run is the plain run, and every run is reproducible on its own.
//
// The runs go one after the other, each with all of options.threads: a batch of one run holds
// N proposals, which keeps the threads busy (the mean thread utilization is in the
// calibration's summary), and a run is a unit a checkpoint can hold.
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
  // After every completed stage of run `run`.
  std::function<void(int run, const StageRecord&)> progress;
  // After every completed stage of any run, with every run's state (finished, current, and empty
  // ones not yet started). Returning false stops with SmcStatus::kStopped.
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
