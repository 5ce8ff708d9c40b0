#include <doctest/doctest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "smc/sampler.hpp"
#include "targets.hpp"

using namespace kessel::smc;
using kessel::smc::test::Bimodal2;
using kessel::smc::test::FailingHalf;
using kessel::smc::test::DelayedGaussian5;
using kessel::smc::test::Gaussian5;
using kessel::smc::test::HandoffGaussian5;

namespace {

bool same_bits(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         (a.size() == 0 ||  // an empty matrix's data() may be null
          std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<std::size_t>(a.size())) == 0);
}
bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

// Every double of the two runs, bit for bit (timings excepted; likelihood call counts only if
// same_calls).
void check_identical(const SmcResult& a, const SmcResult& b, bool same_calls = true) {
  CHECK(a.status == b.status);
  CHECK(a.state.stage == b.state.stage);
  CHECK(same_bits(a.state.zeta, b.state.zeta));
  CHECK(same_bits(a.log_evidence(), b.log_evidence()));
  CHECK(same_bits(a.particles().theta, b.particles().theta));
  CHECK(same_bits(a.particles().log_weight, b.particles().log_weight));
  CHECK(same_bits(a.particles().log_likelihood, b.particles().log_likelihood));
  CHECK(same_bits(a.particles().log_prior, b.particles().log_prior));
  CHECK(same_bits(a.state.adaptation.rw_scale, b.state.adaptation.rw_scale));
  CHECK(same_bits(a.state.adaptation.imh_share, b.state.adaptation.imh_share));
  CHECK(same_bits(a.state.adaptation.t_share, b.state.adaptation.t_share));
  REQUIRE(a.stages().size() == b.stages().size());
  for (std::size_t s = 0; s < a.stages().size(); ++s) {
    CAPTURE(s);
    const StageRecord& x = a.stages()[s];
    const StageRecord& y = b.stages()[s];
    CHECK(x.stage == y.stage);
    CHECK(same_bits(x.zeta, y.zeta));
    CHECK(same_bits(x.ess, y.ess));
    CHECK(x.resampled == y.resampled);
    CHECK(x.mcmc_steps == y.mcmc_steps);
    CHECK(same_bits(x.acceptance_rate, y.acceptance_rate));
    CHECK(same_bits(x.rw_acceptance, y.rw_acceptance));
    CHECK(same_bits(x.imh_acceptance, y.imh_acceptance));
    CHECK(same_bits(x.imh_share, y.imh_share));
    CHECK(same_bits(x.rw_scale, y.rw_scale));
    CHECK(same_bits(x.decorrelation, y.decorrelation));
    if (same_calls) {
      CHECK(x.evaluations == y.evaluations);
      CHECK(x.surrogate_evaluations == y.surrogate_evaluations);
      CHECK(x.screened == y.screened);
    }
    CHECK(x.failed_evaluations == y.failed_evaluations);
    CHECK(x.outside_support == y.outside_support);
    CHECK(same_bits(x.log_evidence_increment, y.log_evidence_increment));
    CHECK(same_bits(x.log_evidence, y.log_evidence));
  }
}

SmcOptions small_options(int particles, std::uint64_t seed) {
  SmcOptions o;
  o.particles = particles;
  o.seed = seed;
  o.threads = 1;
  return o;
}

// Gaussian5's posterior at N = 4000: every mean within 0.08 sd, every sd within 6 %, log Z within
// 0.3 (≈ 5 Monte Carlo errors).
void check_gaussian5_posterior(const SmcResult& r, const Gaussian5& g) {
  const Eigen::VectorXd mean = r.particles().mean();
  const Eigen::VectorXd sd = r.particles().covariance().diagonal().cwiseSqrt();
  for (int a = 0; a < 5; ++a) {
    CAPTURE(a);
    CHECK(std::fabs(mean[a] - g.mu[a]) < 0.08 * g.sd[a]);
    CHECK(std::fabs(sd[a] / g.sd[a] - 1.0) < 0.06);
  }
  CHECK(std::fabs(r.log_evidence() - g.log_z) < 0.3);
}

// A run that also keeps the state after every stage in `states` (for the resume tests).
SmcResult run_keeping_states(const Prior& prior, const LogLikelihood& loglik, const SmcOptions& options,
                             std::vector<SmcState>& states) {
  SmcCallbacks keep;
  keep.stage = [&](const SmcState& s) {
    states.push_back(s);
    return true;
  };
  return run(prior, loglik, options, keep);
}

}  // namespace

TEST_CASE("5-D Gaussian posterior: moments and log-evidence") {
  const Gaussian5 target;
  const SmcOptions options = small_options(4000, 2024);
  const SmcResult r = run(target.prior, target, options);
  REQUIRE_MESSAGE(r.converged(), r.brief_report());
  const Eigen::VectorXd mean = r.particles().mean();
  const Eigen::VectorXd sd = r.particles().covariance().diagonal().cwiseSqrt();
  // Monte Carlo error with N = 4000 near-independent draws: 0.016 σ for a mean, 1.1 % for an sd,
  // ≈ 0.06 for log Z; the bounds are ~5 of those.
  for (int a = 0; a < 5; ++a) {
    CAPTURE(a);
    CHECK(std::fabs(mean[a] - target.mu[a]) < 0.08 * target.sd[a]);
    CHECK(std::fabs(sd[a] / target.sd[a] - 1.0) < 0.06);
  }
  CHECK(std::fabs(r.log_evidence() - target.log_z) < 0.3);
  CHECK(r.state.zeta == 1.0);
  CHECK(r.state.evaluations() < 20L * options.particles);  // the evaluation budget per N
  CHECK(r.state.failed_evaluations() == 0);
  // Each intermediate stage ends exactly on the ESS target; the last one at or above it.
  const auto& st = r.stages();
  for (std::size_t s = 1; s + 1 < st.size(); ++s) {
    CHECK(st[s].ess == doctest::Approx(0.5 * options.particles).epsilon(1e-6));
  }
  CHECK(st.back().ess >= 0.5 * options.particles * (1.0 - 1e-9));
  CHECK(r.brief_report().find("converged") != std::string::npos);
}

