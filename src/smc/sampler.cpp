#include "smc/sampler.hpp"

#include <algorithm>
#include <atomic>
#include <boost/math/special_functions/erf.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <memory>
#include <sstream>
#include <utility>
#include <vector>

#include "smc/resampling.hpp"
#include "smc/tempering.hpp"
#include "smc/weights.hpp"

namespace kessel::smc {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// Φ⁻¹(p), the standard normal quantile.
double normal_quantile(double p) { return -std::sqrt(2.0) * boost::math::erfc_inv(2.0 * p); }

// Random-walk scale update: for a Gaussian target the acceptance of a scaled random walk is
// ≈ 2Φ(−λ√d c/2), so multiplying λ by Φ⁻¹(a*/2)/Φ⁻¹(a/2) moves the acceptance a to a* in one
// step there; elsewhere it is a damped fixed-point iteration (ratio clipped to [1/2, 2]).
double adapted_rw_scale(double scale, double acceptance, double target) {
  const double a = std::clamp(acceptance, 0.01, 0.99);
  const double ratio = normal_quantile(0.5 * target) / normal_quantile(0.5 * a);
  return scale * std::clamp(ratio, 0.5, 2.0);
}

// Mixture share of the independent kernel from the kernels' jump per unit of likelihood cost e
// (a call of ℓ costs 1, one of the surrogate ℓ̃ surrogate_cost):
// p = e_imh² / (e_imh² + e_rw²), so the better kernel takes nearly all particles while the other
// keeps enough to be measured.
double adapted_imh_share(double share, const MoveStats& s, double min_share, double surrogate_cost) {
  if (s.proposals_imh == 0 || s.proposals_rw == 0) return share;
  auto cost = [&](long calls, long surrogate_calls) {
    return std::max(static_cast<double>(calls) + surrogate_cost * static_cast<double>(surrogate_calls), 1.0);
  };
  const double e_imh = s.jump_imh / cost(s.evaluations_imh, s.surrogate_evaluations_imh);
  const double e_rw = s.jump_rw / cost(s.evaluations_rw, s.surrogate_evaluations_rw);
  const double denom = e_imh * e_imh + e_rw * e_rw;
  if (!(denom > 0.0)) return share;
  return std::clamp(e_imh * e_imh / denom, min_share, 1.0 - min_share);
}

// The Student-t family's share of the independent proposals by the same rule, between the t and
// the Gaussian proposals: τ = e_t² / (e_t² + e_g²) within [min_share, 1 − min_share].
double adapted_t_share(double share, const MoveStats& s, double min_share, double surrogate_cost) {
  MoveStats pair;  // t as "imh", Gaussian as "rw"
  pair.proposals_imh = s.proposals_t;
  pair.evaluations_imh = s.evaluations_t;
  pair.surrogate_evaluations_imh = s.surrogate_evaluations_t;
  pair.jump_imh = s.jump_t;
  pair.proposals_rw = s.proposals_imh - s.proposals_t;
  pair.evaluations_rw = s.evaluations_imh - s.evaluations_t;
  pair.surrogate_evaluations_rw = s.surrogate_evaluations_imh - s.surrogate_evaluations_t;
  pair.jump_rw = s.jump_imh - s.jump_t;
  return adapted_imh_share(share, pair, min_share, surrogate_cost);
}

// Multifidelity tempering's first phase (β = 0): ℓ̃ as the likelihood, and ℓ where ℓ̃ fails (the
// surrogate is defined as ℓ there, mcmc.hpp), reached the way the moves reach it (through the
// failed surrogate's handoff), so that ℓ is one function of θ; counts the calls of ℓ. A batch is
// one batch of ℓ̃, then one of ℓ for the columns where ℓ̃ failed, both through evaluate_batch.
class SurrogateTarget final : public LogLikelihood {
 public:
  SurrogateTarget(const LogLikelihood& full, const LogLikelihood& surrogate)
      : full_(full), surrogate_(surrogate) {}
  // One θ: a batch of one column on one thread.
  double evaluate(const double* theta, int d, Workspace* /*workspace*/) const override {
    Eigen::VectorXd value(1);
    evaluate_batch(Eigen::Map<const Eigen::MatrixXd>(theta, d, 1), value, BatchContext{0, -1, 1});
    return value[0];
  }
  void evaluate_batch(const Eigen::Ref<const Eigen::MatrixXd>& theta, Eigen::Ref<Eigen::VectorXd> loglik,
                      const BatchContext& ctx) const override {
    const Eigen::Index n = theta.cols();
    Eigen::MatrixXd handoff = Eigen::MatrixXd::Zero(surrogate_.handoff_size(), n);  // zeros = none
    BatchContext first{ctx.stage, ctx.move, ctx.threads, {}, ctx.workspaces};
    if (handoff.rows() > 0) first.payloads.out = &handoff;
    surrogate_.evaluate_batch(theta, loglik, first);
    std::vector<Eigen::Index> failed;
    for (Eigen::Index j = 0; j < n; ++j)
      if (!std::isfinite(loglik[j])) failed.push_back(j);
    if (failed.empty()) return;
    const auto m = static_cast<Eigen::Index>(failed.size());
    Eigen::MatrixXd theta_f(theta.rows(), m), handoff_f(handoff.rows(), m);
    for (Eigen::Index k = 0; k < m; ++k) {
      theta_f.col(k) = theta.col(failed[static_cast<std::size_t>(k)]);
      handoff_f.col(k) = handoff.col(failed[static_cast<std::size_t>(k)]);
    }
    BatchContext second{ctx.stage, ctx.move, ctx.threads, {}, ctx.workspaces};
    if (handoff.rows() > 0) second.payloads.handoff = &handoff_f;
    Eigen::VectorXd values(m);
    full_.evaluate_batch(theta_f, values, second);
    full_calls_ += m;
    for (Eigen::Index k = 0; k < m; ++k) loglik[failed[static_cast<std::size_t>(k)]] = values[k];
  }
  long full_calls() const { return full_calls_; }

