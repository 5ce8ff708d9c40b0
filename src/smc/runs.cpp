#include "smc/runs.hpp"

#include <algorithm>
#include <atomic>
#include <exception>
#include <condition_variable>
#include <limits>
#include <memory>
#include <mutex>
#include <thread>

#include "smc/rng.hpp"

namespace kessel::smc {

std::uint64_t run_seed(std::uint64_t seed, int k) {
  if (k == 0) return seed;
  return stream_key(seed, StreamPurpose::kRun, static_cast<std::uint64_t>(k), 0, 0);
}

namespace {

// One run's batch call, waiting in the merger.
struct Request {
  int run;
  const LogLikelihood* target;
  const Eigen::Ref<const Eigen::MatrixXd>* theta;
  Eigen::Ref<Eigen::VectorXd>* loglik;
  const BatchContext* ctx;
  bool done = false;
  std::exception_ptr error;  // what its evaluation threw, rethrown to the run
};

// Requests that can share one evaluate_batch call: same target, dimension and payload shapes.
bool same_kind(const Request& a, const Request& b) {
  auto rows = [](const Eigen::MatrixXd* m) { return m != nullptr ? m->rows() : Eigen::Index{-1}; };
  const BatchPayloads &p = a.ctx->payloads, &q = b.ctx->payloads;
  return a.target == b.target && a.theta->rows() == b.theta->rows() && rows(p.out) == rows(q.out) &&
         rows(p.handoff) == rows(q.handoff);
}

// One evaluate_batch call with `threads` threads for requests of one kind: columns, handoffs and
// payloads concatenated in request order, results copied back. It carries the first request's
// stage and move.
void evaluate_joint(const std::vector<Request*>& group, WorkspacePool& workspaces) {
  if (group.empty() || group.front() == nullptr) return;
  const Request& first = *group.front();
  const BatchPayloads& p = first.ctx->payloads;
  BatchContext ctx{first.ctx->stage, first.ctx->move, workspaces.threads(), p, &workspaces};
  if (group.size() == 1) {
    first.target->evaluate_batch(*first.theta, *first.loglik, ctx);
    return;
  }
  Eigen::Index n = 0;
  for (const Request* r : group) n += r->theta->cols();
  Eigen::MatrixXd theta(first.theta->rows(), n);
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(p.out != nullptr ? p.out->rows() : 0, p.out != nullptr ? n : 0);
  Eigen::MatrixXd handoff(p.handoff != nullptr ? p.handoff->rows() : 0, p.handoff != nullptr ? n : 0);
  Eigen::Index at = 0;
  for (const Request* r : group) {
    const Eigen::Index m = r->theta->cols();
    theta.middleCols(at, m) = *r->theta;
    if (handoff.size() > 0) handoff.middleCols(at, m) = r->ctx->payloads.handoff->leftCols(m);
    at += m;
  }
  if (p.out != nullptr) ctx.payloads.out = &out;
  if (p.handoff != nullptr) ctx.payloads.handoff = &handoff;
  Eigen::VectorXd values(n);
  first.target->evaluate_batch(theta, values, ctx);
  at = 0;
  for (const Request* r : group) {
    const Eigen::Index m = r->theta->cols();
    *r->loglik = values.segment(at, m);
    if (p.out != nullptr) r->ctx->payloads.out->leftCols(m) = out.middleCols(at, m);
    at += m;
  }
}

// The requests of one round (one per live run, in run order), one joint call per kind; a joint
// call that throws is redone request by request, and what a request's own call throws goes to
// its run, as it would from the run's own batch call.
void evaluate_round(const std::vector<Request*>& round, WorkspacePool& workspaces) {
  std::vector<bool> taken(round.size(), false);
  for (std::size_t i = 0; i < round.size(); ++i) {
    if (taken[i]) continue;
    std::vector<Request*> group;
    for (std::size_t j = i; j < round.size(); ++j)
      if (!taken[j] && same_kind(*round[i], *round[j])) group.push_back(round[j]), taken[j] = true;
    try {
      evaluate_joint(group, workspaces);
    } catch (...) {
      for (Request* r : group) {
        try {
          evaluate_joint({r}, workspaces);
        } catch (...) {
          r->error = std::current_exception();
        }
      }
    }
  }
}

// Joins the runs' batches (runs.hpp): a run's batch call waits until every live run has one
// waiting; then one evaluator thread (which alone runs the likelihood's OpenMP teams) evaluates
// them, sorted by run, and wakes the runs. Which requests meet, and in which order, depends only
// on the runs' own sequences of calls, not on timing.
class BatchMerger {
 public:
  BatchMerger(int live, int threads) : live_(live), workspaces_(threads), evaluator_([this] { serve(); }) {}
  ~BatchMerger() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      shutdown_ = true;
    }
    wake_.notify_all();
    evaluator_.join();
  }
  BatchMerger(const BatchMerger&) = delete;
  BatchMerger& operator=(const BatchMerger&) = delete;

