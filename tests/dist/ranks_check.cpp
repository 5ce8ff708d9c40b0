// The queue of dist/distributed.hpp on several ranks (run under mpirun -n ≥ 2 by CTest): every
// batch of an analytic likelihood — with and without payloads, with the surrogate's handoffs,
// with throwing and NaN columns, with 0, 1 and many columns — equals the same batch evaluated on
// rank 0 alone, bit for bit; every column is evaluated once (rank 0's own calls, counted in the
// likelihood, are the columns the others did not answer); a stop signal raised on another rank
// reaches rank 0's on_stop; a rank that cannot build its copy makes the setup throw, naming it.
// Prints what failed and returns 1, or 0.
#include <omp.h>

#include <atomic>
#include <csignal>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>

#include "dist/distributed.hpp"

namespace {

using kessel::smc::BatchContext;

// ℓ(θ) = −½|θ|² − Σ sin(θ_k·k); payload [θ₀², θ₁]; throws for θ₀ > 2.5, NaN for θ₁ < −2.5. With a
// handoff it must be the surrogate's θ₀ + 1 (else ℓ = +∞, which the test would see).
class Target final : public kessel::smc::LogLikelihood {
 public:
  explicit Target(bool surrogate) : is_surrogate_(surrogate) {
    if (!surrogate) surrogate_ = std::make_unique<Target>(true);
  }
  double evaluate(const double* theta, int d, kessel::smc::Workspace* workspace) const override {
    return evaluate_with_payload(theta, d, workspace, nullptr, nullptr);
  }
  int payload_size() const override { return 2; }
  int handoff_size() const override { return is_surrogate_ ? 1 : 0; }
  double evaluate_with_payload(const double* theta, int d, kessel::smc::Workspace* /*workspace*/, double* payload,
                               const double* handoff) const override {
    ++calls;
    if (theta[0] > 2.5) throw std::runtime_error("a failing column");
    if (is_surrogate_) {
      if (payload != nullptr) payload[0] = theta[0] + 1.0;
      return -0.4 * theta[0] * theta[0];
    }
    if (handoff != nullptr && handoff[0] != theta[0] + 1.0) return INFINITY;
    if (payload != nullptr) payload[0] = theta[0] * theta[0], payload[1] = theta[1];
    if (theta[1] < -2.5) return std::numeric_limits<double>::quiet_NaN();
    double l = 0.0;
    for (int k = 0; k < d; ++k) l += -0.5 * theta[k] * theta[k] - std::sin(theta[k] * (k + 1));
    return l;
  }
  const LogLikelihood* surrogate() const override { return surrogate_.get(); }
  long total_calls() const { return calls + (surrogate_ != nullptr ? surrogate_->calls.load() : 0); }
  mutable std::atomic<long> calls{0};

 private:
  bool is_surrogate_;
  std::unique_ptr<Target> surrogate_;
};

int g_failures = 0;
void check(bool ok, const std::string& what) {
  if (ok) return;
  ++g_failures;
  std::fprintf(stderr, "ranks_check: FAILED: %s\n", what.c_str());
}

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0 || (std::isnan(a) && std::isnan(b)); }