TEST_CASE("bimodal mixture: mode weights 0.3 / 0.7") {
  const Bimodal2 target;
  const SmcResult r = run(target.prior, target, small_options(10000, 7));
  REQUIRE_MESSAGE(r.converged(), r.brief_report());
  const ParticleCloud& c = r.particles();
  const Eigen::VectorXd W = c.normalized_weights();
  double low = 0.0;
  for (int i = 0; i < c.size(); ++i) {
    if (c.theta(0, i) + c.theta(1, i) < 0.0) low += W[i];
  }
  CHECK(low == doctest::Approx(0.3).epsilon(0.1));  // 0.3 ± 0.03
  CHECK(std::fabs(r.log_evidence() - target.log_z) < 0.2);
  // Within each mode the spread is that of N(±3, I).
  double m2 = 0.0, wsum = 0.0;
  for (int i = 0; i < c.size(); ++i) {
    if (c.theta(0, i) + c.theta(1, i) > 0.0) {
      m2 += W[i] * (c.theta(0, i) - 3.0) * (c.theta(0, i) - 3.0);
      wsum += W[i];
    }
  }
  CHECK(m2 / wsum == doctest::Approx(1.0).epsilon(0.1));
}

TEST_CASE("a likelihood that fails on part of the prior: failures are counted, never abort") {
  const FailingHalf target;
  const SmcResult r = run(target.prior, target, small_options(6000, 99));
  REQUIRE_MESSAGE(r.converged(), r.brief_report());
  CHECK(r.state.failed_evaluations() > 0);
  CHECK(r.stages()[0].failed_evaluations > 0.4 * 6000);  // half the prior fails
  CHECK(r.stages()[0].failed_evaluations < 0.6 * 6000);
  const ParticleCloud& c = r.particles();
  const Eigen::VectorXd W = c.normalized_weights();
  int weighted_in_failed_region = 0;
  for (int i = 0; i < c.size(); ++i) weighted_in_failed_region += W[i] > 0.0 && c.theta(0, i) > 0.0;
  CHECK(weighted_in_failed_region == 0);
  const Eigen::VectorXd mean = c.mean();
  const Eigen::MatrixXd cov = c.covariance();
  CHECK(mean[0] == doctest::Approx(-std::sqrt(2.0 / M_PI)).epsilon(0.05));
  CHECK(cov(0, 0) == doctest::Approx(1.0 - 2.0 / M_PI).epsilon(0.1));
  CHECK(std::fabs(mean[1]) < 0.08);
  CHECK(cov(1, 1) == doctest::Approx(1.0).epsilon(0.1));
  CHECK(std::fabs(r.log_evidence() - target.log_z) < 0.2);
}

TEST_CASE("a likelihood that fails everywhere gives a clear error") {
  const FunctionLogLikelihood broken(
      [](const double*, int) { return std::numeric_limits<double>::quiet_NaN(); });
  const UniformBoxPrior prior(Eigen::VectorXd::Zero(2), Eigen::VectorXd::Ones(2));
  const SmcResult r = run(prior, broken, small_options(500, 1));
  CHECK(r.status == SmcStatus::kAllFailed);
  CHECK(r.message.find("failed for all 500 prior draws") != std::string::npos);
  CHECK(r.stages().size() == 1);
  CHECK(r.state.failed_evaluations() == 500);
}

TEST_CASE("bit-identical results on 1 and 4 threads") {
  const Gaussian5 target;
  SmcOptions options = small_options(3000, 5);
  const SmcResult one = run(target.prior, target, options);
  options.threads = 4;
  const SmcResult four = run(target.prior, target, options);
  REQUIRE(one.converged());
  CHECK(one.threads == 1);
  CHECK(four.threads == 4);
  check_identical(one, four);
  // Also for the mixture kernel's random-walk share and a failing region.
  const FailingHalf failing;
  options.threads = 1;
  const SmcResult f1 = run(failing.prior, failing, options);
  options.threads = 3;
  const SmcResult f3 = run(failing.prior, failing, options);
  check_identical(f1, f3);
}

TEST_CASE("resuming from the state after stage k reproduces the uninterrupted run") {
  const Gaussian5 target;
  const SmcOptions options = small_options(2000, 77);
  std::vector<SmcState> states;
  SmcCallbacks callbacks;
  callbacks.stage = [&](const SmcState& s) {
    states.push_back(s);
    return true;
  };
  const SmcResult full = run(target.prior, target, options, callbacks);
  REQUIRE(full.converged());
  REQUIRE(states.size() == full.stages().size());
  for (std::size_t k : {std::size_t{0}, std::size_t{3}, states.size() - 2}) {
    CAPTURE(k);
    const SmcResult resumed = resume(states[k], target.prior, target, options);
    REQUIRE(resumed.converged());
    check_identical(full, resumed);
  }
  // Resuming a finished state is a no-op that reports convergence: not one likelihood call.
  std::atomic<long> calls{0};
  const FunctionLogLikelihood counted([&](const double* theta, int d) {
    ++calls;
    return target.evaluate(theta, d, nullptr);
  });
  const SmcResult done = resume(full.state, target.prior, counted, options);
  CHECK(done.converged());
  CHECK(calls == 0);
  check_identical(full, done);
}