  void evaluate(int run, const LogLikelihood& target, const Eigen::Ref<const Eigen::MatrixXd>& theta,
                Eigen::Ref<Eigen::VectorXd>& loglik, const BatchContext& ctx) {
    Request request{run, &target, &theta, &loglik, &ctx, false, nullptr};
    std::unique_lock<std::mutex> lock(mutex_);
    pending_.push_back(&request);
    start_round_if_complete();
    wake_.wait(lock, [&] { return request.done; });
    if (request.error) std::rethrow_exception(request.error);
  }

  // A run that has ended: no more requests from it.
  void leave() {
    std::lock_guard<std::mutex> lock(mutex_);
    --live_;
    start_round_if_complete();
  }

 private:
  // With the mutex held: every live run waiting and no round under way → hand them over.
  void start_round_if_complete() {
    if (busy_ || pending_.empty() || static_cast<int>(pending_.size()) < live_) return;
    round_.swap(pending_);
    std::sort(round_.begin(), round_.end(), [](const Request* a, const Request* b) { return a->run < b->run; });
    busy_ = true;
    wake_.notify_all();
  }

  void serve() {
    std::unique_lock<std::mutex> lock(mutex_);
    for (;;) {
      wake_.wait(lock, [&] { return shutdown_ || (busy_ && !round_.empty()); });
      if (round_.empty()) return;  // shut down with no round waiting
      lock.unlock();
      evaluate_round(round_, workspaces_);
      lock.lock();
      for (Request* r : round_) r->done = true;
      round_.clear();
      busy_ = false;
      start_round_if_complete();
      wake_.notify_all();
    }
  }

  std::mutex mutex_;
  std::condition_variable wake_;
  std::vector<Request*> pending_, round_;
  int live_;
  WorkspacePool workspaces_;  // the evaluator thread's team's
  bool busy_ = false, shutdown_ = false;
  std::thread evaluator_;  // last member: started after the others exist
};

// What one run's engine sees: the likelihood (and its surrogate), with every batch call going
// through the merger.
class MergedLikelihood final : public LogLikelihood {
 public:
  MergedLikelihood(const LogLikelihood& base, BatchMerger& merger, int run) : base_(base), merger_(merger), run_(run) {
    if (base.surrogate() != nullptr) surrogate_ = std::make_unique<MergedLikelihood>(*base.surrogate(), merger, run);
  }
  double evaluate(const double* theta, int d, Workspace* workspace) const override {
    return base_.evaluate(theta, d, workspace);
  }
  std::unique_ptr<Workspace> make_workspace() const override { return base_.make_workspace(); }
  int payload_size() const override { return base_.payload_size(); }
  double evaluate_with_payload(const double* theta, int d, Workspace* workspace, double* payload,
                               const double* handoff) const override {
    return base_.evaluate_with_payload(theta, d, workspace, payload, handoff);
  }
  const LogLikelihood* surrogate() const override { return surrogate_.get(); }
  double surrogate_cost() const override { return base_.surrogate_cost(); }
  int handoff_size() const override { return base_.handoff_size(); }
  void evaluate_batch(const Eigen::Ref<const Eigen::MatrixXd>& theta, Eigen::Ref<Eigen::VectorXd> loglik,
                      const BatchContext& ctx) const override {
    merger_.evaluate(run_, base_, theta, loglik, ctx);
  }

 private:
  const LogLikelihood& base_;
  BatchMerger& merger_;
  int run_;
  std::unique_ptr<MergedLikelihood> surrogate_;
};

// The runs' callbacks, serialized: the stage callback sees each run's last completed state, and
// a stop stops every run at its next stage boundary.
class RunsCoordinator {
 public:
  RunsCoordinator(const RunsCallbacks& callbacks, const std::vector<SmcState>& start)
      : callbacks_(callbacks), latest_(callbacks.stage ? start : std::vector<SmcState>{}) {}