 private:
  const LogLikelihood& full_;
  const LogLikelihood& surrogate_;
  mutable std::atomic<long> full_calls_{0};
};

class Engine {
 public:
  Engine(const Prior& prior, const LogLikelihood& loglik, const SmcOptions& options,
         const SmcCallbacks& callbacks)
      : prior_(prior),
        loglik_(loglik),
        options_(options),
        callbacks_(callbacks),
        n_(options.particles),
        d_(prior.dimension()),
        p_(loglik.payload_size()),
        surrogate_(loglik.surrogate()),
        threads_(resolve_threads(options.threads)),
        multifidelity_(options.surrogate_tempering && surrogate_ != nullptr),
        chains_(options.waste_free > 0 ? (n_ + options.waste_free - 1) / options.waste_free : 0),
        workspaces_(threads_),
        rejuvenator_(prior, loglik, chains_ > 0 ? chains_ : n_, threads_, workspaces_),
        W_(n_),
        W_next_(n_) {
    if (multifidelity_) {
      surrogate_target_ = std::make_unique<SurrogateTarget>(loglik, *surrogate_);
      surrogate_rejuvenator_ =
          std::make_unique<Rejuvenator>(prior, *surrogate_target_, chains_ > 0 ? chains_ : n_, threads_, workspaces_);
    }
  }

  SmcResult run(SmcState state) {
    SmcResult result;
    result.threads = threads_;
    result.status = SmcStatus::kConverged;
    state.options = options_;
    ParticleCloud& cloud = state.particles;
    if (state.stage >= 0 && (cloud.payload.rows() != p_ || cloud.payload.cols() != n_))
      cloud.payload.setZero(p_, n_);  // a state without payloads: none until the next evaluations
    if (state.stage >= 0 && cloud.surrogate_log_likelihood.size() != n_)  // a state without ℓ̃
      cloud.surrogate_log_likelihood.setConstant(n_, std::numeric_limits<double>::quiet_NaN());
    if (state.stage >= 0 && surrogate_ != nullptr && !surrogate_phase(state)) {  // a state without ℓ̃: evaluate it
      BatchTally unused;
      fill_surrogate(cloud, {state.stage, -1, threads_, {}, &workspaces_}, unused);
    }
    while (!state.finished()) {
      if (state.stage >= options_.max_stages) {
        result.status = SmcStatus::kMaxStages;
        std::ostringstream msg;
        msg << "zeta = " << state.zeta;
        if (multifidelity_) msg << ", beta = " << state.beta;
        msg << " after max_stages = " << options_.max_stages << " stages";
        result.message = msg.str();
        break;
      }
      StageRecord record;
      const bool ok = state.stage < 0 ? (multifidelity_ ? initialize_surrogate(state, record)
                                                        : initialize(state, record))
                                      : advance(state, record);
      state.records.push_back(record);
      if (!ok) {
        result.status = SmcStatus::kAllFailed;
        std::ostringstream msg;
        if (record.stage == 0) {
          msg << "the likelihood failed for all " << record.evaluations
              << " prior draws; check the model and the prior bounds";
        } else {
          msg << "no particle with positive weight has a finite likelihood at stage "
              << record.stage;
        }
        result.message = msg.str();
        break;
      }
      if (callbacks_.progress) callbacks_.progress(record);
      if (callbacks_.stage && !callbacks_.stage(state)) {
        if (!state.finished()) {
          result.status = SmcStatus::kStopped;
          result.message = "stopped by the stage callback after stage " +
                           std::to_string(state.stage);
        }
        break;
      }
    }
    result.state = std::move(state);
    return result;
  }