TEST_CASE("a stage callback stops the run and resume continues it bit for bit") {
  const Gaussian5 target;
  SmcOptions options = small_options(2000, 31);
  SmcCallbacks stop;
  stop.stage = [](const SmcState& s) { return s.stage < 4; };
  const SmcResult stopped = run(target.prior, target, options, stop);
  CHECK(stopped.status == SmcStatus::kStopped);
  CHECK(stopped.state.stage == 4);
  options.threads = 2;  // a resumed run may use another thread count
  const SmcResult resumed = resume(stopped.state, target.prior, target, options);
  options.threads = 1;
  const SmcResult full = run(target.prior, target, options);
  check_identical(full, resumed);
}

TEST_CASE("resume refuses a state that does not fit") {
  const Gaussian5 target;
  SmcOptions options = small_options(1000, 3);
  SmcCallbacks stop;
  stop.stage = [](const SmcState& s) { return s.stage < 2; };
  const SmcResult stopped = run(target.prior, target, options, stop);
  REQUIRE(stopped.status == SmcStatus::kStopped);
  SmcOptions other = options;
  other.seed = 4;
  SmcResult r = resume(stopped.state, target.prior, target, other);
  CHECK(r.status == SmcStatus::kInvalidState);
  CHECK(r.message.find("seed") != std::string::npos);
  other = options;
  other.particles = 999;
  r = resume(stopped.state, target.prior, target, other);
  CHECK(r.status == SmcStatus::kInvalidState);
  SmcState bad = stopped.state;
  bad.stream_version += 1;
  CHECK(resume(bad, target.prior, target, options).status == SmcStatus::kInvalidState);
  bad = stopped.state;
  bad.records.pop_back();
  CHECK(resume(bad, target.prior, target, options).status == SmcStatus::kInvalidState);
}

// Every per-particle array must have N entries (ℓ̃ and payloads may be absent), and every option
// the path depends on must be the state's; the message names the field. threads and max_stages
// may differ.
TEST_CASE("resume refuses per-particle arrays of another size and other path options, naming them") {
  const Gaussian5 target;
  const SmcOptions options = small_options(1000, 3);
  SmcCallbacks stop;
  stop.stage = [](const SmcState& s) { return s.stage < 2; };
  const SmcResult stopped = run(target.prior, target, options, stop);
  REQUIRE(stopped.status == SmcStatus::kStopped);
  struct Array {
    const char* name;
    void (*edit)(ParticleCloud&);
  };
  const Array arrays[] = {
      {"log_weight", [](ParticleCloud& c) { c.log_weight.resize(999); }},
      {"log_likelihood", [](ParticleCloud& c) { c.log_likelihood.resize(1001); }},
      {"log_prior", [](ParticleCloud& c) { c.log_prior.resize(0); }},
      {"surrogate_log_likelihood", [](ParticleCloud& c) { c.surrogate_log_likelihood.setZero(5); }},
      {"payload", [](ParticleCloud& c) { c.payload.setZero(3, 7); }},
  };
  for (const Array& a : arrays) {
    CAPTURE(a.name);
    SmcState bad = stopped.state;
    a.edit(bad.particles);
    const SmcResult r = resume(bad, target.prior, target, options);
    CHECK(r.status == SmcStatus::kInvalidState);
    CHECK(r.message.find(std::string("particles.") + a.name) != std::string::npos);
  }
  struct Option {
    const char* name;
    void (*edit)(SmcOptions&);
  };
  const Option changed[] = {
      {"ess_target", [](SmcOptions& o) { o.ess_target = 0.7; }},
      {"resample_threshold", [](SmcOptions& o) { o.resample_threshold = 0.5; }},
      {"resampling", [](SmcOptions& o) { o.resampling = ResamplingScheme::kResidual; }},
      {"kernel", [](SmcOptions& o) { o.kernel = KernelType::kRandomWalk; }},
      {"mcmc_steps", [](SmcOptions& o) { o.mcmc_steps = 2; }},
      {"decorrelation_target", [](SmcOptions& o) { o.decorrelation_target = 0.6; }},
      {"final_decorrelation_target", [](SmcOptions& o) { o.final_decorrelation_target = 2.0; }},
      {"min_mcmc_steps", [](SmcOptions& o) { o.min_mcmc_steps = 2; }},
      {"max_mcmc_steps", [](SmcOptions& o) { o.max_mcmc_steps = 10; }},
      {"rw_target_acceptance", [](SmcOptions& o) { o.rw_target_acceptance = 0.25; }},
      {"imh_inflation", [](SmcOptions& o) { o.imh_inflation = 1.1; }},
      {"min_kernel_share", [](SmcOptions& o) { o.min_kernel_share = 0.1; }},
      {"surrogate_tempering", [](SmcOptions& o) { o.surrogate_tempering = true; }},
  };
  for (const Option& k : changed) {
    CAPTURE(k.name);
    SmcOptions other = options;
    k.edit(other);
    REQUIRE(other.validate(nullptr));
    const SmcResult r = resume(stopped.state, target.prior, target, other);
    CHECK(r.status == SmcStatus::kInvalidState);
    CHECK(r.message.find(std::string("options.") + k.name + " = ") != std::string::npos);
  }
  // Absent ℓ̃ and payloads, another thread count and a higher max_stages resume the same run.
  SmcState bare = stopped.state;
  bare.particles.surrogate_log_likelihood.resize(0);
  bare.particles.payload.resize(0, 0);
  SmcOptions other = options;
  other.threads = 2;
  other.max_stages = 1000;
  check_identical(run(target.prior, target, options), resume(bare, target.prior, target, other));
}

TEST_CASE("invalid options are reported with the field, nothing runs") {
  const Gaussian5 target;
  SmcOptions options;
  options.ess_target = 2.0;
  const SmcResult r = run(target.prior, target, options);
  CHECK(r.status == SmcStatus::kInvalidOptions);
  CHECK(r.message.find("ess_target") != std::string::npos);
  CHECK(r.stages().empty());
}

