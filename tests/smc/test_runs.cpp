// Independent runs: run 0 is the plain run, runs differ from each other, and a run stopped
// part-way resumes to the uninterrupted result bit for bit.
#include <doctest/doctest.h>

#include <atomic>
#include <stdexcept>
#include <vector>

#include "smc/runs.hpp"
#include "targets.hpp"

using namespace kessel::smc;

namespace {

SmcOptions small_options() {
  SmcOptions o;
  o.particles = 400;
  o.seed = 5;
  o.threads = 2;
  return o;
}

bool same_cloud(const SmcState& a, const SmcState& b) {
  return a.particles.theta == b.particles.theta && a.particles.log_weight == b.particles.log_weight &&
         a.log_evidence == b.log_evidence && a.particles.eve == b.particles.eve;
}

}  // namespace

TEST_CASE("run 0 of independent runs is the plain run, the others use other streams") {
  const test::Gaussian5 target;
  const SmcOptions o = small_options();
  const RunsResult runs = run_independent(target.prior, target, o, 3);
  REQUIRE(runs.converged());
  REQUIRE(runs.states.size() == 3);
  const SmcResult plain = run(target.prior, target, o);
  CHECK(same_cloud(runs.states[0], plain.state));
  CHECK(runs.states[1].seed == run_seed(o.seed, 1));
  CHECK(runs.states[1].particles.theta != runs.states[0].particles.theta);
  CHECK(runs.states[2].particles.theta != runs.states[1].particles.theta);
  for (const auto& s : runs.states) CHECK(s.log_evidence == doctest::Approx(target.log_z).epsilon(0.05));
}

TEST_CASE("independent runs stopped part-way resume to the uninterrupted states") {
  const test::Gaussian5 target;
  const SmcOptions o = small_options();
  const RunsResult full = run_independent(target.prior, target, o, 3);
  REQUIRE(full.converged());
  for (int at : {0, 2, 5}) {  // run 1 after its prior draws, inside, near its end
    CAPTURE(at);
    std::vector<SmcState> saved;
    RunsCallbacks stop;
    stop.stage = [&](const std::vector<const SmcState*>& states) {
      saved.clear();
      for (const SmcState* s : states) saved.push_back(*s);
      return states[1]->stage < at;
    };
    const RunsResult stopped = run_independent(target.prior, target, o, 3, {}, stop);
    CHECK(stopped.status == SmcStatus::kStopped);
    REQUIRE(saved.size() == 3);
    CHECK(saved[1].stage == at);
    for (const SmcState& s : saved) CHECK(!s.finished());  // every run stopped at its next boundary
    const RunsResult resumed = run_independent(target.prior, target, o, 3, saved);
    REQUIRE(resumed.converged());
    for (int k = 0; k < 3; ++k) CHECK(same_cloud(resumed.states[static_cast<std::size_t>(k)], full.states[static_cast<std::size_t>(k)]));
  }
}

TEST_CASE("independent runs refuse a resume list of another length") {
  const test::Gaussian5 target;
  const RunsResult r = run_independent(target.prior, target, small_options(), 3, std::vector<SmcState>(2));
  CHECK(r.status == SmcStatus::kInvalidState);
}

TEST_CASE("runs that end without converging: the first by index names the error") {
  const test::Gaussian5 target;
  SmcOptions o = small_options();
  o.max_stages = 3;  // every run ends with kMaxStages at its third stage
  const RunsResult r = run_independent(target.prior, target, o, 3);
  CHECK(r.status == SmcStatus::kMaxStages);
  CHECK(r.message.rfind("run 0: ", 0) == 0);
  for (const SmcState& s : r.states) CHECK(s.stage == 3);
}

namespace {

// Gaussian5 that records the size of every batch call of ℓ (calls come one at a time: the
// merger's contract, checked here by a flag).
struct BatchLog final : LogLikelihood {
  test::Gaussian5 base;
  mutable std::vector<long> sizes;
  mutable std::atomic<bool> inside{false};
  mutable std::atomic<int> overlaps{0};
  double evaluate(const double* theta, int d, Workspace* t) const override { return base.evaluate(theta, d, t); }
  void evaluate_batch(const Eigen::Ref<const Eigen::MatrixXd>& theta, Eigen::Ref<Eigen::VectorXd> loglik,
                      const BatchContext& ctx) const override {
    if (inside.exchange(true)) ++overlaps;
    sizes.push_back(static_cast<long>(theta.cols()));
    LogLikelihood::evaluate_batch(theta, loglik, ctx);
    inside = false;
  }
};

}  // namespace