 private:
  // Stage 0: θ_i ~ p from stream (seed, kInit, 0, 0, i), one batch evaluation.
  bool initialize(SmcState& state, StageRecord& record) {
    const auto start = Clock::now();
    ParticleCloud& c = state.particles;
    c.resize(d_, n_, p_);
    draw_prior(state.seed, c);
    BatchTally tally, surrogate_tally;
    BatchContext ctx{0, -1, threads_, {}, &workspaces_};
    if (p_ > 0) ctx.payloads.out = &c.payload;
    // With a handoff, ℓ̃ first (its handoffs, zero where ℓ̃ writes none, then start ℓ); else ℓ,
    // then ℓ̃.
    const int h = surrogate_ != nullptr ? surrogate_->handoff_size() : 0;
    Eigen::MatrixXd handoff = Eigen::MatrixXd::Zero(h, h > 0 ? n_ : 0);
    Eigen::VectorXd surrogate_values(h > 0 ? n_ : 0);
    if (h > 0) {
      BatchContext first{0, -1, threads_, {}, &workspaces_};
      first.payloads.out = &handoff;
      evaluate_counted(*surrogate_, c.theta, surrogate_values, first, surrogate_tally);
      ctx.payloads.handoff = &handoff;
    }
    evaluate_counted(loglik_, c.theta, c.log_likelihood, ctx, tally);
    if (h > 0) {
      c.surrogate_log_likelihood.resize(n_);
      for (int i = 0; i < n_; ++i)
        c.surrogate_log_likelihood[i] = surrogate_or_full(surrogate_values[i], c.log_likelihood[i]);
    } else if (surrogate_ != nullptr) {
      fill_surrogate(c, {0, -1, threads_, {}, &workspaces_}, surrogate_tally);
    }
    state.stage = 0;
    state.zeta = 0.0;
    state.log_evidence = 0.0;
    record.stage = 0;
    record.ess = n_;
    record.evaluations = tally.evaluations;
    record.failed_evaluations = tally.failed;
    record.surrogate_evaluations = surrogate_tally.evaluations;
    record.likelihood_seconds = tally.seconds + surrogate_tally.seconds;
    record.seconds = seconds_since(start);
    return tally.failed < tally.evaluations;
  }

  // Multifidelity tempering's first phase (β = 0): the cloud's log_likelihood is ℓ̃.
  bool surrogate_phase(const SmcState& state) const { return multifidelity_ && state.beta <= 0.0; }

  // Stage 0 with multifidelity tempering: the prior draws (as initialize()), ℓ̃ only.
  bool initialize_surrogate(SmcState& state, StageRecord& record) {
    const auto start = Clock::now();
    ParticleCloud& c = state.particles;
    c.resize(d_, n_, p_);
    draw_prior(state.seed, c);
    BatchTally tally;
    const long full_before = surrogate_target_->full_calls();
    evaluate_counted(*surrogate_target_, c.theta, c.log_likelihood, {0, -1, threads_, {}, &workspaces_}, tally);
    state.stage = 0;
    state.zeta = 0.0;
    state.beta = 0.0;
    state.log_evidence = 0.0;
    record.stage = 0;
    record.beta = 0.0;
    record.ess = n_;
    record.evaluations = surrogate_target_->full_calls() - full_before;
    record.failed_evaluations = tally.failed;
    record.surrogate_evaluations = tally.evaluations;
    record.likelihood_seconds = tally.seconds;
    record.seconds = seconds_since(start);
    return tally.failed < tally.evaluations;
  }

  // θ_i ~ p from stream (seed, kInit, 0, 0, i), and log p(θ_i).
  void draw_prior(std::uint64_t seed, ParticleCloud& c) {
    const std::uint64_t prefix = stream_prefix(seed, StreamPurpose::kInit, 0, 0);
#pragma omp parallel for schedule(static) num_threads(threads_)
    for (int i = 0; i < n_; ++i) {
      Rng rng(stream_key(prefix, static_cast<std::uint64_t>(i)));
      prior_.sample(rng, c.theta.col(i).data());
      c.log_prior[i] = prior_.log_density(c.theta.col(i).data());
    }
    c.log_weight.setZero();
  }

  // Where ℓ̃ failed (−∞ or NaN) it is ℓ (mcmc.hpp).
  static double surrogate_or_full(double surrogate, double full) {
    return surrogate > -std::numeric_limits<double>::infinity() ? surrogate : full;
  }