TEST_CASE("max_stages ends the run with its own status") {
  const Gaussian5 target;
  SmcOptions options = small_options(1000, 3);
  options.max_stages = 2;
  const SmcResult r = run(target.prior, target, options);
  CHECK(r.status == SmcStatus::kMaxStages);
  CHECK(r.state.stage == 2);
  CHECK(r.state.zeta < 1.0);
}

// Records every batch and checks that no evaluated point lies outside the prior; overrides
// evaluate_batch() as an MPI layer would.
struct RecordingLikelihood final : LogLikelihood {
  const LogLikelihood& inner;
  const Prior& prior;
  mutable std::vector<BatchContext> batches;
  mutable long columns = 0;
  mutable long outside = 0;
  RecordingLikelihood(const LogLikelihood& l, const Prior& p) : inner(l), prior(p) {}
  double evaluate(const double* theta, int d, Workspace* thread) const override {
    return inner.evaluate(theta, d, thread);
  }
  void evaluate_batch(const Eigen::Ref<const Eigen::MatrixXd>& theta,
                      Eigen::Ref<Eigen::VectorXd> loglik, const BatchContext& ctx) const override {
    batches.push_back(ctx);
    columns += theta.cols();
    for (Eigen::Index j = 0; j < theta.cols(); ++j) outside += !prior.in_support(theta.col(j).data());
    LogLikelihood::evaluate_batch(theta, loglik, ctx);
  }
};

TEST_CASE("one batch per stage and move, proposals outside the prior are never evaluated") {
  const Gaussian5 target;
  const RecordingLikelihood recording(target, target.prior);
  SmcOptions options = small_options(2000, 12);
  options.threads = 2;
  const SmcResult r = run(target.prior, recording, options);
  REQUIRE(r.converged());
  CHECK(recording.outside == 0);
  CHECK(recording.columns == r.state.evaluations());
  CHECK(r.state.outside_support() > 0);  // the early stages do propose outside
  std::size_t expected_batches = 1;
  for (const StageRecord& s : r.stages()) expected_batches += static_cast<std::size_t>(s.mcmc_steps);
  REQUIRE(recording.batches.size() == expected_batches);
  CHECK(recording.batches[0].stage == 0);
  CHECK(recording.batches[0].move == -1);
  CHECK(recording.batches[1].stage == 1);
  CHECK(recording.batches[1].move == 0);
  for (const BatchContext& b : recording.batches) CHECK(b.threads == 2);
}

TEST_CASE("a fixed number of MCMC steps, every kernel and every resampling scheme") {
  const Gaussian5 target;
  for (KernelType kernel : {KernelType::kRandomWalk, KernelType::kIndependent, KernelType::kMixture}) {
    for (ResamplingScheme scheme : {ResamplingScheme::kSystematic, ResamplingScheme::kStratified,
                                    ResamplingScheme::kMultinomial, ResamplingScheme::kResidual}) {
      CAPTURE(to_string(kernel));
      CAPTURE(to_string(scheme));
      SmcOptions options = small_options(2000, 21);
      options.kernel = kernel;
      options.resampling = scheme;
      options.mcmc_steps = kernel == KernelType::kRandomWalk ? 8 : 3;
      const SmcResult r = run(target.prior, target, options);
      REQUIRE(r.converged());
      for (std::size_t s = 1; s < r.stages().size(); ++s) {
        CHECK(r.stages()[s].mcmc_steps == options.mcmc_steps);
      }
      if (kernel == KernelType::kRandomWalk) CHECK(r.stages().back().imh_share == 0.0);
      if (kernel == KernelType::kIndependent) CHECK(r.stages().back().imh_share == 1.0);
      const Eigen::VectorXd mean = r.particles().mean();
      const Eigen::VectorXd sd = r.particles().covariance().diagonal().cwiseSqrt();
      for (int a = 0; a < 5; ++a) {
        CHECK(std::fabs(mean[a] - target.mu[a]) < 0.2 * target.sd[a]);
        CHECK(std::fabs(sd[a] / target.sd[a] - 1.0) < 0.15);
      }
      CHECK(std::fabs(r.log_evidence() - target.log_z) < 0.5);
    }
  }
}

TEST_CASE("random-walk scale adapts towards its target acceptance") {
  const Gaussian5 target;
  SmcOptions options = small_options(2000, 8);
  options.kernel = KernelType::kRandomWalk;
  const SmcResult r = run(target.prior, target, options);
  REQUIRE(r.converged());
  // After the first stages the acceptance settles near rw_target_acceptance = 0.3.
  for (std::size_t s = 3; s < r.stages().size(); ++s) {
    CHECK(r.stages()[s].rw_acceptance == doctest::Approx(0.3).epsilon(0.35));
  }
}

TEST_CASE("the progress callback sees every stage record") {
  const Gaussian5 target;
  std::vector<StageRecord> seen;
  std::vector<std::string> lines;
  SmcCallbacks callbacks;
  callbacks.progress = [&](const StageRecord& rec) {
    seen.push_back(rec);
    lines.push_back(SmcResult::stage_line(rec));
  };
  const SmcResult r = run(target.prior, target, small_options(1000, 2), callbacks);
  REQUIRE(r.converged());
  REQUIRE(seen.size() == r.stages().size());
  double log_z = 0.0;
  for (std::size_t s = 0; s < seen.size(); ++s) {
    CHECK(seen[s].stage == static_cast<int>(s));
    CHECK(same_bits(seen[s].zeta, r.stages()[s].zeta));
    log_z += seen[s].log_evidence_increment;
    CHECK(lines[s].find("stage") == 0);
  }
  CHECK(log_z == doctest::Approx(r.log_evidence()).epsilon(1e-12));
  CHECK(seen.back().zeta == 1.0);
}

