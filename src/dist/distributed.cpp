// Rank 0's side of distributed.hpp: the setup of the ranks' copies and the queue of one batch.
#include "dist/distributed.hpp"

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <map>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <thread>

#include "dist/messages.hpp"
#include "dist/transport.hpp"

namespace kessel::dist {

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

class Spread;

}  // namespace

struct DistributedLikelihood::Shared {
  Options options;
  int ranks = 1;
  Clock::time_point born = Clock::now();
  SpreadStats stats;
  std::vector<std::string> warnings;
  std::unique_ptr<Spread> surrogate, full;
};

namespace {

// The local likelihood (kind 0) or its surrogate (kind 1), whose batches go through the queue.
class Spread final : public smc::LogLikelihood {
 public:
  Spread(const smc::LogLikelihood& local, int kind, DistributedLikelihood::Shared& shared, const Spread* surrogate)
      : local_(local), kind_(kind), shared_(shared), surrogate_(surrogate) {}
  double evaluate(const double* theta, int d, smc::Workspace* workspace) const override {
    return local_.evaluate(theta, d, workspace);
  }
  std::unique_ptr<smc::Workspace> make_workspace() const override { return local_.make_workspace(); }
  int payload_size() const override { return local_.payload_size(); }
  double evaluate_with_payload(const double* theta, int d, smc::Workspace* workspace, double* payload,
                               const double* handoff) const override {
    return local_.evaluate_with_payload(theta, d, workspace, payload, handoff);
  }
  const smc::LogLikelihood* surrogate() const override { return surrogate_; }
  double surrogate_cost() const override { return local_.surrogate_cost(); }
  int handoff_size() const override { return local_.handoff_size(); }
  void evaluate_batch(const Eigen::Ref<const Eigen::MatrixXd>& theta, Eigen::Ref<Eigen::VectorXd> loglik,
                      const smc::BatchContext& ctx) const override;

 private:
  const smc::LogLikelihood& local_;
  int kind_;
  DistributedLikelihood::Shared& shared_;
  const Spread* surrogate_;
};

// One evaluate_batch() call: a queue of the batch's columns. Rank r > 0 has `depth` slots
// (r − 1)·depth + k, each a chunk sent and its result awaited; rank 0's threads take single columns.
class Round {
 public:
  Round(DistributedLikelihood::Shared& shared, const smc::LogLikelihood& local, int kind,
        const Eigen::Ref<const Eigen::MatrixXd>& theta, Eigen::Ref<Eigen::VectorXd> loglik,
        const smc::BatchContext& ctx)
      : s_(shared), local_(local), kind_(kind), theta_(theta), loglik_(loglik), ctx_(ctx),
        n_(theta.cols()), depth_(shared.options.depth), slots_((shared.ranks - 1) * depth_),
        out_(static_cast<std::size_t>(slots_)), in_(static_cast<std::size_t>(slots_)), sends_(slots_), recvs_(slots_),
        first_(static_cast<std::size_t>(slots_)), cols_(static_cast<std::size_t>(slots_)) {}

  void run();

 private:
  DistributedLikelihood::Shared& s_;
  const smc::LogLikelihood& local_;
  int kind_;
  const Eigen::Ref<const Eigen::MatrixXd>& theta_;
  Eigen::Ref<Eigen::VectorXd> loglik_;
  const smc::BatchContext& ctx_;
  Eigen::Index n_;
  int depth_, slots_;
  std::atomic<Eigen::Index> next_{0};
  std::vector<std::vector<double>> out_, in_;  // before the slots: destroyed after their requests
  transport::Slots sends_, recvs_;
  std::vector<Eigen::Index> first_, cols_;
  double service_seconds_ = 0.0, tail_seconds_ = 0.0;
  Eigen::Index remote_cols_ = 0;  // columns the other ranks evaluated