  // ℓ̃ for the particles whose surrogate_log_likelihood is not known (NaN or missing), in one
  // batch; where ℓ̃ fails it is ℓ (mcmc.hpp).
  void fill_surrogate(ParticleCloud& c, const BatchContext& ctx, BatchTally& tally) {
    if (c.surrogate_log_likelihood.size() != n_)
      c.surrogate_log_likelihood.setConstant(n_, std::numeric_limits<double>::quiet_NaN());
    std::vector<int> missing;
    for (int i = 0; i < n_; ++i)
      if (std::isnan(c.surrogate_log_likelihood[i])) missing.push_back(i);
    if (missing.empty()) return;
    Eigen::MatrixXd theta(d_, static_cast<Eigen::Index>(missing.size()));
    for (std::size_t k = 0; k < missing.size(); ++k) theta.col(static_cast<Eigen::Index>(k)) = c.theta.col(missing[k]);
    Eigen::VectorXd values(theta.cols());
    evaluate_counted(*surrogate_, theta, values, ctx, tally);
    for (std::size_t k = 0; k < missing.size(); ++k) {
      const double v = values[static_cast<Eigen::Index>(k)];
      const int i = missing[k];
      c.surrogate_log_likelihood[i] = surrogate_or_full(v, c.log_likelihood[i]);
    }
  }

  // Whether this stage's moves decorrelate the output (final_decorrelation_target): the stage at
  // ζ = 1; with multifidelity tempering the ζ = 1 stage on ℓ̃ (cheap moves), and the stage that
  // reaches β = 1 unless it is a bridge straight to β = 1 whose resampling made at most
  // kFewDuplicates·N copies (at ESS ≈ N it hardly changes the cloud; a poor ℓ̃'s β path does).
  bool final_moves(const SmcState& state, bool on_surrogate, int duplicates, double beta_before) const {
    constexpr double kFewDuplicates = 0.05;
    if (state.zeta < 1.0) return false;
    if (!multifidelity_ || on_surrogate) return true;
    const bool quiet_bridge = beta_before <= 0.0 && duplicates <= kFewDuplicates * n_;
    return state.beta >= 1.0 && !quiet_bridge;
  }

  // The bridge to the full likelihood (multifidelity tempering, first stage at ζ = 1): ℓ for
  // every particle, started from its surrogate's handoff; the cloud's ℓ̃ (ℓ where ℓ̃ failed)
  // moves to surrogate_log_likelihood. (If no particle then has a finite ℓ, the run ends with
  // kAllFailed and its state is not resumable.)
  void bridge(ParticleCloud& c, int s, BatchTally& tally, BatchTally& surrogate_tally) {
    c.surrogate_log_likelihood = c.log_likelihood;
    BatchContext ctx{s, -1, threads_, {}, &workspaces_};
    if (p_ > 0) ctx.payloads.out = &c.payload;
    const int h = surrogate_->handoff_size();
    Eigen::MatrixXd handoff = Eigen::MatrixXd::Zero(h, h > 0 ? n_ : 0);  // zero where ℓ̃ writes none
    if (h > 0) {  // ℓ̃ again, for its handoffs (the same values: one function of θ)
      Eigen::VectorXd again(n_);
      BatchContext first{s, -1, threads_, {}, &workspaces_};
      first.payloads.out = &handoff;
      evaluate_counted(*surrogate_, c.theta, again, first, surrogate_tally);
      ctx.payloads.handoff = &handoff;
    }
    evaluate_counted(loglik_, c.theta, c.log_likelihood, ctx, tally);
  }

  // ℓ_i − ℓ̃_i, the log incremental weight per unit of β; −∞ where ℓ failed.
  void fidelity_gap(const ParticleCloud& c) {
    gap_.resize(n_);
    for (int i = 0; i < n_; ++i) {
      const double l = c.log_likelihood[i], lt = c.surrogate_log_likelihood[i];
      gap_[i] = l > -std::numeric_limits<double>::infinity() && lt > -std::numeric_limits<double>::infinity()
                    ? l - lt : -std::numeric_limits<double>::infinity();
    }
  }

  // 1. Tempering and reweighting (sampler.hpp): ζ on the cloud's ℓ (ℓ̃ while β = 0), or, with
  // multifidelity tempering at ζ = 1, β on ℓ − ℓ̃ (after the bridge, the first time).
  bool reweight(SmcState& state, StageRecord& record, BatchTally& tally, BatchTally& surrogate_tally) {
    ParticleCloud& c = state.particles;
    const bool fidelity = multifidelity_ && state.zeta >= 1.0;
    if (fidelity && state.beta <= 0.0) bridge(c, record.stage, tally, surrogate_tally);
    if (fidelity) fidelity_gap(c);
    const Eigen::VectorXd& increment = fidelity ? gap_ : c.log_likelihood;
    double& level = fidelity ? state.beta : state.zeta;
    normalize_log_weights(c.log_weight, W_);
    const TemperingStep step =
        next_tempering_step(W_, increment, 1.0 - level, options_.ess_target, &W_next_);
    if (!step.ok) return false;
    level = step.reached_max ? 1.0 : std::min(level + step.delta, 1.0);
    for (int i = 0; i < n_; ++i) {
      if (c.log_weight[i] > -std::numeric_limits<double>::infinity()) {
        c.log_weight[i] += step.delta * increment[i];
      }
    }
    std::swap(W_, W_next_);  // = normalize_log_weights(c.log_weight), from the tempering's exps
    state.log_evidence += step.log_increment;
    record.zeta = state.zeta;
    record.beta = state.beta;
    record.ess = effective_sample_size(W_);
    record.log_evidence_increment = step.log_increment;
    record.log_evidence = state.log_evidence;
    return true;
  }