TEST_CASE("dimension 1 and 10 (the run-time-dimension code path) recover an isotropic Gaussian") {
  for (int d : {1, 10}) {
    CAPTURE(d);
    // ℓ = log N(θ; c, s² I), prior U[−4, 4]^d: posterior N(c, s² I), log Z = −d log 8.
    const double s = 0.3;
    const FunctionLogLikelihood loglik([s](const double* theta, int dim) {
      double q = 0.0;
      for (int a = 0; a < dim; ++a) {
        const double z = (theta[a] - 0.1 * a) / s;
        q += z * z;
      }
      return -0.5 * q - dim * std::log(s * std::sqrt(2.0 * M_PI));
    });
    const UniformBoxPrior prior(Eigen::VectorXd::Constant(d, -4.0), Eigen::VectorXd::Constant(d, 4.0));
    SmcOptions options = small_options(3000, 4);
    options.threads = 2;
    const SmcResult r = run(prior, loglik, options);
    REQUIRE_MESSAGE(r.converged(), r.brief_report());
    const Eigen::VectorXd mean = r.particles().mean();
    const Eigen::MatrixXd cov = r.particles().covariance();
    for (int a = 0; a < d; ++a) {
      CHECK(std::fabs(mean[a] - 0.1 * a) < 0.1 * s);
      CHECK(std::sqrt(cov(a, a)) == doctest::Approx(s).epsilon(0.08));
    }
    CHECK(std::fabs(r.log_evidence() + d * std::log(8.0)) < 0.3);
  }
}

namespace {

// Gaussian5 with payloads [θ of the evaluation, its ℓ], as a forward model keeps the
// observables behind ℓ.
struct PayloadGaussian5 final : LogLikelihood {
  Gaussian5 base;
  mutable std::atomic<long> written{0};
  int payload_size() const override { return 6; }
  double evaluate(const double* theta, int d, Workspace* t) const override { return base.evaluate(theta, d, t); }
  double evaluate_with_payload(const double* theta, int d, Workspace* t, double* payload,
                               const double* /*handoff*/) const override {
    const double v = base.evaluate(theta, d, t);
    if (payload == nullptr) return v;
    ++written;
    std::copy(theta, theta + d, payload);
    payload[5] = v;
    return v;
  }
};

}  // namespace

TEST_CASE("payloads travel with their particles, on any thread count") {
  const PayloadGaussian5 one_thread, three_threads;
  SmcOptions options = small_options(2000, 13);
  const SmcResult a = run(one_thread.base.prior, one_thread, options);
  options.threads = 3;
  const SmcResult b = run(three_threads.base.prior, three_threads, options);
  REQUIRE(a.converged());
  check_identical(a, b);
  CHECK(same_bits(a.particles().payload, b.particles().payload));
  // Every particle's payload is the one its own θ produced (accepted moves and resampling copy
  // it, a rejected proposal's is dropped), and every evaluation wrote one.
  const ParticleCloud& c = a.particles();
  REQUIRE(c.payload.rows() == 6);
  CHECK(same_bits(Eigen::MatrixXd(c.payload.topRows(5)), c.theta));
  CHECK(same_bits(Eigen::VectorXd(c.payload.row(5).transpose()), c.log_likelihood));
  CHECK(one_thread.written == a.state.evaluations());
  // A resumed run gets the payloads back from the state and ends with the same bytes.
  std::vector<SmcState> states;
  SmcCallbacks keep;
  keep.stage = [&](const SmcState& s) {
    states.push_back(s);
    return true;
  };
  options.threads = 1;
  const PayloadGaussian5 again;
  run(again.base.prior, again, options, keep);
  REQUIRE(states.size() > 3);
  const SmcResult resumed = resume(states[2], again.base.prior, again, options);
  check_identical(a, resumed);
  CHECK(same_bits(a.particles().payload, resumed.particles().payload));
}


TEST_CASE("delayed acceptance with an exact surrogate makes the plain run's moves") {
  // ℓ̃ = ℓ: stage 1 is the plain MH test with the same uniform and stage 2 always accepts, so
  // the particles are those of the run without a surrogate, bit for bit (the stage-2 uniform is
  // drawn after every other number of the particle's stream). Kernels without the mixture's
  // cost-based adaptation, whose costs differ by construction.
  for (KernelType kernel : {KernelType::kRandomWalk, KernelType::kIndependent}) {
    CAPTURE(to_string(kernel));
    const Gaussian5 plain;
    const DelayedGaussian5 delayed(0);
    SmcOptions options = small_options(1500, 8);
    options.kernel = kernel;
    const SmcResult a = run(plain.prior, plain, options);
    const SmcResult b = run(delayed.base.prior, delayed, options);
    REQUIRE(a.converged());
    check_identical(a, b, false);  // call counts differ, see below
    long screened = 0, surrogate = 0;
    for (const StageRecord& r : b.stages()) {
      screened += r.screened;
      surrogate += r.surrogate_evaluations;
    }
    CHECK(screened > 0);
    CHECK(surrogate == delayed.approx.calls);
    CHECK(b.state.evaluations() == delayed.calls);
    CHECK(b.state.evaluations() + screened == a.state.evaluations());
  }
}

TEST_CASE("delayed acceptance with a wrong or failing surrogate still samples the posterior") {
  // The composite kernel is π-invariant whatever ℓ̃ is: moments and log Z as in the plain test
  // (same bounds: ~5 Monte Carlo errors at N = 4000), with fewer calls of ℓ.
  for (int kind : {1, 2}) {
    CAPTURE(kind);
    const DelayedGaussian5 target(kind);
    const SmcOptions options = small_options(4000, 2024);
    const SmcResult r = run(target.base.prior, target, options);
    REQUIRE_MESSAGE(r.converged(), r.brief_report());
    const long full_calls = target.calls, surrogate_calls = target.approx.calls;
    check_gaussian5_posterior(r, target.base);
    // Stored ℓ̃ is the surrogate's value, or ℓ where it failed.
    const ParticleCloud& c = r.particles();
    for (int i = 0; i < c.size(); ++i) {
      const double expect = kind == 2 && c.theta(0, i) > 0.5 ? c.log_likelihood[i]
                                                             : target.approx.evaluate(c.theta.col(i).data(), 5, 0);
      CHECK(same_bits(c.surrogate_log_likelihood[i], expect));
    }
    long screened = 0;
    for (const StageRecord& s : r.stages()) screened += s.screened;
    CHECK(screened > 0);
    // The calls the likelihoods counted themselves: ℓ̃ once per prior draw and per in-support
    // proposal, ℓ once per prior draw and per proposal stage 1 let through.
    CHECK(r.state.evaluations() == full_calls);
    CHECK(r.state.surrogate_evaluations() == surrogate_calls);
    CHECK(surrogate_calls == full_calls + screened);
  }
}

