// SMC checkpoints (io/smc_checkpoint.hpp): every field survives the file bit for bit, a run
// resumed from a checkpoint file ends exactly as the uninterrupted run, and damaged files are
// refused with a message naming the file.
#include <doctest/doctest.h>

#include <cstring>
#include <set>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>

#include "../smc/targets.hpp"
#include "../support/cli.hpp"
#include "io/hash.hpp"
#include "io/input_error.hpp"
#include "io/smc_checkpoint.hpp"
#include "smc/sampler.hpp"

namespace {

namespace fs = std::filesystem;
using namespace kessel;

fs::path scratch(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / "kessel_test_checkpoint";
  fs::create_directories(dir);
  return dir / name;
}

smc::SmcOptions small_options() {
  smc::SmcOptions o;
  o.particles = 300;
  o.seed = 11;
  o.threads = 1;
  return o;
}

bool same_bits(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         (a.size() == 0 ||  // an empty matrix's data() may be null
          std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<std::size_t>(a.size())) == 0);
}

void check_same_state(const smc::SmcState& a, const smc::SmcState& b) {
  CHECK(a.stage == b.stage);
  CHECK(std::memcmp(&a.zeta, &b.zeta, sizeof a.zeta) == 0);
  CHECK(std::memcmp(&a.beta, &b.beta, sizeof a.beta) == 0);
  CHECK(std::memcmp(&a.log_evidence, &b.log_evidence, sizeof a.log_evidence) == 0);
  CHECK(same_bits(a.particles.theta, b.particles.theta));
  CHECK(same_bits(a.particles.log_weight, b.particles.log_weight));
  CHECK(same_bits(a.particles.log_likelihood, b.particles.log_likelihood));
  CHECK(same_bits(a.particles.log_prior, b.particles.log_prior));
  CHECK(same_bits(a.particles.payload, b.particles.payload));
  CHECK(same_bits(a.particles.surrogate_log_likelihood, b.particles.surrogate_log_likelihood));
  CHECK(a.particles.eve == b.particles.eve);
  CHECK(a.adaptation.rw_scale == b.adaptation.rw_scale);
  CHECK(a.adaptation.imh_share == b.adaptation.imh_share);
  CHECK(a.adaptation.t_share == b.adaptation.t_share);
  CHECK(a.seed == b.seed);
  CHECK(a.options.particles == b.options.particles);
  CHECK(a.options.kernel == b.options.kernel);
  CHECK(a.options.resampling == b.options.resampling);
  CHECK(a.options.ess_target == b.options.ess_target);
  CHECK(a.options.imh_inflation == b.options.imh_inflation);
  CHECK(a.options.surrogate_tempering == b.options.surrogate_tempering);
  CHECK(a.options.waste_free == b.options.waste_free);
  CHECK(a.options.seed == b.options.seed);
  REQUIRE(a.records.size() == b.records.size());
  for (std::size_t k = 0; k < a.records.size(); ++k) {
    const auto &x = a.records[k], &y = b.records[k];
    CHECK(x.zeta == y.zeta);
    CHECK(x.beta == y.beta);
    CHECK(x.ess == y.ess);
    CHECK(x.resampled == y.resampled);
    CHECK(x.mcmc_steps == y.mcmc_steps);
    CHECK(x.evaluations == y.evaluations);
    CHECK(x.log_evidence_increment == y.log_evidence_increment);
    CHECK(x.rw_scale == y.rw_scale);
  }
}

}  // namespace

TEST_CASE("an SMC checkpoint stores the state bit for bit") {
  const smc::test::Gaussian5 target;
  smc::SmcCallbacks cb;
  cb.stage = [](const smc::SmcState& s) { return s.stage < 2; };
  const smc::SmcResult stopped = smc::run(target.prior, target, small_options(), cb);
  REQUIRE(stopped.status == smc::SmcStatus::kStopped);
  const fs::path file = scratch("state.ckpt");
  smc::SmcState state = stopped.state;  // with payloads (smc/likelihood.hpp)
  state.particles.payload = Eigen::MatrixXd::Random(7, state.particles.size());
  state.particles.surrogate_log_likelihood = Eigen::VectorXd::Random(state.particles.size());
  state.beta = 0.375;  // a multifidelity run's fidelity exponent (smc/sampler.hpp)
  state.records.back().beta = 0.375;
  io::write_smc_checkpoint(file.string(), state, 0x1234abcdULL);
  const auto back = io::read_smc_checkpoint(file.string());
  REQUIRE(back.has_value());
  CHECK(back->identity == 0x1234abcdULL);
  check_same_state(state, back->states.at(0));
  CHECK_FALSE(test::temporary_left(file));
  CHECK_FALSE(io::read_smc_checkpoint(scratch("missing.ckpt").string()).has_value());
}

TEST_CASE("a checkpoint of several runs keeps each run's state, eves included, in order") {
  const smc::test::Gaussian5 target;
  smc::SmcCallbacks cb;
  cb.stage = [](const smc::SmcState& s) { return s.stage < 3; };
  const smc::SmcResult a = smc::run(target.prior, target, small_options(), cb);
  REQUIRE(a.state.particles.eve.size() == static_cast<std::size_t>(a.state.particles.size()));
  // after 3 resamplings some eves have died out: the eves are not 0…N−1 any more
  CHECK(std::set<int>(a.state.particles.eve.begin(), a.state.particles.eve.end()).size() <
        a.state.particles.eve.size());
  smc::SmcState without_eves = a.state, empty;
  without_eves.particles.eve.clear();
  const fs::path file = scratch("runs.ckpt");
  io::write_smc_checkpoint(file.string(), {&a.state, &without_eves, &empty}, 9);
  const auto back = io::read_smc_checkpoint(file.string());
  REQUIRE(back.has_value());
  REQUIRE(back->states.size() == 3);
  check_same_state(a.state, back->states[0]);
  check_same_state(without_eves, back->states[1]);
  CHECK(back->states[2].stage == -1);
}