  int rank_of(int slot) const { return slot / depth_ + 1; }
  Eigen::Index payload_rows() const { return ctx_.payloads.out != nullptr ? ctx_.payloads.out->rows() : 0; }
  Eigen::Index handoff_rows() const { return ctx_.payloads.handoff != nullptr ? ctx_.payloads.handoff->rows() : 0; }
  void send_chunk(int slot);
  void receive(int slot);
  void serve(bool block);
  void evaluate_locally(std::vector<double>& busy);
};

// Hands slot's rank its next chunk, if columns remain.
void Round::send_chunk(int slot) {
  const int r = rank_of(slot);
  const Eigen::Index want =
      chunk_columns(n_, s_.ranks, s_.stats.loads[static_cast<std::size_t>(r)].threads, depth_);
  const Eigen::Index first = next_.fetch_add(want);
  if (first >= n_) return;
  const Eigen::Index cols = std::min(want, n_ - first), d = theta_.rows(), h = handoff_rows();
  constexpr auto H = message::header_doubles<message::BatchHeader>();
  std::vector<double>& out = out_[static_cast<std::size_t>(slot)];
  out.resize(H + static_cast<std::size_t>((d + h) * cols));
  message::put_header(out, message::BatchHeader{static_cast<double>(kind_), static_cast<double>(ctx_.stage),
                                                static_cast<double>(ctx_.move), static_cast<double>(d),
                                                static_cast<double>(cols), static_cast<double>(h),
                                                static_cast<double>(payload_rows()), static_cast<double>(first)});
  Eigen::Map<Eigen::MatrixXd>(out.data() + H, d, cols) = theta_.middleCols(first, cols);
  if (h > 0) Eigen::Map<Eigen::MatrixXd>(out.data() + H + d * cols, h, cols) = ctx_.payloads.handoff->middleCols(first, cols);
  sends_.isend(slot, r, message::kBatch, out.data(), out.size() * sizeof(double));
  std::vector<double>& in = in_[static_cast<std::size_t>(slot)];
  in.resize(message::header_doubles<message::ResultHeader>() + static_cast<std::size_t>((1 + payload_rows()) * cols));
  recvs_.irecv(slot, r, message::kResult, in.data(), in.size() * sizeof(double));
  first_[static_cast<std::size_t>(slot)] = first;
  cols_[static_cast<std::size_t>(slot)] = cols;
  ++s_.stats.chunks;
}

// A slot's result into the batch's outputs (checked against what was sent).
void Round::receive(int slot) {
  const int r = rank_of(slot);
  const std::vector<double>& in = in_[static_cast<std::size_t>(slot)];
  const auto h = message::get_header<message::ResultHeader>(in.data());
  const Eigen::Index first = first_[static_cast<std::size_t>(slot)], cols = cols_[static_cast<std::size_t>(slot)];
  const Eigen::Index p = payload_rows();
  if (h.first != static_cast<double>(first) || h.cols != static_cast<double>(cols) ||
      h.payload_rows != static_cast<double>(p))
    transport::abort_job("rank " + std::to_string(r) + " answered another chunk than the one it was sent", 1);
  const double* values = in.data() + message::header_doubles<message::ResultHeader>();
  loglik_.segment(first, cols) = Eigen::Map<const Eigen::VectorXd>(values, cols);
  if (p > 0) ctx_.payloads.out->middleCols(first, cols) = Eigen::Map<const Eigen::MatrixXd>(values + cols, p, cols);
  RankLoad& load = s_.stats.loads[static_cast<std::size_t>(r)];
  load.evaluations += cols;
  remote_cols_ += cols;
  load.busy_seconds += h.busy_seconds;
  if (h.stop_signal != 0 && s_.options.on_stop) s_.options.on_stop(static_cast<int>(h.stop_signal));
  sends_.wait(slot);  // complete: the rank has answered it
}

// Results that have arrived (block: every one still awaited), each slot refilled.
void Round::serve(bool block) {
  const auto t0 = Clock::now();
  for (;;) {
    const int slot = block ? recvs_.wait_any() : recvs_.test_any();
    if (slot < 0) break;
    receive(slot);
    send_chunk(slot);
  }
  (block ? tail_seconds_ : service_seconds_) += seconds_since(t0);
}

// Rank 0's threads take columns one at a time. Thread 0 serves the queue: alone, if rank 0 has
// other threads (a result waits for nothing, and the message layer progresses), else between its
// own columns. An exception here (out of memory) ends the job: it cannot leave the team.
void Round::evaluate_locally(std::vector<double>& busy) {
  smc::WorkspacePool own(ctx_.workspaces != nullptr ? 0 : ctx_.threads);
  smc::WorkspacePool& pool = ctx_.workspaces != nullptr ? *ctx_.workspaces : own;
  const bool server = ctx_.threads > 1 && slots_ > 0;
#pragma omp parallel num_threads(ctx_.threads)
  {
    const int tid = omp_get_thread_num();
    try {
      for (bool evaluates = tid > 0 || !server; evaluates;) {
        if (tid == 0) serve(false);
        const Eigen::Index j = next_.fetch_add(1);
        if (j >= n_) break;
        const auto t0 = Clock::now();
        loglik_[j] = smc::evaluate_column(local_, theta_, j, pool.get(local_, tid), ctx_.payloads);
        busy[static_cast<std::size_t>(tid)] += seconds_since(t0);
      }
      if (tid == 0) serve(true);
    } catch (const std::exception& e) {
      transport::abort_job(std::string("rank 0: ") + e.what(), 1);
    }
  }
}

void Round::run() {
  const auto t0 = Clock::now();
  // Every rank's first chunk before anyone's second, leaving at least half of the batch to the queue.
  for (int k = 0; k < depth_; ++k)
    for (int r = 1; r < s_.ranks && 2 * next_.load() < n_; ++r) send_chunk((r - 1) * depth_ + k);
  std::vector<double> busy(static_cast<std::size_t>(ctx_.threads), 0.0);
  evaluate_locally(busy);
  RankLoad& own = s_.stats.loads[0];
  own.evaluations += n_ - remote_cols_;
  double sum = 0.0;
  for (double b : busy) sum += b;
  own.busy_seconds += sum / own.threads;
  ++s_.stats.batches;
  s_.stats.batch_seconds += seconds_since(t0);
  s_.stats.service_seconds += service_seconds_;
  s_.stats.tail_seconds += tail_seconds_;
}

void Spread::evaluate_batch(const Eigen::Ref<const Eigen::MatrixXd>& theta, Eigen::Ref<Eigen::VectorXd> loglik,
                            const smc::BatchContext& ctx) const {
  if (theta.cols() > 0) Round(shared_, local_, kind_, theta, loglik, ctx).run();
}

// Rank r's reply to its setup: its threads, cores and node, or why it could not build its copy.
RankLoad await_setup(int r, std::vector<std::string>& errors) {
  const std::vector<char> bytes = transport::recv(r, message::kSetupReply);
  const nlohmann::json reply = nlohmann::json::parse(bytes.begin(), bytes.end());
  RankLoad load;
  if (!reply.value("ok", false)) {
    errors.push_back("rank " + std::to_string(r) + ": " + reply.value("error", std::string("no reason given")));
    return load;
  }
  load.threads = reply.at("threads").get<int>();
  load.cores = reply.at("cores").get<int>();
  load.node_cores = reply.at("node_cores").get<int>();
  load.node = reply.at("node").get<std::string>();
  return load;
}

}  // namespace