TEST_CASE("delayed acceptance: bit-identical on 1 and 3 threads and on resume") {
  const DelayedGaussian5 target(2);
  SmcOptions options = small_options(2000, 41);
  std::vector<SmcState> states;
  const SmcResult one = run_keeping_states(target.base.prior, target, options, states);
  options.threads = 3;
  const SmcResult three = run(target.base.prior, target, options);
  REQUIRE(one.converged());
  check_identical(one, three);
  CHECK(same_bits(one.particles().surrogate_log_likelihood, three.particles().surrogate_log_likelihood));
  REQUIRE(states.size() > 3);
  const SmcResult resumed = resume(states[2], target.base.prior, target, options);
  check_identical(one, resumed);
  // A state without ℓ̃ (a checkpoint of a run without delayed acceptance): the engine evaluates
  // it, deterministically, and the run continues as before.
  SmcState bare = states[2];
  bare.particles.surrogate_log_likelihood.resize(0);
  const SmcResult refilled = resume(bare, target.base.prior, target, options);
  check_identical(one, refilled, false);
  CHECK(same_bits(one.particles().theta, refilled.particles().theta));
}


// Every full evaluation (prior draws and MCMC proposals that pass stage 1, after the batch's
// compaction) receives the handoff of its own θ, and handing it on changes nothing else: the
// run is the one without a handoff, bit for bit, on 1 and 3 threads.
TEST_CASE("delayed acceptance hands the surrogate's result for θ to the full evaluation of θ") {
  const DelayedGaussian5 plain(2);
  const HandoffGaussian5 handed(2);
  SmcOptions options = small_options(2000, 41);
  const SmcResult a = run(plain.base.prior, plain, options);
  const SmcResult b = run(handed.base.prior, handed, options);
  REQUIRE(a.converged());
  check_identical(a, b);
  CHECK(handed.handed == handed.calls);
  CHECK(handed.calls == b.state.evaluations());
  CHECK(handed.wrong == 0);
  CHECK(handed.invalid == 0);
  options.threads = 3;
  const HandoffGaussian5 three(2);
  check_identical(a, run(three.base.prior, three, options));
  CHECK(three.wrong == 0);
}

namespace {

SmcOptions multifidelity_options(int particles, std::uint64_t seed) {
  SmcOptions o = small_options(particles, seed);
  o.surrogate_tempering = true;
  return o;
}

// Where the β stages start: the first record whose β is above 0.
std::size_t first_beta_stage(const SmcResult& r) {
  std::size_t s = 0;
  while (s < r.stages().size() && r.stages()[s].beta <= 0.0) ++s;
  return s;
}

}  // namespace

// Multifidelity tempering: ζ on ℓ̃ alone, then β from ℓ̃ to ℓ at ζ = 1. With the deliberately
// wrong surrogates (mean off by half an sd, sds 30 % wide; kind 2 also failing on half of the
// posterior) the output is the posterior of ℓ, not of ℓ̃: moments and log Z within the plain
// test's bounds, while ℓ is called less often than with delayed acceptance alone (a surrogate
// this poor needs several β stages, each moving on ℓ).
TEST_CASE("multifidelity tempering: a wrong surrogate's path still ends at the exact posterior") {
  for (int kind : {1, 2}) {
    CAPTURE(kind);
    const DelayedGaussian5 target(kind);
    const SmcResult r = run(target.base.prior, target, multifidelity_options(4000, 2024));
    REQUIRE_MESSAGE(r.converged(), r.brief_report());
    check_gaussian5_posterior(r, target.base);
    // The path: β = 0 until ζ = 1, then β rises to 1 at ζ = 1 (this ℓ̃ needs several stages).
    const std::size_t b = first_beta_stage(r);
    REQUIRE(b < r.stages().size());
    CHECK(r.stages()[b - 1].zeta == 1.0);
    for (std::size_t s = b; s < r.stages().size(); ++s) {
      CHECK(r.stages()[s].zeta == 1.0);
      CHECK(r.stages()[s].beta > r.stages()[s - 1].beta);
    }
    CHECK(r.stages().size() - b >= 2);
    CHECK(r.state.beta == 1.0);
    // The output's decorrelating moves: on ℓ̃ at ζ = 1, and again at β = 1 (several β stages at
    // ESS ≈ α·N copied many particles on the way).
    const SmcOptions defaults;
    CHECK(r.stages()[b - 1].decorrelation >= defaults.final_decorrelation_target);
    CHECK(r.stages().back().decorrelation >= defaults.final_decorrelation_target);
    // ℓ only where ℓ̃ failed before the bridge; the bridge evaluates every particle once.
    long before = 0;
    for (std::size_t s = 0; s < b; ++s) before += r.stages()[s].evaluations;
    if (kind == 1) CHECK(before == 0);
    if (kind == 2) CHECK(before > 0);
    // Outside the moves, ℓ is evaluated in the bridge (every particle once, at stage b) and, for
    // kind 2, in one batch of the prior draws whose ℓ̃ failed (θ₀ > 0.5: 2.5/6 of U[−3, 3]).
    REQUIRE(target.unmoved_batches.size() == (kind == 2 ? 2u : 1u));
    CHECK(target.unmoved_batches.back() == std::pair<int, long>(static_cast<int>(b), 4000L));
    if (kind == 2) {
      CHECK(target.unmoved_batches[0].first == 0);
      CHECK(target.unmoved_batches[0].second == r.stages()[0].evaluations);
      CHECK(std::abs(target.unmoved_batches[0].second - 4000L * 2.5 / 6.0) < 100.0);  // 3 binomial sds
    }
    CHECK(r.state.evaluations() == target.calls);
    // Final cloud: ℓ and ℓ̃ (ℓ where ℓ̃ failed) of each particle.
    const ParticleCloud& c = r.particles();
    for (int i = 0; i < c.size(); ++i) {
      const double* x = c.theta.col(i).data();
      CHECK(same_bits(c.log_likelihood[i], target.base.evaluate(x, 5, 0)));
      const double expect = kind == 2 && x[0] > 0.5 ? c.log_likelihood[i] : target.approx.evaluate(x, 5, 0);
      CHECK(same_bits(c.surrogate_log_likelihood[i], expect));
    }
    const DelayedGaussian5 again(kind);
    const SmcResult plain = run(again.base.prior, again, small_options(4000, 2024));
    MESSAGE("kind " << kind << ": " << r.stages().size() - b << " beta stages, " << r.state.evaluations()
                    << " calls of l against " << plain.state.evaluations() << " with delayed acceptance alone");
    CHECK(r.state.evaluations() < 0.8 * plain.state.evaluations());
  }
}

