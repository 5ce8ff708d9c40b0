// Independent runs: run 0 is the plain run, runs differ from each other, and a run stopped
// part-way resumes to the uninterrupted result bit for bit.
#include <doctest/doctest.h>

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

TEST_CASE("run 0 of independent runs is the plain run; the others use other streams") {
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

TEST_CASE("independent runs stopped in the second run resume to the uninterrupted states") {
  const test::Gaussian5 target;
  const SmcOptions o = small_options();
  const RunsResult full = run_independent(target.prior, target, o, 3);
  std::vector<SmcState> saved;
  RunsCallbacks stop;
  stop.stage = [&](const std::vector<const SmcState*>& states) {
    if (states[1]->stage != 2) return true;
    saved.clear();
    for (const SmcState* s : states) saved.push_back(*s);
    return false;
  };
  const RunsResult stopped = run_independent(target.prior, target, o, 3, {}, stop);
  CHECK(stopped.status == SmcStatus::kStopped);
  REQUIRE(saved.size() == 3);
  CHECK(saved[0].finished());
  CHECK(saved[2].stage == -1);
  const RunsResult resumed = run_independent(target.prior, target, o, 3, saved);
  REQUIRE(resumed.converged());
  for (int k = 0; k < 3; ++k) CHECK(same_cloud(resumed.states[static_cast<std::size_t>(k)], full.states[static_cast<std::size_t>(k)]));
}

TEST_CASE("independent runs refuse a resume list of another length") {
  const test::Gaussian5 target;
  const RunsResult r = run_independent(target.prior, target, small_options(), 3, std::vector<SmcState>(2));
  CHECK(r.status == SmcStatus::kInvalidState);
}

TEST_CASE("a stop asked for at a run's last stage ends before the next run starts") {
  const test::Gaussian5 target;
  RunsCallbacks stop_at_end;
  stop_at_end.stage = [](const std::vector<const SmcState*>& states) { return !states[0]->finished(); };
  const RunsResult r = run_independent(target.prior, target, small_options(), 3, {}, stop_at_end);
  CHECK(r.status == SmcStatus::kStopped);
  CHECK(r.states[0].finished());
  CHECK(r.states[1].stage == -1);  // not one prior evaluation of run 1
  const RunsResult resumed = run_independent(target.prior, target, small_options(), 3, r.states);
  CHECK(resumed.converged());
}