TEST_CASE("a run resumed from a checkpoint file ends as the uninterrupted run") {
  const smc::test::Gaussian5 target;
  const smc::SmcResult full = smc::run(target.prior, target, small_options());
  REQUIRE(full.converged());
  const fs::path file = scratch("resume.ckpt");
  smc::SmcCallbacks cb;
  cb.stage = [&](const smc::SmcState& s) {
    io::write_smc_checkpoint(file.string(), s, 7);
    return s.stage < 3;  // "killed" after stage 3: only the file survives
  };
  REQUIRE(smc::run(target.prior, target, small_options(), cb).status == smc::SmcStatus::kStopped);
  const auto back = io::read_smc_checkpoint(file.string());
  REQUIRE(back.has_value());
  CHECK(back->states.at(0).stage == 3);
  smc::SmcOptions two = small_options();
  two.threads = 2;
  const smc::SmcResult resumed = smc::resume(back->states.at(0), target.prior, target, two);
  REQUIRE(resumed.converged());
  check_same_state(full.state, resumed.state);
}

TEST_CASE("a waste-free run resumed from a checkpoint file ends as the uninterrupted run") {
  const smc::test::Gaussian5 target;
  smc::SmcOptions o = small_options();
  o.waste_free = 6;
  const smc::SmcResult full = smc::run(target.prior, target, o);
  REQUIRE(full.converged());
  const fs::path file = scratch("waste_free.ckpt");
  smc::SmcCallbacks cb;
  cb.stage = [&](const smc::SmcState& s) {
    io::write_smc_checkpoint(file.string(), s, 7);
    return s.stage < 2;
  };
  REQUIRE(smc::run(target.prior, target, o, cb).status == smc::SmcStatus::kStopped);
  const auto back = io::read_smc_checkpoint(file.string());
  REQUIRE(back.has_value());
  CHECK(back->states.at(0).options.waste_free == 6);
  const smc::SmcResult resumed = smc::resume(back->states.at(0), target.prior, target, o);
  REQUIRE(resumed.converged());
  check_same_state(full.state, resumed.state);
  smc::SmcOptions standard = small_options();  // the stages' kind is part of the path
  CHECK(smc::resume(back->states.at(0), target.prior, target, standard).status == smc::SmcStatus::kInvalidState);
}

TEST_CASE("a damaged checkpoint is refused naming the file") {
  const smc::test::Gaussian5 target;
  smc::SmcCallbacks cb;
  cb.stage = [](const smc::SmcState& s) { return s.stage < 1; };
  const smc::SmcResult stopped = smc::run(target.prior, target, small_options(), cb);
  const fs::path file = scratch("damaged.ckpt");
  io::write_smc_checkpoint(file.string(), stopped.state, 1);
  const std::string bytes = io::read_file_bytes(file.string());
  auto rewrite = [&](const std::string& b) {
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    out << b;
  };
  auto message = [&] {
    try {
      (void)io::read_smc_checkpoint(file.string());
    } catch (const io::InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  rewrite(bytes.substr(0, bytes.size() / 2));
  CHECK(message().find("damaged.ckpt") != std::string::npos);
  std::string flipped = bytes;
  flipped[bytes.size() / 2] = static_cast<char>(flipped[bytes.size() / 2] ^ 0x10);
  rewrite(flipped);
  CHECK(message().find("checksum") != std::string::npos);
  rewrite("not a checkpoint at all");
  CHECK(message().find("not a kessel SMC checkpoint") != std::string::npos);
  CHECK_FALSE(io::is_smc_checkpoint(file.string()));
  CHECK_FALSE(io::is_smc_checkpoint(scratch("absent.ckpt").string()));
  rewrite(bytes);
  CHECK(io::is_smc_checkpoint(file.string()));
}

// A checkpoint whose checksum is right but whose values the engine never stores (a NaN or +∞
// weight or log-likelihood, a non-finite θ; −∞ is allowed) is refused like a damaged one.
TEST_CASE("a checkpoint with non-finite weights, likelihoods or parameters is refused") {
  const smc::test::Gaussian5 target;
  smc::SmcCallbacks cb;
  cb.stage = [](const smc::SmcState& s) { return s.stage < 1; };
  const smc::SmcState good = smc::run(target.prior, target, small_options(), cb).state;
  const fs::path file = scratch("nonfinite.ckpt");
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  const std::function<void(smc::SmcState&)> edits[] = {
      [&](smc::SmcState& s) { s.particles.log_weight[3] = nan; },
      [&](smc::SmcState& s) { s.particles.log_weight[0] = inf; },
      [&](smc::SmcState& s) { s.particles.log_likelihood[7] = nan; },
      [&](smc::SmcState& s) { s.particles.theta(2, 5) = inf; },
  };
  for (const auto& edit : edits) {
    smc::SmcState bad = good;
    edit(bad);
    io::write_smc_checkpoint(file.string(), bad, 1);
    CHECK_THROWS_AS(io::read_smc_checkpoint(file.string()), io::InputError);
  }
  smc::SmcState zero_weight = good;  // −∞: a zero weight and a failed evaluation are states
  zero_weight.particles.log_weight[1] = -inf;
  zero_weight.particles.log_likelihood[1] = -inf;
  io::write_smc_checkpoint(file.string(), zero_weight, 1);
  CHECK(io::read_smc_checkpoint(file.string()).has_value());
}