TEST_CASE("multifidelity tempering with an exact surrogate bridges in one stage with ESS = N") {
  const DelayedGaussian5 target(0);
  const SmcResult r = run(target.base.prior, target, multifidelity_options(2000, 5));
  REQUIRE(r.converged());
  const std::size_t b = first_beta_stage(r);
  REQUIRE(b + 1 == r.stages().size());  // one β stage, straight to 1
  CHECK(r.stages()[b].beta == 1.0);
  CHECK(r.stages()[b].ess == doctest::Approx(2000.0).epsilon(1e-12));
  // ... after a bridge that evaluated ℓ for every particle (ESS = N holds even without one).
  REQUIRE(target.unmoved_batches.size() == 1);
  CHECK(target.unmoved_batches[0] == std::pair<int, long>(static_cast<int>(b), 2000L));
  // Resampling at ESS = N copies nobody: the ζ = 1 stage on ℓ̃ made the final target's moves, the
  // bridge the ordinary target's.
  const SmcOptions defaults;
  CHECK(r.stages()[b - 1].decorrelation >= defaults.final_decorrelation_target);
  CHECK(r.stages()[b].decorrelation >= defaults.decorrelation_target);
  CHECK(r.stages()[b].mcmc_steps <= 2);
  // The ζ stages on ℓ̃ = ℓ alone already estimate the analytic log Z (the bridge adds ≈ 0).
  CHECK(std::fabs(r.stages()[b - 1].log_evidence - target.base.log_z) < 0.3);
  // ℓ̃ = ℓ: stage 2 never rejects, so every full evaluation of the moves is an acceptance.
  const StageRecord& last = r.stages()[b];
  const double accepted = last.acceptance_rate * 2000.0 * last.mcmc_steps;
  CHECK(accepted == doctest::Approx(static_cast<double>(last.evaluations - 2000)));
  CHECK(std::fabs(r.log_evidence() - target.base.log_z) < 0.3);
}

TEST_CASE("multifidelity tempering: bit-identical on 1 and 3 threads and on resume in either phase") {
  const DelayedGaussian5 target(2);
  SmcOptions options = multifidelity_options(2000, 41);
  std::vector<SmcState> states;
  const SmcResult one = run_keeping_states(target.base.prior, target, options, states);
  REQUIRE(one.converged());
  options.threads = 3;
  const SmcResult three = run(target.base.prior, target, options);
  check_identical(one, three);
  CHECK(same_bits(one.state.beta, three.state.beta));
  CHECK(same_bits(one.particles().surrogate_log_likelihood, three.particles().surrogate_log_likelihood));
  const std::size_t b = first_beta_stage(one);
  REQUIRE(b + 1 < states.size());  // a state inside the β stages exists
  for (std::size_t k : {std::size_t{2}, b - 1, b}) {
    CAPTURE(k);
    const SmcResult resumed = resume(states[k], target.base.prior, target, options);
    check_identical(one, resumed);
    CHECK(same_bits(one.particles().surrogate_log_likelihood, resumed.particles().surrogate_log_likelihood));
  }
  // β moves only at ζ = 1.
  SmcState odd = states[2];
  odd.beta = 0.5;
  const SmcResult incoherent = resume(odd, target.base.prior, target, options);
  CHECK(incoherent.status == SmcStatus::kInvalidState);
  CHECK(incoherent.message.find("zeta") != std::string::npos);
  // A surrogate-phase state needs the multifidelity run that made it.
  options.surrogate_tempering = false;
  const SmcResult refused = resume(states[2], target.base.prior, target, options);
  CHECK(refused.status == SmcStatus::kInvalidState);
  CHECK(refused.message.find("beta") != std::string::npos);
}

TEST_CASE("multifidelity tempering hands every full evaluation its own θ's surrogate handoff") {
  const HandoffGaussian5 handed(2);
  SmcOptions options = multifidelity_options(2000, 41);
  options.threads = 3;
  const SmcResult r = run(handed.base.prior, handed, options);
  REQUIRE(r.converged());
  CHECK(handed.handed == handed.calls);  // the bridge, the moves and ℓ where ℓ̃ failed
  CHECK(handed.calls == r.state.evaluations());
  CHECK(handed.wrong == 0);
  CHECK(handed.invalid == 0);
  // Handing on changes nothing but the bridge's second ℓ̃ batch (for the handoffs).
  const DelayedGaussian5 plain(2);
  options.threads = 1;
  const SmcResult a = run(plain.base.prior, plain, options);
  check_identical(a, r, false);
  CHECK(a.state.evaluations() == r.state.evaluations());
  CHECK(a.state.surrogate_evaluations() + 2000 == r.state.surrogate_evaluations());
}