  // Standard resampling (sampler.hpp, step 4): N offspring of the weighted cloud, in place;
  // returns the offspring beyond the first of their ancestor.
  int resample_cloud(SmcState& state, int s) {
    ParticleCloud& c = state.particles;
    Rng rng(state.seed, StreamPurpose::kResample, static_cast<std::uint64_t>(s), 0, 0);
    resample_offspring(options_.resampling, W_, n_, rng, counts_);
    offspring_to_ancestors(counts_, ancestors_);
    const int duplicates =
        n_ - static_cast<int>(std::count_if(counts_.begin(), counts_.end(), [](int k) { return k > 0; }));
    ParticleCloud& next = spare_;
    next.resize(d_, n_, p_);
    if (c.eve.size() != static_cast<std::size_t>(n_)) next.eve.clear();  // a state without eves (cloud.hpp)
    for (int i = 0; i < n_; ++i) copy_particle(c, ancestors_[static_cast<std::size_t>(i)], next, i);
    next.log_weight.setZero();
    std::swap(c, next);
    return duplicates;
  }

  // Particle a of `from` into slot i of `to`: every per-particle array (the eve if both have them).
  void copy_particle(const ParticleCloud& from, int a, ParticleCloud& to, int i) const {
    to.theta.col(i) = from.theta.col(a);
    to.log_likelihood[i] = from.log_likelihood[a];
    to.log_prior[i] = from.log_prior[a];
    to.surrogate_log_likelihood[i] = from.surrogate_log_likelihood[a];
    if (p_ > 0) to.payload.col(i) = from.payload.col(a);
    if (!to.eve.empty() && !from.eve.empty()) to.eve[static_cast<std::size_t>(i)] = from.eve[static_cast<std::size_t>(a)];
  }

  // Waste-free resampling (options.hpp, waste_free): M = ⌈N/P⌉ chain starts drawn from the
  // weighted cloud by the run's scheme, into chain_cloud_; they are the chains' first states.
  void start_chains(SmcState& state, int s) {
    ParticleCloud& c = state.particles;
    Rng rng(state.seed, StreamPurpose::kResample, static_cast<std::uint64_t>(s), 0, 0);
    resample_offspring(options_.resampling, W_, chains_, rng, counts_);
    offspring_to_ancestors(counts_, ancestors_);
    chain_cloud_.resize(d_, chains_, p_);
    if (c.eve.size() != static_cast<std::size_t>(n_)) chain_cloud_.eve.clear();
    for (int j = 0; j < chains_; ++j) copy_particle(c, ancestors_[static_cast<std::size_t>(j)], chain_cloud_, j);
    chain_cloud_.log_weight.setZero();
    keep_chain_states(c, 0);
  }

  // Slots jP + step of the cloud ← the chains' current states; the last chain is cut at N.
  void keep_chain_states(ParticleCloud& c, int step) const {
    for (int j = 0; j < chains_; ++j) {
      const long i = static_cast<long>(j) * options_.waste_free + step;
      if (i < n_) copy_particle(chain_cloud_, j, c, static_cast<int>(i));
    }
  }

  // One move of every particle of `cloud` (rejuvenator's), then the kernels' adaptation
  // (options.hpp: random-walk scale, mixture and Student-t shares).
  MoveStats move_once(Rejuvenator& rejuvenator, ParticleCloud& cloud, SmcState& state, int s, int move,
                      double cost, BatchTally& tally, BatchTally& surrogate_tally, StageRecord& record) {
    KernelAdaptation& adapt = state.adaptation;
    if (!(adapt.rw_scale > 0.0)) adapt.rw_scale = 2.38 / std::sqrt(static_cast<double>(d_));
    double share = adapt.imh_share;
    if (options_.kernel == KernelType::kRandomWalk) share = 0.0;
    if (options_.kernel == KernelType::kIndependent) share = 1.0;
    record.rw_scale = adapt.rw_scale;
    const MoveStats m = rejuvenator.move(cloud, state.zeta, share, adapt.rw_scale, state.seed, s, move,
                                         tally, surrogate_tally, state.beta,
                                         options_.kernel == KernelType::kMixture ? adapt.t_share : 0.0);
    if (m.proposals_rw > 0) {
      adapt.rw_scale = adapted_rw_scale(adapt.rw_scale, static_cast<double>(m.accepted_rw) / m.proposals_rw,
                                        options_.rw_target_acceptance);
    }
    if (options_.kernel == KernelType::kMixture) {
      adapt.imh_share = adapted_imh_share(adapt.imh_share, m, options_.min_kernel_share, cost);
      adapt.t_share = adapted_t_share(adapt.t_share, m, options_.min_kernel_share, cost);
    }
    return m;
  }

