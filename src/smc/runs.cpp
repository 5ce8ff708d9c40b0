#include "smc/runs.hpp"

#include "smc/rng.hpp"

namespace kessel::smc {

std::uint64_t run_seed(std::uint64_t seed, int k) {
  if (k == 0) return seed;
  return stream_key(seed, StreamPurpose::kRun, static_cast<std::uint64_t>(k), 0, 0);
}

RunsResult run_independent(const Prior& prior, const LogLikelihood& loglik, const SmcOptions& options,
                           int runs, std::vector<SmcState> start, const RunsCallbacks& callbacks) {
  RunsResult out;
  if (runs < 1 || (!start.empty() && static_cast<int>(start.size()) != runs)) {
    out.status = SmcStatus::kInvalidState;
    out.message = "runs = " + std::to_string(runs) + " with " + std::to_string(start.size()) + " states to resume";
    return out;
  }
  start.resize(static_cast<std::size_t>(runs));
  out.states = std::move(start);
  std::vector<const SmcState*> view(out.states.size());
  for (std::size_t k = 0; k < view.size(); ++k) view[k] = &out.states[k];
  for (int k = 0; k < runs; ++k) {
    SmcOptions o = options;
    o.seed = run_seed(options.seed, k);
    SmcCallbacks c;
    if (callbacks.progress) c.progress = [&, k](const StageRecord& r) { callbacks.progress(k, r); };
    bool stop = false;  // a stop asked for at a run's last stage ends before the next run
    if (callbacks.stage)
      c.stage = [&, k](const SmcState& s) {
        view[static_cast<std::size_t>(k)] = &s;
        const bool go_on = callbacks.stage(view);
        view[static_cast<std::size_t>(k)] = &out.states[static_cast<std::size_t>(k)];
        stop = stop || !go_on;
        return go_on;
      };
    SmcState& state = out.states[static_cast<std::size_t>(k)];
    SmcResult r = state.stage >= 0 ? resume(state, prior, loglik, o, c) : run(prior, loglik, o, c);
    out.threads = r.threads;
    state = std::move(r.state);
    if (!r.converged()) {
      out.status = r.status;
      out.message = runs > 1 ? "run " + std::to_string(k) + ": " + r.message : r.message;
      return out;
    }
    if (stop && k + 1 < runs) {
      out.status = SmcStatus::kStopped;
      out.message = "stopped by the stage callback after run " + std::to_string(k);
      return out;
    }
  }
  out.status = SmcStatus::kConverged;
  return out;
}

}  // namespace kessel::smc