// A surrogate that fails without writing its handoff: the engine zeroes every handoff before the
// surrogate's call, so ℓ receives zeros there, never another θ's handoff (with delayed
// acceptance alone and with multifidelity tempering, whose ζ stages call ℓ where ℓ̃ fails).
TEST_CASE("a surrogate that fails without writing hands zeros, not the previous θ's handoff") {
  for (bool multifidelity : {false, true}) {
    CAPTURE(multifidelity);
    const HandoffGaussian5 handed(2, true);
    SmcOptions options = multifidelity ? multifidelity_options(2000, 41) : small_options(2000, 41);
    options.threads = 3;
    const SmcResult r = run(handed.base.prior, handed, options);
    REQUIRE(r.converged());
    CHECK(handed.handed == handed.calls);
    CHECK(handed.wrong == 0);
    CHECK(handed.invalid == 0);
    CHECK(handed.zeros > 100);  // ℓ̃ fails on half of the prior
  }
}

namespace {

SmcOptions waste_free_options(int particles, std::uint64_t seed, int chain_length) {
  SmcOptions o = small_options(particles, seed);
  o.waste_free = chain_length;
  return o;
}

// The layout of a waste-free stage's output (options.hpp): chain j is particles jP … jP + P − 1,
// one eve per chain, and the moves the record counts as accepted are exactly the chains' changes
// of state from one particle to the next.
void check_chain_layout(const SmcResult& r, int chain_length) {
  const ParticleCloud& c = r.particles();
  const int n = c.size(), chains = (n + chain_length - 1) / chain_length;
  long changes = 0, steps = 0;
  for (int j = 0; j < chains; ++j) {
    for (int i = j * chain_length + 1; i < std::min(n, (j + 1) * chain_length); ++i) {
      CHECK(c.eve[static_cast<std::size_t>(i)] == c.eve[static_cast<std::size_t>(i - 1)]);
      changes += c.theta.col(i) != c.theta.col(i - 1) ? 1 : 0;
      ++steps;
    }
  }
  const StageRecord& last = r.stages().back();
  CHECK(last.mcmc_steps == chain_length - 1);
  CHECK(last.resampled);
  const long proposals = static_cast<long>(chains) * (chain_length - 1);
  // Every state is kept except the last chain's tail beyond N, so the cut changes are not seen.
  const double accepted = last.acceptance_rate * static_cast<double>(proposals);
  CHECK(static_cast<double>(changes) <= accepted + 1e-6);
  CHECK(static_cast<double>(changes) >= accepted - (proposals - steps) - 1e-6);
}

}  // namespace

// Waste-free SMC: ⌈N/P⌉ resampled chain starts, P − 1 moves each, every state kept. The analytic
// posterior and log Z of Gaussian5, for N a multiple of P and not.
TEST_CASE("waste-free SMC: the Gaussian posterior and log Z, P − 1 moves of the chains per stage") {
  const Gaussian5 target;
  for (const auto& [n, p] : {std::pair{4000, 10}, std::pair{3995, 10}, std::pair{4000, 40}}) {
    CAPTURE(n);
    CAPTURE(p);
    const SmcResult r = run(target.prior, target, waste_free_options(n, 2024, p));
    REQUIRE_MESSAGE(r.converged(), r.brief_report());
    check_gaussian5_posterior(r, target);
    const int chains = (n + p - 1) / p;
    for (std::size_t s = 1; s < r.stages().size(); ++s) {
      const StageRecord& st = r.stages()[s];
      CAPTURE(s);
      CHECK(st.mcmc_steps == p - 1);
      CHECK(st.evaluations + st.outside_support == static_cast<long>(chains) * (p - 1));
    }
    check_chain_layout(r, p);
  }
}

TEST_CASE("waste-free SMC: bit-identical on 1 and 3 threads and on resume, the option part of the path") {
  const Gaussian5 target;
  SmcOptions options = waste_free_options(2000, 13, 8);
  std::vector<SmcState> states;
  const SmcResult one = run_keeping_states(target.prior, target, options, states);
  REQUIRE(one.converged());
  options.threads = 3;
  const SmcResult three = run(target.prior, target, options);
  check_identical(one, three);
  CHECK(one.particles().eve == three.particles().eve);
  options.threads = 1;
  for (std::size_t k : {std::size_t{0}, std::size_t{2}, states.size() - 2}) {
    CAPTURE(k);
    const SmcResult resumed = resume(states[k], target.prior, target, options);
    check_identical(one, resumed);
  }
  options.waste_free = 0;
  const SmcResult refused = resume(states[2], target.prior, target, options);
  CHECK(refused.status == SmcStatus::kInvalidState);
  CHECK(refused.message.find("waste_free") != std::string::npos);
}

TEST_CASE("waste-free SMC with multifidelity tempering: a wrong surrogate still gives the posterior") {
  for (int kind : {1, 2}) {
    CAPTURE(kind);
    const DelayedGaussian5 target(kind);
    SmcOptions options = multifidelity_options(4000, 2024);
    options.waste_free = 10;
    const SmcResult r = run(target.base.prior, target, options);
    REQUIRE_MESSAGE(r.converged(), r.brief_report());
    check_gaussian5_posterior(r, target.base);
    CHECK(r.state.beta == 1.0);
    CHECK(r.state.evaluations() == target.calls);
    check_chain_layout(r, 10);
    options.threads = 3;
    const DelayedGaussian5 again(kind);
    check_identical(r, run(again.base.prior, again, options));
  }
}