  // Step 5, standard: moves of the whole cloud until the stage's decorrelation target (or
  // exactly mcmc_steps); returns the moves made, their sums in *total, D in *decorrelation.
  int standard_moves(Rejuvenator& rejuvenator, SmcState& state, int s, double target, double cost,
                     BatchTally& tally, BatchTally& surrogate_tally, StageRecord& record,
                     MoveStats* total, double* decorrelation) {
    int moves = 0;
    for (;;) {
      const MoveStats m = move_once(rejuvenator, state.particles, state, s, moves, cost, tally,
                                    surrogate_tally, record);
      ++moves;
      *total += m;
      *decorrelation += (m.jump_rw + m.jump_imh) / n_;
      const bool done = options_.mcmc_steps > 0
                            ? moves >= options_.mcmc_steps
                            : moves >= options_.max_mcmc_steps ||
                                  (moves >= options_.min_mcmc_steps && *decorrelation >= target);
      if (done) return moves;
    }
  }

  // Step 5, waste-free: P − 1 moves of the M chains, every state kept in the cloud.
  int waste_free_moves(Rejuvenator& rejuvenator, SmcState& state, int s, double cost, BatchTally& tally,
                       BatchTally& surrogate_tally, StageRecord& record, MoveStats* total,
                       double* decorrelation) {
    const int moves = options_.waste_free - 1;
    for (int k = 0; k < moves; ++k) {
      const MoveStats m = move_once(rejuvenator, chain_cloud_, state, s, k, cost, tally, surrogate_tally, record);
      *total += m;
      *decorrelation += (m.jump_rw + m.jump_imh) / chains_;
      keep_chain_states(state.particles, k + 1);
    }
    state.particles.log_weight.setZero();
    return moves;
  }

  bool advance(SmcState& state, StageRecord& record) {
    const auto start = Clock::now();
    const int s = state.stage + 1;
    ParticleCloud& c = state.particles;
    record.stage = s;
    BatchTally tally, surrogate_tally;
    const long full_before = multifidelity_ ? surrogate_target_->full_calls() : 0;

    // 1. Tempering and reweighting.
    const double beta_before = state.beta;
    if (!reweight(state, record, tally, surrogate_tally)) return false;

    // 2.–4. Proposal geometry from the weighted cloud, then resampling (waste-free: the chain
    // starts).
    const CloudMoments moments = cloud_moments(c.theta, W_);
    int duplicates = 0;  // offspring beyond the first of their ancestor
    if (chains_ > 0) {
      start_chains(state, s);
      record.resampled = true;
    } else if (record.ess < options_.resample_threshold * n_) {
      duplicates = resample_cloud(state, s);
      record.resampled = true;
    }

    // 5. Rejuvenation: while β = 0 on ℓ̃ alone, else with delayed acceptance at β.
    const bool on_surrogate = surrogate_phase(state);
    Rejuvenator& rejuvenator = on_surrogate ? *surrogate_rejuvenator_ : rejuvenator_;
    rejuvenator.begin_stage(chains_ > 0 ? chain_cloud_ : c, moments, options_.imh_inflation);
    const double target = final_moves(state, on_surrogate, duplicates, beta_before)
                              ? options_.final_decorrelation_target
                              : options_.decorrelation_target;
    const double cost = surrogate_ != nullptr && !on_surrogate ? loglik_.surrogate_cost() : 0.0;
    MoveStats total;
    double decorrelation = 0.0;
    const int moves = chains_ > 0 ? waste_free_moves(rejuvenator, state, s, cost, tally, surrogate_tally,
                                                     record, &total, &decorrelation)
                                  : standard_moves(rejuvenator, state, s, target, cost, tally,
                                                   surrogate_tally, record, &total, &decorrelation);
    if (on_surrogate) {  // the moves' calls were of ℓ̃ (and of ℓ where it failed)
      surrogate_tally.evaluations += tally.evaluations;
      tally.evaluations = surrogate_target_->full_calls() - full_before;
    }
    finish_record(total, moves, decorrelation, tally, surrogate_tally, record);
    state.stage = s;
    record.seconds = seconds_since(start);
    return true;
  }

  static void finish_record(const MoveStats& total, int moves, double decorrelation, const BatchTally& tally,
                            const BatchTally& surrogate_tally, StageRecord& record) {
    auto ratio = [](long a, long b) { return b > 0 ? static_cast<double>(a) / b : 0.0; };
    record.mcmc_steps = moves;
    record.decorrelation = decorrelation;
    record.acceptance_rate = static_cast<double>(total.accepted()) / total.proposals();
    record.rw_acceptance = ratio(total.accepted_rw, total.proposals_rw);
    record.imh_acceptance = ratio(total.accepted_imh, total.proposals_imh);
    record.imh_share = static_cast<double>(total.proposals_imh) / total.proposals();
    record.evaluations = tally.evaluations;
    record.failed_evaluations = tally.failed;
    record.outside_support = total.outside_support;
    record.surrogate_evaluations = surrogate_tally.evaluations;
    record.screened = total.screened;
    record.likelihood_seconds = tally.seconds + surrogate_tally.seconds;
  }