// One batch of n columns through the ranks and on rank 0 alone.
void check_batch(const kessel::smc::LogLikelihood& spread, const Target& local, int n, bool payloads, bool surrogate,
                 std::mt19937_64& rng) {
  const std::string what = "n " + std::to_string(n) + (payloads ? " payloads" : "") + (surrogate ? " surrogate" : "");
  std::normal_distribution<double> z(0.0, 1.3);
  Eigen::MatrixXd theta(3, n);
  for (int j = 0; j < n; ++j)
    for (int k = 0; k < 3; ++k) theta(k, j) = z(rng);
  const kessel::smc::LogLikelihood& s = surrogate ? *spread.surrogate() : spread;
  const kessel::smc::LogLikelihood& l = surrogate ? *local.surrogate() : local;
  Eigen::MatrixXd handoff(1, n);
  handoff.row(0) = theta.row(0).array() + 1.0;
  const int rows = surrogate ? 1 : 2;
  Eigen::MatrixXd out_spread = Eigen::MatrixXd::Constant(rows, n, -7.0), out_local = out_spread;
  BatchContext a{4, 2, 2, {payloads ? &out_spread : nullptr, payloads && !surrogate ? &handoff : nullptr}};
  BatchContext b{4, 2, 2, {payloads ? &out_local : nullptr, payloads && !surrogate ? &handoff : nullptr}};
  Eigen::VectorXd v_spread = Eigen::VectorXd::Constant(n, -9.0), v_local = v_spread;
  s.evaluate_batch(theta, v_spread, a);
  l.evaluate_batch(theta, v_local, b);
  bool same = true;
  for (int j = 0; j < n; ++j) same = same && same_bits(v_spread[j], v_local[j]) && v_spread[j] != INFINITY;
  check(same, what + ": ℓ differs from rank 0's alone");
  if (payloads) check(out_spread == out_local, what + ": payloads differ from rank 0's alone");
}

int run_root(int ranks) {
  const Target local(false);
  std::mt19937_64 rng(42);
  int stops = 0;
  long total = 0;
  {
    kessel::dist::DistributedLikelihood spread(local, "plain", {2, 3, [&](int) { ++stops; }});
    for (int n : {0, 1, 5, 64, 3000})
      for (bool payloads : {false, true})
        for (bool surrogate : {false, true}) {
          check_batch(spread.likelihood(), local, n, payloads, surrogate, rng);
          total += n;
        }
    const kessel::dist::SpreadStats st = spread.stats();
    long evaluated = 0;
    for (const auto& load : st.loads) evaluated += load.evaluations;
    check(evaluated == total, "every column answered once: " + std::to_string(evaluated) + " of " + std::to_string(total));
    // check_batch's own reference evaluations on rank 0 are `total` calls of its own.
    check(local.total_calls() - total == st.loads[0].evaluations,
          "rank 0 evaluated exactly the columns no other rank answered: " +
              std::to_string(local.total_calls() - total) + " against " + std::to_string(st.loads[0].evaluations));
    check(static_cast<int>(st.loads.size()) == ranks, "one load per rank");
    for (int r = 1; r < ranks; ++r)
      check(st.loads[static_cast<std::size_t>(r)].evaluations > 0, "rank " + std::to_string(r) + " evaluated columns");
    check(stops == 0, "no stop without a signal");
  }
  {
    kessel::dist::DistributedLikelihood spread(local, "stop", {1, 3, [&](int sig) { stops += sig == SIGUSR1; }});
    check_batch(spread.likelihood(), local, 200, true, false, rng);
    check(stops > 0, "another rank's SIGUSR1 reaches rank 0");
  }
  try {
    kessel::dist::DistributedLikelihood broken(local, "fail", {1, 3, {}});
    check(false, "a rank that cannot build its copy makes the setup throw");
  } catch (const std::runtime_error& e) {
    check(std::string(e.what()).find("rank 1: no copy here") != std::string::npos,
          std::string("the setup's error names the rank and why: ") + e.what());
  }
  {  // the ranks serve the next problem after a failed setup
    kessel::dist::DistributedLikelihood again(local, "plain", {1, 3, {}});
    check_batch(again.likelihood(), local, 50, true, false, rng);
  }
  kessel::dist::end_job(g_failures == 0 ? 0 : 1);
  return g_failures == 0 ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  const kessel::dist::Job job(argc, argv);
  if (kessel::dist::ranks() < 2) {
    std::fprintf(stderr, "ranks_check: run under mpirun with at least 2 ranks\n");
    return 1;
  }
  if (kessel::dist::rank() == 0) return run_root(kessel::dist::ranks());
  bool stop = false;
  return kessel::dist::serve(
      [&](const std::string& description) {
        if (description == "fail") throw std::runtime_error("no copy here");
        stop = description == "stop";
        return kessel::dist::LocalCopy{std::make_unique<Target>(false), 1};
      },
      [&] { return stop ? SIGUSR1 : 0; });
}
