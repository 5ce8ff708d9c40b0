#include "smc/runs.hpp"

#include <algorithm>
#include <atomic>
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
  const LogLikelihood* target;
  const Eigen::Ref<const Eigen::MatrixXd>* theta;
  Eigen::Ref<Eigen::VectorXd>* loglik;
  const BatchContext* ctx;
  bool done = false;
};

// Requests that can share one evaluate_batch call: same target, dimension, threads and payload
// shapes.
bool same_kind(const Request& a, const Request& b) {
  auto rows = [](const Eigen::MatrixXd* m) { return m != nullptr ? m->rows() : Eigen::Index{-1}; };
  const BatchPayloads &p = a.ctx->payloads, &q = b.ctx->payloads;
  return a.target == b.target && a.theta->rows() == b.theta->rows() && a.ctx->threads == b.ctx->threads &&
         rows(p.out) == rows(q.out) && rows(p.handoff) == rows(q.handoff);
}

// One evaluate_batch call for requests of one kind: columns, handoffs and payloads concatenated
// in request order, results copied back. The call carries the first request's stage and move.
void evaluate_joint(const std::vector<Request*>& group) {
  if (group.empty() || group.front() == nullptr) return;
  const Request& first = *group.front();
  if (group.size() == 1) {
    first.target->evaluate_batch(*first.theta, *first.loglik, *first.ctx);
    return;
  }
  Eigen::Index n = 0;
  for (const Request* r : group) n += r->theta->cols();
  const BatchPayloads& p = first.ctx->payloads;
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
  BatchContext ctx{first.ctx->stage, first.ctx->move, first.ctx->threads};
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

// Joins the runs' batches (runs.hpp): a run's batch call waits until every live run has one
// waiting; the last to arrive evaluates them, one joint call per kind, and wakes the others.
// Which requests meet depends only on the runs' own sequences of calls, not on timing.
class BatchMerger {
 public:
  explicit BatchMerger(int live) : live_(live) {}

  void evaluate(const LogLikelihood& target, const Eigen::Ref<const Eigen::MatrixXd>& theta,
                Eigen::Ref<Eigen::VectorXd>& loglik, const BatchContext& ctx) {
    Request request{&target, &theta, &loglik, &ctx};
    std::unique_lock<std::mutex> lock(mutex_);
    pending_.push_back(&request);
    while (!request.done) {
      if (!busy_ && static_cast<int>(pending_.size()) == live_)
        evaluate_pending(lock);
      else
        wake_.wait(lock);
    }
  }

  // A run that has ended: no more requests from it.
  void leave() {
    std::lock_guard<std::mutex> lock(mutex_);
    --live_;
    wake_.notify_all();
  }

 private:
  void evaluate_pending(std::unique_lock<std::mutex>& lock) {
    std::vector<Request*> round;
    round.swap(pending_);
    busy_ = true;
    lock.unlock();
    std::vector<bool> taken(round.size(), false);
    for (std::size_t i = 0; i < round.size(); ++i) {
      if (taken[i]) continue;
      std::vector<Request*> group;
      for (std::size_t j = i; j < round.size(); ++j)
        if (!taken[j] && same_kind(*round[i], *round[j])) group.push_back(round[j]), taken[j] = true;
      try {
        evaluate_joint(group);
      } catch (...) {  // a failed batch: every column failed (likelihood.hpp)
        for (Request* r : group) r->loglik->setConstant(std::numeric_limits<double>::quiet_NaN());
      }
    }
    lock.lock();
    for (Request* r : round) r->done = true;
    busy_ = false;
    wake_.notify_all();
  }

  std::mutex mutex_;
  std::condition_variable wake_;
  std::vector<Request*> pending_;
  int live_;
  bool busy_ = false;
};

// What one run's engine sees: the likelihood (and its surrogate), with every batch call going
// through the merger.
class MergedLikelihood final : public LogLikelihood {
 public:
  MergedLikelihood(const LogLikelihood& base, BatchMerger& merger) : base_(base), merger_(merger) {
    if (base.surrogate() != nullptr) surrogate_ = std::make_unique<MergedLikelihood>(*base.surrogate(), merger);
  }
  double evaluate(const double* theta, int d, int thread_id) const override {
    return base_.evaluate(theta, d, thread_id);
  }
  int payload_size() const override { return base_.payload_size(); }
  double evaluate_with_payload(const double* theta, int d, int thread_id, double* payload,
                               const double* handoff) const override {
    return base_.evaluate_with_payload(theta, d, thread_id, payload, handoff);
  }
  const LogLikelihood* surrogate() const override { return surrogate_.get(); }
  double surrogate_cost() const override { return base_.surrogate_cost(); }
  int handoff_size() const override { return base_.handoff_size(); }
  void evaluate_batch(const Eigen::Ref<const Eigen::MatrixXd>& theta, Eigen::Ref<Eigen::VectorXd> loglik,
                      const BatchContext& ctx) const override {
    merger_.evaluate(base_, theta, loglik, ctx);
  }

 private:
  const LogLikelihood& base_;
  BatchMerger& merger_;
  std::unique_ptr<MergedLikelihood> surrogate_;
};

// The runs' callbacks, serialized: the stage callback sees each run's last completed state, and
// a stop stops every run at its next stage boundary.
class RunsCoordinator {
 public:
  RunsCoordinator(const RunsCallbacks& callbacks, const std::vector<SmcState>& start)
      : callbacks_(callbacks), latest_(start) {}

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
 private:
  bool stage(int k, const SmcState& s) {
    std::lock_guard<std::mutex> lock(mutex_);
    latest_[static_cast<std::size_t>(k)] = s;
    bool go_on = true;
    if (callbacks_.stage) {
      std::vector<const SmcState*> view;
      for (const SmcState& x : latest_) view.push_back(&x);
      go_on = callbacks_.stage(view);
    }
    if (!go_on) stop_ = true;
    return !stop_;
  }

  const RunsCallbacks& callbacks_;
  std::mutex mutex_;
  std::vector<SmcState> latest_;
  std::atomic<bool> stop_{false};
};

// The result of the runs: the first run (by index) that failed for another reason than a stop
// gives the status; else a stop; else converged.
void combine(const std::vector<SmcResult>& results, RunsResult& out) {
  const int runs = static_cast<int>(results.size());
  out.status = SmcStatus::kConverged;
  for (int k = 0; k < runs; ++k) {
    const SmcResult& r = results[static_cast<std::size_t>(k)];
    out.threads = r.threads;
    if (r.converged() || out.status != SmcStatus::kConverged) continue;
    if (r.status == SmcStatus::kStopped) continue;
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
  BatchMerger merger(runs);
  const MergedLikelihood merged(loglik, merger);
  RunsCoordinator coordinator(callbacks, start);
  std::vector<SmcResult> results(static_cast<std::size_t>(runs));
  auto one_run = [&](int k) {
    SmcOptions o = options;
    o.seed = run_seed(options.seed, k);
    const SmcState& s = start[static_cast<std::size_t>(k)];
    SmcResult& r = results[static_cast<std::size_t>(k)];
    r = s.stage >= 0 ? resume(s, prior, merged, o, coordinator.for_run(k)) : run(prior, merged, o, coordinator.for_run(k));
    merger.leave();
  };
  std::vector<std::thread> threads;
  for (int k = 1; k < runs; ++k) threads.emplace_back(one_run, k);
  one_run(0);
  for (std::thread& t : threads) t.join();
  combine(results, out);
  for (SmcResult& r : results) out.states.push_back(std::move(r.state));
  return out;
}

}  // namespace kessel::smc
