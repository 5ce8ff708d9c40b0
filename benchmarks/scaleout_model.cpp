// scaleout_model — a model of `kessel calibrate` on many nodes, from measurements on this one.
//
//   scaleout_model [--particles N] [--draws D] [--chunk-us S] [--latency-us A]
//
// 1. Traces the default calibration of 0104_0001 (N = 10⁴ particles in 4 runs, SNR 100, seed 1,
//    2 threads, in-process): every batch the engine asks for (ℓ or ℓ̃, its columns) and the
//    thread CPU time of every column; the sampler's own time is the wall time outside batches.
// 2. Times D prior draws of the surrogate and the full evaluation (with its handoff) of a
//    0080_0001 calibration: its 94 RESISTANCE outlets in 4 log-scale groups (outlet k in group
//    k mod 4, R = R_file·e^θ, θ ~ U(−0.5, 0.5)), observed through min and max inlet pressure and
//    the mean flow into the first outlet of each group.
// 3. Predicts the calibration's time at 1, 4, 16, 64 nodes of 24 cores (one rank of 24 threads
//    per node) by replaying the traced batch sequence through a simulation of the queue of
//    dist/distributed.hpp (BatchSim: the chunks, their depth, rank 0 serving results one at a
//    time in S µs each, as ranks_vmr measures it, and a message latency of A µs, an assumed
//    interconnect figure), each column's cost drawn from the model's measured costs of its kind;
//    the sampler's own time is kept as measured on 2 threads (not parallelized further: an upper
//    bound). The 0080_0001 prediction replays 0104_0001's batch sequence with 0080_0001's costs.
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <deque>
#include <map>
#include <cmath>
#include <cstdio>
#include <functional>
#include <nlohmann/json.hpp>
#include <queue>
#include <random>
#include <string>
#include <vector>

#include "app/windkessel_calibration.hpp"
#include "dist/distributed.hpp"
#include "io/svzerod_model.hpp"
#include "lpn/observables.hpp"
#include "smc/prior.hpp"
#include "smc/runs.hpp"
#include "timing.hpp"

namespace {

using namespace kessel;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

struct Batch {
  int kind;  // 0 ℓ, 1 ℓ̃
  long n;
};

struct Trace {
  std::vector<Batch> batches;
  std::vector<double> costs[2];  // CPU seconds per column, by kind
  double batch_wall = 0.0;
};

// The likelihood (kind 0) or its surrogate (kind 1), recording batches and column costs.
class Traced final : public smc::LogLikelihood {
 public:
  Traced(const smc::LogLikelihood& base, int kind, Trace& trace, const Traced* surrogate)
      : base_(base), kind_(kind), trace_(trace), surrogate_(surrogate) {}
  double evaluate(const double* theta, int d, smc::Workspace* ws) const override { return base_.evaluate(theta, d, ws); }
  std::unique_ptr<smc::Workspace> make_workspace() const override { return base_.make_workspace(); }
  int payload_size() const override { return base_.payload_size(); }
  int handoff_size() const override { return base_.handoff_size(); }
  double surrogate_cost() const override { return base_.surrogate_cost(); }
  const smc::LogLikelihood* surrogate() const override { return surrogate_; }
  double evaluate_with_payload(const double* theta, int d, smc::Workspace* ws, double* payload,
                               const double* handoff) const override {
    return base_.evaluate_with_payload(theta, d, ws, payload, handoff);
  }
  void evaluate_batch(const Eigen::Ref<const Eigen::MatrixXd>& theta, Eigen::Ref<Eigen::VectorXd> loglik,
                      const smc::BatchContext& ctx) const override {
    const auto t0 = Clock::now();
    const long n = theta.cols();
    std::vector<double> costs(static_cast<std::size_t>(n));
    smc::WorkspacePool own(ctx.workspaces != nullptr ? 0 : ctx.threads);
    smc::WorkspacePool& pool = ctx.workspaces != nullptr ? *ctx.workspaces : own;
#pragma omp parallel for schedule(dynamic, 1) num_threads(ctx.threads)
    for (long j = 0; j < n; ++j) {
      const double c0 = bench::thread_cpu_seconds();
      smc::Workspace* ws = pool.get(base_, static_cast<int>(omp_get_thread_num()));
      loglik[j] = smc::evaluate_column(base_, theta, j, ws, ctx.payloads);
      costs[static_cast<std::size_t>(j)] = bench::thread_cpu_seconds() - c0;
    }
    trace_.batches.push_back({kind_, n});
    auto& kept = trace_.costs[kind_];
    kept.insert(kept.end(), costs.begin(), costs.end());
    trace_.batch_wall += std::chrono::duration<double>(Clock::now() - t0).count();
  }