// The runs' batches are joined: the prior draws of all runs are one batch of K·N, every batch
// call holds more than one run's proposals, and each run's result is its result alone, bit for
// bit (run k alone = a plain run with seed run_seed(seed, k)).
TEST_CASE("independent runs evaluate their batches together, each run's result unchanged") {
  const BatchLog logged;
  const SmcOptions o = small_options();
  const RunsResult runs = run_independent(logged.base.prior, logged, o, 3);
  REQUIRE(runs.converged());
  CHECK(logged.overlaps == 0);
  REQUIRE(!logged.sizes.empty());
  CHECK(logged.sizes[0] == 3L * o.particles);
  long calls = 0, alone_batches = 0, evaluations = 0;
  for (long n : logged.sizes) calls += n;
  for (int k = 0; k < 3; ++k) {
    SmcOptions ok = o;
    ok.seed = run_seed(o.seed, k);
    const BatchLog single;
    const SmcResult alone = run(single.base.prior, single, ok);
    alone_batches += static_cast<long>(single.sizes.size());
    evaluations += alone.state.evaluations();
    CHECK(same_cloud(runs.states[static_cast<std::size_t>(k)], alone.state));
    CHECK(runs.states[static_cast<std::size_t>(k)].records.size() == alone.state.records.size());
  }
  CHECK(calls == evaluations);
  CHECK(static_cast<long>(logged.sizes.size()) < alone_batches / 2);
}

// With delayed acceptance, multifidelity tempering, waste-free stages and handoffs: every ℓ call
// still receives its own θ's handoff inside the joined batches, and each run is its run alone.
TEST_CASE("joined batches keep handoffs and surrogates with their columns") {
  for (bool waste_free : {false, true}) {
    CAPTURE(waste_free);
    const test::HandoffGaussian5 handed(2);
    SmcOptions o = small_options();
    o.surrogate_tempering = true;
    o.waste_free = waste_free ? 10 : 0;
    const RunsResult runs = run_independent(handed.base.prior, handed, o, 3);
    REQUIRE(runs.converged());
    CHECK(handed.handed == handed.calls);
    CHECK(handed.wrong == 0);
    CHECK(handed.invalid == 0);
    for (int k = 0; k < 3; ++k) {
      SmcOptions ok = o;
      ok.seed = run_seed(o.seed, k);
      const test::HandoffGaussian5 single(2);
      const SmcResult alone = run(single.base.prior, single, ok);
      const SmcState& s = runs.states[static_cast<std::size_t>(k)];
      CHECK(same_cloud(s, alone.state));
      CHECK(s.particles.surrogate_log_likelihood == alone.state.particles.surrogate_log_likelihood);
      CHECK(s.evaluations() == alone.state.evaluations());
    }
  }
}

// An exception in a run (from its stage callback, or a batch call that throws) ends every run
// and reaches the caller of run_independent: no hang, no std::terminate.
TEST_CASE("an exception in one run stops the others and reaches the caller") {
  const test::Gaussian5 target;
  RunsCallbacks throwing;
  throwing.stage = [](const std::vector<const SmcState*>& states) {
    if (states[1]->stage == 2) throw std::runtime_error("disk full");
    return true;
  };
  CHECK_THROWS_WITH_AS(run_independent(target.prior, target, small_options(), 3, {}, throwing), "disk full",
                       std::runtime_error);
  // A batch call that throws for one run's columns only (θ₀ > 2.9 is rare, so the runs meet it
  // at different rounds): the exception reaches the caller, as from one run alone.
  const FunctionLogLikelihood base([&](const double* x, int d) { return target.evaluate(x, d, nullptr); });
  struct Throwing final : LogLikelihood {
    const LogLikelihood& base;
    explicit Throwing(const LogLikelihood& b) : base(b) {}
    double evaluate(const double* x, int d, Workspace* t) const override { return base.evaluate(x, d, t); }
    void evaluate_batch(const Eigen::Ref<const Eigen::MatrixXd>& theta, Eigen::Ref<Eigen::VectorXd> loglik,
                        const BatchContext& ctx) const override {
      for (Eigen::Index j = 0; j < theta.cols(); ++j)
        if (theta(0, j) > 2.9 && ctx.stage > 0) throw std::runtime_error("solver crashed");
      LogLikelihood::evaluate_batch(theta, loglik, ctx);
    }
  } thrower(base);
  SmcOptions o = small_options();
  o.kernel = KernelType::kRandomWalk;  // proposals near the box edge keep coming
  SmcOptions alone = o;
  alone.seed = run_seed(o.seed, 1);
  CHECK_THROWS_WITH_AS(run(target.prior, thrower, alone), "solver crashed", std::runtime_error);
  CHECK_THROWS_WITH_AS(run_independent(target.prior, thrower, o, 3), "solver crashed", std::runtime_error);
}