  const Prior& prior_;
  const LogLikelihood& loglik_;
  const SmcOptions& options_;
  const SmcCallbacks& callbacks_;
  int n_;
  int d_;
  int p_;  // payload size (LogLikelihood::payload_size)
  const LogLikelihood* surrogate_;  // delayed acceptance's ℓ̃, or null
  int threads_;
  bool multifidelity_;  // SmcOptions::surrogate_tempering with a surrogate
  int chains_;          // waste-free: M = ⌈N/P⌉ chains per stage; 0 = standard stages
  ParticleCloud chain_cloud_;  // waste-free: the M chains' current states
  WorkspacePool workspaces_;   // the run's, for every batch of its threads
  Rejuvenator rejuvenator_;    // moves N particles, or the M chains
  std::unique_ptr<SurrogateTarget> surrogate_target_;       // multifidelity: ℓ̃ as the likelihood
  std::unique_ptr<Rejuvenator> surrogate_rejuvenator_;      // ... and its moves (β = 0)
  Eigen::VectorXd gap_;     // ℓ − ℓ̃ per particle (β stages)
  Eigen::VectorXd W_;       // normalized weights of the current cloud
  Eigen::VectorXd W_next_;  // scratch for the reweighted ones
  ParticleCloud spare_;
  std::vector<int> counts_;
  std::vector<int> ancestors_;
};

// The first per-particle array of the state without N entries (ℓ̃ and payloads may also be
// absent: ℓ̃ is then refilled, payloads zeroed), as "state particles.A has n entries for N
// particles"; empty if none.
std::string per_particle_mismatch(const ParticleCloud& c) {
  const Eigen::Index n = c.size();
  auto wrong = [&](const char* name, Eigen::Index size) {
    return "state particles." + std::string(name) + " has " + std::to_string(size) + " entries for " +
           std::to_string(n) + " particles";
  };
  if (c.log_weight.size() != n) return wrong("log_weight", c.log_weight.size());
  if (c.log_likelihood.size() != n) return wrong("log_likelihood", c.log_likelihood.size());
  if (c.log_prior.size() != n) return wrong("log_prior", c.log_prior.size());
  const Eigen::Index lt = c.surrogate_log_likelihood.size();
  if (lt != 0 && lt != n) return wrong("surrogate_log_likelihood", lt);
  if (c.payload.size() != 0 && c.payload.cols() != n) return wrong("payload (columns)", c.payload.cols());
  return {};
}

// The first option of the run's path (all but threads and max_stages: the result does not depend
// on the threads, and max_stages says where a run stops, not where it goes) on which the state's
// run and this one differ, as "state options.F = a differs from options.F = b"; empty if none.
std::string path_option_mismatch(const SmcOptions& was, const SmcOptions& now) {
  std::ostringstream msg;
  msg.precision(17);
  auto differ = [&](const char* field, const auto& a, const auto& b) {
    if (a != b && msg.tellp() == 0)
      msg << "state options." << field << " = " << a << " differs from options." << field << " = " << b;
  };
  differ("particles", was.particles, now.particles);
  differ("ess_target", was.ess_target, now.ess_target);
  differ("resample_threshold", was.resample_threshold, now.resample_threshold);
  differ("resampling", to_string(was.resampling), to_string(now.resampling));
  differ("kernel", to_string(was.kernel), to_string(now.kernel));
  differ("waste_free", was.waste_free, now.waste_free);
  differ("mcmc_steps", was.mcmc_steps, now.mcmc_steps);
  differ("decorrelation_target", was.decorrelation_target, now.decorrelation_target);
  differ("final_decorrelation_target", was.final_decorrelation_target, now.final_decorrelation_target);
  differ("min_mcmc_steps", was.min_mcmc_steps, now.min_mcmc_steps);
  differ("max_mcmc_steps", was.max_mcmc_steps, now.max_mcmc_steps);
  differ("rw_target_acceptance", was.rw_target_acceptance, now.rw_target_acceptance);
  differ("imh_inflation", was.imh_inflation, now.imh_inflation);
  differ("min_kernel_share", was.min_kernel_share, now.min_kernel_share);
  differ("surrogate_tempering", was.surrogate_tempering, now.surrogate_tempering);
  return msg.str();
}

SmcResult invalid(SmcStatus status, std::string message) {
  SmcResult result;
  result.status = status;
  result.message = std::move(message);
  return result;
}

}  // namespace