  SmcCallbacks for_run(int k) {
    SmcCallbacks c;
    if (callbacks_.progress)
      c.progress = [this, k](const StageRecord& r) {
        std::lock_guard<std::mutex> lock(mutex_);
        callbacks_.progress(k, r);
      };
    c.stage = [this, k](const SmcState& s) { return stage(k, s); };
    return c;
  }
  void stop_all() { stop_ = true; }

 private:
  bool stage(int k, const SmcState& s) {
    if (!callbacks_.stage) return !stop_;
    std::lock_guard<std::mutex> lock(mutex_);
    latest_[static_cast<std::size_t>(k)] = s;
    std::vector<const SmcState*> view;
    for (const SmcState& x : latest_) view.push_back(&x);
    if (!callbacks_.stage(view)) stop_ = true;
    return !stop_;
  }

  const RunsCallbacks& callbacks_;
  std::mutex mutex_;
  std::vector<SmcState> latest_;  // each run's last completed state (with a stage callback)
  std::atomic<bool> stop_{false};
};

// The result of the runs: the first run (by index) that failed for another reason than a stop
// gives the status; else a stop; else converged.
void combine(const std::vector<SmcResult>& results, RunsResult& out) {
  const int runs = static_cast<int>(results.size());
  out.status = SmcStatus::kConverged;
  for (int k = 0; k < runs; ++k) {
    const SmcResult& r = results[static_cast<std::size_t>(k)];
    if (r.converged() || r.status == SmcStatus::kStopped || out.status != SmcStatus::kConverged) continue;
    out.status = r.status;
    out.message = runs > 1 ? "run " + std::to_string(k) + ": " + r.message : r.message;
  }
  if (out.status != SmcStatus::kConverged) return;
  for (const SmcResult& r : results)
    if (r.status == SmcStatus::kStopped) {
      out.status = SmcStatus::kStopped;
      out.message = r.message;
      return;
    }
}

}  // namespace

RunsResult run_independent(const Prior& prior, const LogLikelihood& loglik, const SmcOptions& options,
                           int runs, std::vector<SmcState> start, const RunsCallbacks& callbacks) {
  RunsResult out;
  if (runs < 1 || (!start.empty() && static_cast<int>(start.size()) != runs)) {
    out.status = SmcStatus::kInvalidState;
    out.message = "runs = " + std::to_string(runs) + " with " + std::to_string(start.size()) + " states to resume";
    return out;
  }
  start.resize(static_cast<std::size_t>(runs));
  // The batches use all threads (on the merger's evaluator); a run's own loops (proposals,
  // whitening, acceptance) a share, so that K runs keep about that many threads busy.
  const int threads = resolve_threads(options.threads);
  out.threads = threads;
  BatchMerger merger(runs, threads);
  std::vector<std::unique_ptr<MergedLikelihood>> merged;
  for (int k = 0; k < runs; ++k) merged.push_back(std::make_unique<MergedLikelihood>(loglik, merger, k));
  RunsCoordinator coordinator(callbacks, start);
  std::vector<SmcResult> results(static_cast<std::size_t>(runs));
  std::vector<std::exception_ptr> errors(static_cast<std::size_t>(runs));
  auto one_run = [&](int k) {
    try {
      SmcOptions o = options;
      o.seed = run_seed(options.seed, k);
      o.threads = std::max(1, threads / runs);
      const SmcState& s = start[static_cast<std::size_t>(k)];
      const LogLikelihood& l = *merged[static_cast<std::size_t>(k)];
      results[static_cast<std::size_t>(k)] = s.stage >= 0 ? resume(s, prior, l, o, coordinator.for_run(k))
                                                           : run(prior, l, o, coordinator.for_run(k));
    } catch (...) {  // e.g. a checkpoint that cannot be written: the others stop, then it is rethrown
      errors[static_cast<std::size_t>(k)] = std::current_exception();
      coordinator.stop_all();
    }
    merger.leave();
  };
  std::vector<std::thread> started;
  int k = 1;
  try {
    for (; k < runs; ++k) started.emplace_back(one_run, k);
  } catch (...) {  // a thread that cannot be created: the started runs stop, the others never start
    errors[static_cast<std::size_t>(k)] = std::current_exception();
    coordinator.stop_all();
    for (int j = k; j < runs; ++j) merger.leave();
  }
  if (k == runs) one_run(0);
  else merger.leave();  // run 0 never starts either
  for (std::thread& t : started) t.join();
  for (const std::exception_ptr& e : errors)
    if (e) std::rethrow_exception(e);
  combine(results, out);
  for (SmcResult& r : results) out.states.push_back(std::move(r.state));
  return out;
}

}  // namespace kessel::smc
