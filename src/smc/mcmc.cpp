#include "smc/mcmc.hpp"

#include <boost/random/normal_distribution.hpp>
#include <cmath>
#include <limits>

#include "smc/check.hpp"
#include "smc/dimension.hpp"

namespace kessel::smc {

using detail::copy_coordinates;
using detail::with_dimension;

MoveStats& MoveStats::operator+=(const MoveStats& o) {
  proposals_rw += o.proposals_rw;
  proposals_imh += o.proposals_imh;
  accepted_rw += o.accepted_rw;
  accepted_imh += o.accepted_imh;
  evaluations_rw += o.evaluations_rw;
  evaluations_imh += o.evaluations_imh;
  outside_support += o.outside_support;
  surrogate_evaluations_rw += o.surrogate_evaluations_rw;
  surrogate_evaluations_imh += o.surrogate_evaluations_imh;
  screened += o.screened;
  jump_rw += o.jump_rw;
  jump_imh += o.jump_imh;
  proposals_t += o.proposals_t;
  accepted_t += o.accepted_t;
  evaluations_t += o.evaluations_t;
  surrogate_evaluations_t += o.surrogate_evaluations_t;
  jump_t += o.jump_t;
  return *this;
}

double student_t_log_density(double r2, int d, double nu) {
  const double half = 0.5 * (nu + d);
  return std::lgamma(half) - std::lgamma(0.5 * nu) - 0.5 * d * std::log(nu * M_PI) -
         half * std::log1p(r2 / nu);
}

Rejuvenator::Rejuvenator(const Prior& prior, const LogLikelihood& loglik, int particles,
                         int threads, WorkspacePool& workspaces)
    : prior_(prior),
      loglik_(loglik),
      surrogate_(loglik.surrogate()),
      d_(prior.dimension()),
      n_(particles),
      threads_(threads),
      workspaces_(workspaces),
      white_(d_, n_),
      white_norm2_(n_),
      white_proposal_norm2_(n_),
      proposal_(d_, n_),
      white_proposal_(d_, n_),
      proposal_payload_(loglik.payload_size(), n_),
      batch_loglik_(n_),
      batch_surrogate_(n_),
      handoff_(surrogate_ != nullptr ? surrogate_->handoff_size() : 0, n_),
      u_(n_),
      u2_(n_),
      jump_(n_),
      independent_(static_cast<std::size_t>(n_)),
      inside_(static_cast<std::size_t>(n_)),
      accepted_(static_cast<std::size_t>(n_)),
      screened_(static_cast<std::size_t>(n_)),
      eval_index_(static_cast<std::size_t>(n_)) {}

void Rejuvenator::begin_stage(const ParticleCloud& cloud, const CloudMoments& moments,
                              double imh_inflation) {
  KESSEL_SMC_CHECK(cloud.size() == n_ && cloud.dimension() == d_, "cloud size changed");
  mean_ = moments.mean;
  chol_ = moments.chol;
  inflation_ = imh_inflation;
  chol_inv_ = chol_.triangularView<Eigen::Lower>().solve(Eigen::MatrixXd::Identity(d_, d_));
  chol_inv_ /= inflation_;
  const int d = d_;
  // Row-packed lower triangles of hL and (hL)⁻¹ for the per-particle loops.
  chol_packed_.clear();
  std::vector<double> inv_packed;
  for (int r = 0; r < d; ++r) {
    for (int c = 0; c <= r; ++c) {
      chol_packed_.push_back(inflation_ * chol_(r, c));
      inv_packed.push_back(chol_inv_(r, c));
    }
  }
  with_dimension(d, [&](auto dim) { whiten<decltype(dim)::value>(cloud, inv_packed); });
}

template <int D>
void Rejuvenator::whiten(const ParticleCloud& cloud, const std::vector<double>& inv_packed) {
  const int d = D > 0 ? D : d_;
  const double* m = mean_.data();
#pragma omp parallel for schedule(static) num_threads(threads_)
  for (int i = 0; i < n_; ++i) {
    const double* x = cloud.theta.col(i).data();
    double* z = white_.col(i).data();
    const double* li = inv_packed.data();
    double norm2 = 0.0;
    for (int r = 0; r < d; ++r) {
      double s = 0.0;
      for (int c = 0; c <= r; ++c) s += li[c] * (x[c] - m[c]);
      li += r + 1;
      z[r] = s;
      norm2 += s * s;
    }
    white_norm2_[i] = norm2;
  }
}

namespace {

// The kernel of one particle's proposal (Rejuvenator::independent_).
enum Kernel : unsigned char { kRw = 0, kGaussian = 1, kStudent = 2 };

// One uniform u picks Student-t on [0, pτ), Gaussian on [pτ, p), random walk on [p, 1); none is
// drawn when the choice is certain, so τ = 0 gives the Gaussian-only kernel's streams.
Kernel pick_kernel(Rng& rng, double p, double tau) {
  if (p <= 0.0) return kRw;
  if (p >= 1.0 && (tau <= 0.0 || tau >= 1.0)) return tau >= 1.0 ? kStudent : kGaussian;
  const double u = uniform01(rng);
  if (p < 1.0 && u >= p) return kRw;
  return u < p * tau ? kStudent : kGaussian;
}

// What one proposal writes; everything else is read-only for the loop.
struct ProposalSlot {
  double* x;             // θ', d values
  double* w;             // z' (whitened θ'), d values
  const double* w_cur;   // z of the current particle
};

// One particle's proposal; returns whether it lies in the prior support. flatten inlines
// Boost's ziggurat and the engine into the loop so that the engine state stays in registers
// (measured: half the instructions per normal draw).
//
// The independent proposal is N(m, h²S) truncated to the prior support, drawn by retrying up to
// kIndependentTries times: q(θ') ∝ N(θ'; m, h²S) 1_support(θ'), whose normalization cancels in
// the MH ratio. The chance that all tries fail does not depend on the current particle, so the
// kernel stays a π-invariant mixture of "independent MH" and "stay". The Student-t proposal is
// truncated the same way.
constexpr int kIndependentTries = 8;

template <int D>
[[gnu::flatten]] inline bool propose_one(Rng& rng, int run_time_d, const ProposalSlot& slot,
                                         Kernel kernel, const Prior& prior, double h,
                                         double rw_scale, const double* m, const double* hl,
                                         double& jump2, double& norm2) {
  const int d = D > 0 ? D : run_time_d;
  boost::random::normal_distribution<double> normal;
  double* w = slot.w;
  const int tries = kernel != kRw ? kIndependentTries : 1;
  for (int t = 0; t < tries; ++t) {
    jump2 = 0.0;  // ‖L⁻¹(θ' − θ)‖²
    norm2 = 0.0;  // ‖z'‖²
    if (kernel != kRw) {
      for (int a = 0; a < d; ++a) w[a] = normal(rng);
      if (kernel == kStudent) {  // z' = z / √(χ²_ν/ν)
        double chi2 = 0.0;
        for (int k = 0; k < kStudentNu; ++k) {
          const double g = normal(rng);
          chi2 += g * g;
        }
        const double scale = std::sqrt(kStudentNu / chi2);
        for (int a = 0; a < d; ++a) w[a] *= scale;
      }
      for (int a = 0; a < d; ++a) {
        const double step = w[a] - slot.w_cur[a];
        jump2 += step * step;
        norm2 += w[a] * w[a];
      }
      jump2 *= h * h;
    } else {
      const double rw_white = rw_scale / h;  // a random-walk step λ L z is (λ/h) z when whitened
      for (int a = 0; a < d; ++a) {
        const double z = normal(rng);
        w[a] = slot.w_cur[a] + rw_white * z;
        jump2 += z * z;
        norm2 += w[a] * w[a];
      }
      jump2 *= rw_scale * rw_scale;
    }
    // θ' = m + (hL) z': the whitened coordinates determine the proposal for both kernels.
    const double* row = hl;
    for (int r = 0; r < d; ++r) {
      double s = m[r];
      for (int c = 0; c <= r; ++c) s += row[c] * w[c];
      row += r + 1;
      slot.x[r] = s;
    }
    if (prior.in_support(slot.x)) return true;
  }
  return false;
}

}  // namespace

template <int D>
void Rejuvenator::propose(double imh_share, double t_share, double rw_scale, std::uint64_t prefix) {
  const int d = D > 0 ? D : d_;
  const double h = inflation_;
  const double* m = mean_.data();
  const double* hl = chol_packed_.data();
#pragma omp parallel for schedule(static) num_threads(threads_)
  for (int i = 0; i < n_; ++i) {
    Rng rng(stream_key(prefix, static_cast<std::uint64_t>(i)));
    const ProposalSlot slot{proposal_.col(i).data(), white_proposal_.col(i).data(),
                            white_.col(i).data()};
    const Kernel kernel = pick_kernel(rng, imh_share, t_share);
    double jump2, norm2;
    const bool inside =
        propose_one<D>(rng, d, slot, kernel, prior_, h, rw_scale, m, hl, jump2, norm2);
    white_proposal_norm2_[i] = norm2;
    u_[i] = uniform01(rng);
    if (surrogate_ != nullptr) u2_[i] = uniform01(rng);
    jump_[i] = jump2 / (2.0 * d);
    independent_[i] = kernel;
    inside_[i] = inside ? 1 : 0;
    accepted_[i] = 0;
    screened_[i] = 0;
  }
}

MoveStats Rejuvenator::move(ParticleCloud& cloud, double zeta, double imh_share, double rw_scale,
                            std::uint64_t seed, int stage, int move, BatchTally& tally,
                            BatchTally& surrogate_tally, double beta, double t_share) {
  return with_dimension(d_, [&](auto dim) {
    return move_impl<decltype(dim)::value>(cloud, zeta, imh_share, t_share, rw_scale, seed, stage,
                                           move, tally, surrogate_tally, beta);
  });
}

double Rejuvenator::log_prior_proposal_ratio(const ParticleCloud& cloud, int k, int i,
                                             double* lp) const {
  *lp = prior_.log_density(proposal_.col(k).data());
  double log_ratio = *lp - cloud.log_prior[i];
  if (independent_[i] == kGaussian) {
    log_ratio += 0.5 * (white_proposal_norm2_[k] - white_norm2_[i]);
  } else if (independent_[i] == kStudent) {  // −((ν+d)/2) log(1 + ‖z‖²/ν), at θ_i minus at θ'
    const double half = 0.5 * (kStudentNu + d_);
    log_ratio += half * (std::log1p(white_proposal_norm2_[k] / kStudentNu) -
                         std::log1p(white_norm2_[i] / kStudentNu));
  }
  return log_ratio;
}

namespace {
// Accept iff u < exp(log r); NaN rejects.
bool accepts(double log_ratio, double u) { return log_ratio >= 0.0 || u < std::exp(log_ratio); }
constexpr double kMinusInf = -std::numeric_limits<double>::infinity();
}  // namespace

template <int D>
int Rejuvenator::screen(const ParticleCloud& cloud, double zeta, int n_eval,
                        const BatchContext& ctx, BatchTally& tally) {
  BatchContext plain = ctx;
  plain.payloads = {};
  if (handoff_.rows() > 0) {  // zeros where ℓ̃ writes none, not the previous move's handoff
    handoff_.leftCols(n_eval).setZero();
    plain.payloads.out = &handoff_;
  }
  evaluate_counted(*surrogate_, proposal_.leftCols(n_eval), batch_surrogate_.head(n_eval), plain,
                   tally);
#pragma omp parallel for schedule(static) num_threads(threads_)
  for (int k = 0; k < n_eval; ++k) {
    const int i = eval_index_[k];
    const double lt = batch_surrogate_[k];
    // ℓ̃' failed (then ℓ̃' := ℓ', tested in stage 2) or θ_i has zero density: straight on.
    if (!(lt > kMinusInf) || !(cloud.log_likelihood[i] > kMinusInf)) continue;
    double lp;
    const double log_ratio = zeta * (lt - cloud.surrogate_log_likelihood[i]) +
                             log_prior_proposal_ratio(cloud, k, i, &lp);
    screened_[i] = accepts(log_ratio, u_[i]) ? 0 : 1;
  }
  int n_full = 0;  // columns only move left
  for (int k = 0; k < n_eval; ++k) {
    const int i = eval_index_[k];
    if (screened_[i]) continue;
    if (n_full != k) {
      copy_coordinates<D>(proposal_.col(k).data(), proposal_.col(n_full).data(), d_);
      copy_coordinates<D>(white_proposal_.col(k).data(), white_proposal_.col(n_full).data(), d_);
      white_proposal_norm2_[n_full] = white_proposal_norm2_[k];
      batch_surrogate_[n_full] = batch_surrogate_[k];
      if (handoff_.rows() > 0) handoff_.col(n_full) = handoff_.col(k);
    }
    eval_index_[n_full++] = i;
  }
  return n_full;
}

template <int D>
MoveStats Rejuvenator::move_impl(ParticleCloud& cloud, double zeta, double imh_share,
                                 double t_share, double rw_scale, std::uint64_t seed, int stage,
                                 int move,
                                 BatchTally& tally, BatchTally& surrogate_tally, double beta) {
  KESSEL_SMC_CHECK(surrogate_ == nullptr || cloud.surrogate_log_likelihood.size() == n_,
                   "delayed acceptance needs the cloud's surrogate_log_likelihood (N values)");
  // 1. Proposals, one independent stream per particle.
  const std::uint64_t prefix = stream_prefix(seed, StreamPurpose::kMove,
                                             static_cast<std::uint64_t>(stage),
                                             static_cast<std::uint64_t>(move));
  propose<D>(imh_share, t_share, rw_scale, prefix);

  // 2. Compact the in-support proposals in place (columns only move left) and evaluate them in
  //    one batch.
  int n_eval = 0;
  for (int i = 0; i < n_; ++i) {
    if (!inside_[i]) continue;
    if (n_eval != i) {
      copy_coordinates<D>(proposal_.col(i).data(), proposal_.col(n_eval).data(), d_);
      copy_coordinates<D>(white_proposal_.col(i).data(), white_proposal_.col(n_eval).data(), d_);
      white_proposal_norm2_[n_eval] = white_proposal_norm2_[i];
    }
    eval_index_[n_eval++] = i;
  }
  BatchContext ctx{stage, move, threads_, {}, &workspaces_};
  if (surrogate_ != nullptr) n_eval = screen<D>(cloud, zeta, n_eval, ctx, surrogate_tally);
  if (proposal_payload_.rows() > 0) ctx.payloads.out = &proposal_payload_;
  if (surrogate_ != nullptr && handoff_.rows() > 0) ctx.payloads.handoff = &handoff_;
  evaluate_counted(loglik_, proposal_.leftCols(n_eval), batch_loglik_.head(n_eval), ctx, tally);

  // 3. Accept or reject: log r = ζ(ℓ' − ℓ) + log p(θ') − log p(θ) [+ log q(θ) − log q(θ')];
  //    with delayed acceptance stage 2, log r₂ = ζβ[(ℓ' − ℓ̃') − (ℓ − ℓ̃)] (header).
#pragma omp parallel for schedule(static) num_threads(threads_)
  for (int k = 0; k < n_eval; ++k) {
    const int i = eval_index_[k];
    const double ll = batch_loglik_[k];
    if (!(ll > kMinusInf)) continue;
    const double* x = proposal_.col(k).data();
    double lp;
    const double log_q = log_prior_proposal_ratio(cloud, k, i, &lp);
    double lt = 0.0;  // ℓ̃'
    if (surrogate_ == nullptr) {
      if (!accepts(zeta * (ll - cloud.log_likelihood[i]) + log_q, u_[i])) continue;
    } else {
      lt = batch_surrogate_[k] > kMinusInf ? batch_surrogate_[k] : ll;
      const double cur = cloud.log_likelihood[i], cur_t = cloud.surrogate_log_likelihood[i];
      if (cur > kMinusInf) {
        if (!(batch_surrogate_[k] > kMinusInf) &&  // stage 1, deferred (ℓ̃' := ℓ')
            !accepts(zeta * (lt - cur_t) + log_q, u_[i]))
          continue;
        if (!accepts(zeta * beta * ((ll - lt) - (cur - cur_t)), u2_[i])) continue;
      }
      cloud.surrogate_log_likelihood[i] = lt;
    }
    copy_coordinates<D>(x, cloud.theta.col(i).data(), d_);
    copy_coordinates<D>(white_proposal_.col(k).data(), white_.col(i).data(), d_);
    white_norm2_[i] = white_proposal_norm2_[k];
    cloud.log_likelihood[i] = ll;
    cloud.log_prior[i] = lp;
    if (proposal_payload_.rows() > 0) cloud.payload.col(i) = proposal_payload_.col(k);
    accepted_[i] = 1;
  }

  // 4. Statistics, summed in particle order.
  MoveStats stats;
  for (int i = 0; i < n_; ++i) {
    const double jump = accepted_[i] ? jump_[i] : 0.0;
    const long surrogate_calls = surrogate_ != nullptr ? inside_[i] : 0;
    const long calls = inside_[i] - screened_[i];
    if (independent_[i]) {
      ++stats.proposals_imh;
      stats.evaluations_imh += calls;
      stats.surrogate_evaluations_imh += surrogate_calls;
      stats.accepted_imh += accepted_[i];
      stats.jump_imh += jump;
      if (independent_[i] == kStudent) {
        ++stats.proposals_t;
        stats.evaluations_t += calls;
        stats.surrogate_evaluations_t += surrogate_calls;
        stats.accepted_t += accepted_[i];
        stats.jump_t += jump;
      }
    } else {
      ++stats.proposals_rw;
      stats.evaluations_rw += calls;
      stats.surrogate_evaluations_rw += surrogate_calls;
      stats.accepted_rw += accepted_[i];
      stats.jump_rw += jump;
    }
    stats.outside_support += 1 - inside_[i];
    stats.screened += screened_[i];
  }
  return stats;
}

}  // namespace kessel::smc