std::string_view to_string(SmcStatus status) {
  switch (status) {
    case SmcStatus::kConverged:
      return "converged";
    case SmcStatus::kStopped:
      return "stopped";
    case SmcStatus::kMaxStages:
      return "max_stages";
    case SmcStatus::kAllFailed:
      return "all_failed";
    case SmcStatus::kInvalidOptions:
      return "invalid_options";
    case SmcStatus::kInvalidState:
      return "invalid_state";
  }
  return "unknown";
}

std::string SmcResult::brief_report() const {
  std::ostringstream out;
  out << "SMC " << to_string(status);
  if (!message.empty()) out << " (" << message << ")";
  const ParticleCloud& c = state.particles;
  out << ": " << std::max(state.stage, 0) << " stages, zeta = " << state.zeta << ", beta = " << state.beta
      << ", N = " << c.size() << ", d = " << c.dimension() << ", log Z = " << state.log_evidence
      << ", " << state.evaluations() << " likelihood evaluations (" << state.failed_evaluations()
      << " failed, " << state.outside_support() << " proposals outside the prior skipped), "
      << state.surrogate_evaluations() << " surrogate evaluations, "
      << state.seconds() << " s of which " << state.likelihood_seconds() << " s in the likelihood, "
      << threads << " threads";
  return out.str();
}

std::string SmcResult::stage_line(const StageRecord& r) {
  char line[400];
  std::snprintf(line, sizeof line,
                "stage %3d  zeta %.4e  beta %.4f  ESS %7.1f%s  moves %2d  acc %.3f (rw %.3f, imh %.3f, "
                "imh share %.2f)  D %.2f  evals %ld (failed %ld, outside %ld, surrogate %ld, "
                "screened %ld)  dlogZ %+.4f  logZ %+.4f  %.3f s",
                r.stage, r.zeta, r.beta, r.ess, r.resampled ? " resampled" : "", r.mcmc_steps,
                r.acceptance_rate, r.rw_acceptance, r.imh_acceptance, r.imh_share,
                r.decorrelation, r.evaluations, r.failed_evaluations, r.outside_support,
                r.surrogate_evaluations, r.screened,
                r.log_evidence_increment, r.log_evidence, r.seconds);
  return line;
}

SmcResult run(const Prior& prior, const LogLikelihood& loglik, const SmcOptions& options,
              const SmcCallbacks& callbacks) {
  std::string why;
  if (!options.validate(&why)) return invalid(SmcStatus::kInvalidOptions, why);
  SmcState state;
  state.seed = options.seed;
  Engine engine(prior, loglik, options, callbacks);
  return engine.run(std::move(state));
}

SmcResult resume(const SmcState& state, const Prior& prior, const LogLikelihood& loglik,
                 const SmcOptions& options, const SmcCallbacks& callbacks) {
  std::string why;
  if (!options.validate(&why)) return invalid(SmcStatus::kInvalidOptions, why);
  std::ostringstream msg;
  const ParticleCloud& c = state.particles;
  const std::string sizes = state.stage >= 0 ? per_particle_mismatch(c) : "";
  const std::string changed = state.stage >= 0 ? path_option_mismatch(state.options, options) : "";
  if (state.stream_version != kStreamDerivationVersion) {
    msg << "state stream_version " << state.stream_version << " differs from this build's "
        << kStreamDerivationVersion;
  } else if (state.seed != options.seed) {
    msg << "state seed " << state.seed << " differs from options.seed " << options.seed;
  } else if (state.stage >= 0 && (c.size() != options.particles || c.dimension() != prior.dimension())) {
    msg << "state particles are " << c.dimension() << " x " << c.size()
        << ", expected prior dimension " << prior.dimension() << " x options.particles "
        << options.particles;
  } else if (!sizes.empty()) {
    msg << sizes;
  } else if (state.stage >= 0 && static_cast<int>(state.records.size()) != state.stage + 1) {
    msg << "state has " << state.records.size() << " stage records for stage " << state.stage;
  } else if (!(state.zeta >= 0.0 && state.zeta <= 1.0)) {
    msg << "state zeta = " << state.zeta << " outside [0, 1]";
  } else if (!(state.beta >= 0.0 && state.beta <= 1.0)) {
    msg << "state beta = " << state.beta << " outside [0, 1]";
  } else if (state.beta > 0.0 && state.beta < 1.0 && state.zeta < 1.0) {
    msg << "state beta = " << state.beta << " with zeta = " << state.zeta
        << " < 1 (beta moves only at zeta = 1)";
  } else if (state.beta < 1.0 && !(options.surrogate_tempering && loglik.surrogate() != nullptr)) {
    msg << "state beta = " << state.beta
        << " is a multifidelity run's (options.surrogate_tempering with a surrogate)";
  } else if (!changed.empty()) {
    msg << changed << " (the run's path depends on it)";
  }
  if (!msg.str().empty()) return invalid(SmcStatus::kInvalidState, msg.str());
  Engine engine(prior, loglik, options, callbacks);
  return engine.run(state);
}

}  // namespace kessel::smc