long chunk_columns(long n, int ranks, int threads, int depth) {
  return std::max(1L, std::min(2L * threads, n / (2L * ranks * std::max(1, depth))));
}

int rank() { return transport::rank(); }
int ranks() { return transport::size(); }

DistributedLikelihood::DistributedLikelihood(const smc::LogLikelihood& local, const std::string& description,
                                             Options options)
    : shared_(std::make_unique<Shared>()) {
  Shared& s = *shared_;
  s.options = std::move(options);
  s.ranks = transport::size();
  for (int r = 1; r < s.ranks; ++r) transport::send(r, message::kSetup, description.data(), description.size());
  s.stats.loads.resize(static_cast<std::size_t>(s.ranks));
  s.stats.loads[0] = RankLoad{transport::node_name(), s.options.threads, omp_get_num_procs(),
                              static_cast<int>(std::thread::hardware_concurrency()), 0, 0.0};
  std::vector<std::string> errors;
  std::map<std::string, int> threads_on;
  for (int r = 1; r < s.ranks; ++r) s.stats.loads[static_cast<std::size_t>(r)] = await_setup(r, errors);
  if (!errors.empty()) {
    for (int r = 1; r < s.ranks; ++r) transport::send(r, message::kTeardown, nullptr, 0);
    std::string all;
    for (const auto& e : errors) all += (all.empty() ? "" : "; ") + e;
    throw std::runtime_error("the other ranks could not build the problem: " + all);
  }
  std::map<std::string, int> cores_of;
  for (std::size_t r = 0; r < s.stats.loads.size(); ++r) {
    const RankLoad& load = s.stats.loads[r];
    threads_on[load.node] += load.threads;
    cores_of[load.node] = load.node_cores;
    if (load.threads > load.cores)
      s.warnings.push_back("rank " + std::to_string(r) + " runs " + std::to_string(load.threads) + " threads on the " +
                           std::to_string(load.cores) + " core(s) it is bound to (mpirun binds a rank to one "
                           "core unless given --bind-to none or --map-by slot:PE=T)");
  }
  for (const auto& [node, threads] : threads_on)
    if (const int cores = cores_of[node]; cores > 0 && threads > cores)
      s.warnings.push_back("node " + node + " runs " + std::to_string(threads) + " threads of kessel's ranks on " +
                           std::to_string(cores) + " cores (give --threads so that ranks × threads fits)");
  s.born = Clock::now();
  s.surrogate = local.surrogate() != nullptr ? std::make_unique<Spread>(*local.surrogate(), 1, s, nullptr) : nullptr;
  s.full = std::make_unique<Spread>(local, 0, s, s.surrogate.get());
}

DistributedLikelihood::~DistributedLikelihood() {
  for (int r = 1; r < shared_->ranks; ++r) transport::send(r, message::kTeardown, nullptr, 0);
}

const smc::LogLikelihood& DistributedLikelihood::likelihood() const { return *shared_->full; }

SpreadStats DistributedLikelihood::stats() const {
  SpreadStats out = shared_->stats;
  out.seconds = seconds_since(shared_->born);
  return out;
}

const std::vector<std::string>& DistributedLikelihood::warnings() const { return shared_->warnings; }

void end_job(int code) {
  const std::int32_t c = code;
  for (int r = 1; r < transport::size(); ++r) transport::send(r, message::kEnd, &c, sizeof c);
}

Job::Job(int& argc, char**& argv) { transport::start(argc, argv); }
Job::~Job() { transport::finish(); }

}  // namespace kessel::dist