 private:
  const smc::LogLikelihood& base_;
  int kind_;
  Trace& trace_;
  const Traced* surrogate_;
};

double trace_calibration(int particles, Trace& trace) {
  const json config = {{"model", std::string(KESSEL_EXAMPLES) + "/0104_0001/model.json"},
                       {"observations", {{"from_model", true}, {"snr", 100}}},
                       {"smc", {{"particles", particles}, {"seed", 1}}}};
  const app::WindkesselCalibration problem(config, "scaleout_model", 2);
  const Traced surrogate(*problem.surrogate(), 1, trace, nullptr), full(problem, 0, trace, &surrogate);
  const auto& cfg = problem.config();
  const auto t0 = Clock::now();
  const smc::RunsResult r = smc::run_independent(app::make_prior(cfg), full, cfg.smc, cfg.runs);
  if (!r.converged()) std::fprintf(stderr, "scaleout_model: the calibration did not converge: %s\n", r.message.c_str());
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// 0080_0001's grouped calibration problem.
json grouped_0080() {
  const std::string file = std::string(KESSEL_SHARED_CASES) + "/svzerod/vmr/reference/0080_0001_optimal_from_0d.json";
  const io::LoadedModel m = io::load_model_file(file);
  std::vector<std::vector<std::string>> groups(4);
  json quantities = json::array();
  const std::string p_in = m.model->pressure_name(0);
  quantities.push_back({{"variable", p_in}, {"stat", "min"}});
  quantities.push_back({{"variable", p_in}, {"stat", "max"}});
  int k = 0;
  for (const auto& bc : m.json.at("boundary_conditions"))
    if (bc.at("bc_type") == "RESISTANCE") groups[static_cast<std::size_t>(k++ % 4)].push_back(bc.at("bc_name"));
  json parameters = json::array();
  for (const auto& g : groups) {
    parameters.push_back({{"blocks", g}, {"name", "R"}, {"transform", "log_scale"},
                          {"prior", {{"type", "uniform"}, {"lower", -0.5}, {"upper", 0.5}}}});
    for (int e = 0; e < m.model->num_elements(); ++e)
      if (m.model->element(e).name() == g.front()) {
        const int node = m.model->element(e).inlet_nodes()[0];
        quantities.push_back({{"variable", m.model->flow_name(node)}, {"stat", "mean"}});
      }
  }
  return {{"model", file}, {"parameters", parameters},
          {"observations", {{"from_model", true}, {"snr", 100}, {"quantities", quantities}}},
          {"smc", {{"seed", 1}}}};
}

// Thread CPU seconds of D prior draws' surrogate and full (from its handoff) evaluations.
void time_0080(int draws, std::vector<double> costs[2]) {
  const app::WindkesselCalibration problem(grouped_0080(), "scaleout_model 0080_0001", 1);
  const smc::IndependentPrior prior = app::make_prior(problem.config());
  std::mt19937_64 rng(2026);
  const int d = problem.dimension();
  std::vector<double> handoff(static_cast<std::size_t>(std::max(1, problem.surrogate()->handoff_size())));
  std::vector<double> payload(static_cast<std::size_t>(std::max(1, problem.payload_size())));
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  const auto workspace = problem.make_workspace();  // the surrogate's are the same kind
  for (int k = 0; k < draws; ++k) {
    std::vector<double> theta(static_cast<std::size_t>(d));
    for (double& t : theta) t = u(rng);
    std::fill(handoff.begin(), handoff.end(), 0.0);
    double c0 = bench::thread_cpu_seconds();
    problem.surrogate()->evaluate_with_payload(theta.data(), d, workspace.get(), handoff.data(), nullptr);
    costs[1].push_back(bench::thread_cpu_seconds() - c0);
    c0 = bench::thread_cpu_seconds();
    problem.evaluate_with_payload(theta.data(), d, workspace.get(), payload.data(), handoff.data());
    costs[0].push_back(bench::thread_cpu_seconds() - c0);
  }
}

struct Layout {
  int ranks, threads;
};

// One batch's columns (their costs in queue order) on a layout, as distributed.cpp runs it: rank
// 0's threads take single columns; rank r > 0 gets chunks of chunk_columns() columns, `depth`
// of them queued, its threads taking their columns in order; a finished chunk's result reaches
// rank 0 after one latency, which serves results one at a time (chunk_s each) and sends the
// rank its next chunk, arriving one latency later. Returns the time the last result is in.
class BatchSim {
 public:
  BatchSim(const std::vector<double>& cost, Layout l, double chunk_s, double latency_s)
      : cost_(cost), l_(l), chunk_s_(chunk_s), latency_s_(latency_s),
        chunk_(dist::chunk_columns(static_cast<long>(cost.size()), l.ranks, l.threads, kDepth)),
        queue_(static_cast<std::size_t>(l.ranks)), idle_(static_cast<std::size_t>(l.ranks), 0) {}
  double run();

 private:
  static constexpr int kDepth = 3;
  enum Kind { kThreadFree, kResultAtRoot, kChunkArrives };
  struct Event {
    double t;
    Kind kind;
    int rank;
    long first, cols;  // kThreadFree: the column it finished (−1: none); kChunkArrives: the chunk
    bool operator>(const Event& o) const { return t > o.t; }
  };
  const std::vector<double>& cost_;
  Layout l_;
  double chunk_s_, latency_s_;
  long chunk_, next_ = 0;
  double root_busy_ = 0.0, end_ = 0.0;
  bool thread0_evaluating_ = false;    // rank 0's thread 0 inside a column: results wait
  std::vector<int> waiting_results_;   // ranks whose results wait for it
  std::priority_queue<Event, std::vector<Event>, std::greater<>> events_;
  std::vector<std::deque<long>> queue_;      // a rank's columns received, not started
  std::vector<int> idle_;                    // a rank's threads waiting for columns
  std::map<long, std::pair<int, long>> left_;  // chunk first column → (rank, columns unfinished)
  std::map<long, long> chunk_of_;            // column → its chunk's first column

  long n() const { return static_cast<long>(cost_.size()); }
  void send_chunk(int r, double t);
  void start_column(int r, long j, double t) { events_.push({t + cost_[static_cast<std::size_t>(j)], kThreadFree, r, j, 0}); }
  void thread_free(const Event& e);
};

void BatchSim::send_chunk(int r, double t) {
  if (next_ >= n()) return;
  const long first = next_, cols = std::min(chunk_, n() - next_);
  next_ += cols;
  const double start = std::max(t, root_busy_);
  root_busy_ = start + chunk_s_;
  events_.push({root_busy_ + latency_s_, kChunkArrives, r, first, cols});
}

void BatchSim::thread_free(const Event& e) {
  const int r = e.rank;
  end_ = std::max(end_, e.t);
  if (r > 0 && e.first >= 0) {
    auto& [rank, left] = left_.at(chunk_of_.at(e.first));
    if (--left == 0) events_.push({e.t + latency_s_, kResultAtRoot, rank, 0, 0});
  }
  if (r == 0) {
    const bool thread0 = e.cols == 0;
    if (thread0) {
      for (int w : waiting_results_) send_chunk(w, e.t);
      waiting_results_.clear();
      thread0_evaluating_ = next_ < n();
    }
    if (next_ < n()) events_.push({e.t + cost_[static_cast<std::size_t>(next_)], kThreadFree, 0, next_, e.cols}), ++next_;
    return;
  }
  auto& q = queue_[static_cast<std::size_t>(r)];
  if (q.empty()) {
    ++idle_[static_cast<std::size_t>(r)];
    return;
  }
  start_column(r, q.front(), e.t);
  q.pop_front();
}

double BatchSim::run() {
  for (int k = 0; k < kDepth; ++k)
    for (int r = 1; r < l_.ranks && 2 * next_ < n(); ++r) send_chunk(r, 0.0);
  // Rank 0's thread 0 serves alone when rank 0 has more threads (distributed.cpp), else between
  // its columns.
  const int first_evaluating = l_.ranks > 1 && l_.threads > 1 ? 1 : 0;
  for (int t = first_evaluating; t < l_.threads; ++t) events_.push({0.0, kThreadFree, 0, -1, t});  // cols: the thread
  for (int r = 1; r < l_.ranks; ++r) idle_[static_cast<std::size_t>(r)] = l_.threads;
  while (!events_.empty()) {
    const Event e = events_.top();
    events_.pop();
    if (e.kind == kThreadFree) {
      thread_free(e);
    } else if (e.kind == kResultAtRoot) {
      end_ = std::max(end_, e.t);
      if (thread0_evaluating_) waiting_results_.push_back(e.rank);
      else send_chunk(e.rank, e.t);
    } else {
      left_[e.first] = {e.rank, e.cols};
      auto& q = queue_[static_cast<std::size_t>(e.rank)];
      for (long j = e.first; j < e.first + e.cols; ++j) q.push_back(j), chunk_of_[j] = e.first;
      for (int& idle = idle_[static_cast<std::size_t>(e.rank)]; idle > 0 && !q.empty(); --idle)
        events_.push({e.t, kThreadFree, e.rank, -1, 0});
    }
  }
  return end_;
}

// The replayed batch sequence's time on a layout.
double predict(const Trace& trace, const std::vector<double> costs[2], Layout l, double serial, double chunk_s,
               double latency_s) {
  std::mt19937_64 rng(7);
  double total = serial;
  for (const Batch& b : trace.batches) {
    const auto& pool = costs[b.kind];
    std::uniform_int_distribution<std::size_t> pick(0, pool.size() - 1);
    std::vector<double> cost(static_cast<std::size_t>(b.n));
    for (double& c : cost) c = pool[pick(rng)];
    total += BatchSim(cost, l, chunk_s, latency_s).run();
  }
  return total;
}

double mean_of(const std::vector<double>& v) {
  double s = 0.0;
  for (double x : v) s += x;
  return v.empty() ? 0.0 : s / static_cast<double>(v.size());
}

}  // namespace

int main(int argc, char** argv) {
  int particles = 10000, draws = 24;
  double chunk_us = 8.0, latency_us = 5.0;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--particles") particles = std::stoi(argv[i + 1]);
    else if (a == "--draws") draws = std::stoi(argv[i + 1]);
    else if (a == "--chunk-us") chunk_us = std::stod(argv[i + 1]);
    else if (a == "--latency-us") latency_us = std::stod(argv[i + 1]);
  }
  Trace trace;
  const double wall = trace_calibration(particles, trace);
  const double serial = wall - trace.batch_wall;
  std::vector<double> costs_0080[2];
  time_0080(draws, costs_0080);
  const double measured_model = predict(trace, trace.costs, {1, 2}, serial, 0, 0);
  std::printf("0104_0001, %d particles on 2 threads: %.1f s (%.1f s in %zu batches, %.1f s the sampler's own); "
              "%zu full evaluations (mean %.2f ms CPU), %zu surrogate (mean %.2f ms); the model replays it in %.1f s\n",
              particles, wall, trace.batch_wall, trace.batches.size(), serial, trace.costs[0].size(),
              1e3 * mean_of(trace.costs[0]), trace.costs[1].size(), 1e3 * mean_of(trace.costs[1]), measured_model);
  std::printf("0080_0001, 4 log-scale groups of its 94 RESISTANCE outlets, %d prior draws: full %.1f ms, surrogate "
              "%.1f ms CPU (mean)\n", draws, 1e3 * mean_of(costs_0080[0]), 1e3 * mean_of(costs_0080[1]));
  std::printf("rank 0 serves a chunk in %.1f µs (ranks_vmr); message latency %.1f µs (assumed)\n\n", chunk_us,
              latency_us);
  std::printf("| model | nodes × 24 cores | predicted time | speed-up over 1 node | parallel efficiency |\n");
  std::printf("|---|---|---|---|---|\n");
  json out = {{"benchmark", "scaleout_model"}, {"particles", particles}, {"measured_s", wall},
              {"replayed_s", measured_model}, {"serial_s", serial}, {"chunk_us", chunk_us}, {"latency_us", latency_us}};
  for (const auto& [name, costs] : {std::pair{"0104_0001", trace.costs}, std::pair{"0080_0001", costs_0080}}) {
    double one = 0.0;
    for (int nodes : {1, 4, 16, 64}) {
      const double t = predict(trace, costs, {nodes, 24}, serial, 1e-6 * chunk_us, 1e-6 * latency_us);
      if (nodes == 1) one = t;
      std::printf("| %s | %d | %.1f s | %.1f | %.0f %% |\n", name, nodes, t, one / t, 100.0 * one / t / nodes);
      out[name][std::to_string(nodes)] = t;
    }
  }
  std::printf("%s\n", out.dump().c_str());
  return 0;
}
