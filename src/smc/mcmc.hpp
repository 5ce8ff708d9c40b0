#pragma once
// MCMC rejuvenation of a particle cloud under π_ζ(θ) ∝ p(θ) L(θ)^ζ (paper appendix C,
// "Rejuvenate"): one move proposes for every particle, evaluates every in-support proposal in ONE
// batch call, and accepts or rejects each with the Metropolis–Hastings ratio
//     r = ζ (ℓ' − ℓ) + log p(θ') − log p(θ) [+ log q(θ) − log q(θ') for independent MH],
// q the Gaussian or Student-t density of the independent proposal that was drawn.
// A proposal outside the prior support is rejected without a likelihood call; a failed
// evaluation (ℓ' = −∞) is rejected. The kernels and their adaptation are described in
// options.hpp (KernelType).
//
// Delayed acceptance (Christen & Fox 2005, J. Comput. Graph. Stat. 14:795), when the likelihood
// has a surrogate ℓ̃ (LogLikelihood::surrogate): stage 1 evaluates ℓ̃ for every in-support
// proposal in one batch and lets a proposal go on with probability min(1, r̃),
//     r̃ = ζ (ℓ̃' − ℓ̃) + log p(θ') − log p(θ) [+ log q(θ) − log q(θ')];
// stage 2 evaluates ℓ for those (one batch) and accepts with probability min(1, r₂),
//     r₂ = ζβ [(ℓ' − ℓ̃') − (ℓ − ℓ̃)],
// which for the fidelity exponent β < 1 (sampler.hpp, multifidelity tempering) makes the kernel
// invariant for p·L̃^(ζ(1−β))·L^(ζβ); β = 1 is the plain target.
// The composite kernel satisfies detailed balance with respect to π_ζ itself (π_β at β < 1), so the
// posterior does not depend on ℓ̃'s accuracy; proposals stage 1 rejects cost one ℓ̃ call only.
// Where ℓ̃ fails (not finite) the surrogate is defined as ℓ: such a proposal goes to stage 2,
// and its stage-1 test is made there with ℓ̃' = ℓ'. A particle whose ℓ is −∞ (zero density)
// accepts any proposal with finite ℓ', as without a surrogate.
//
// Randomness: particle i in stage s, move m draws, in this order, the kernel choice (one uniform
// u: Student-t if u < p·τ, Gaussian independent if u < p, else random walk, with p = imh_share,
// τ = t_share; not drawn when the choice is certain), d standard normals per try (one try for
// the random walk, up to 8 for the independent proposals, which are truncated to the prior
// support) followed by ν more for a Student-t try, the acceptance uniform and, with delayed
// acceptance only, the stage-2 uniform from the stream (seed, kMove, s, m, i). With τ = 0 the
// draws are those of the kernel without the Student-t family.
// Proposals and acceptances run in an OpenMP parallel for over particles; every per-particle
// result lands in its own slot, and the move statistics are summed afterwards on one thread in
// particle order, so the outcome does not depend on the thread count.
//
// Ownership: a Rejuvenator holds the scratch buffers of one run (sized once, no allocation per
// move) and references to the prior, the likelihood and the run's workspaces, which must outlive
// it.

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "smc/cloud.hpp"
#include "smc/likelihood.hpp"
#include "smc/prior.hpp"

namespace kessel::smc {

// Kernel parameters carried from move to move and stage to stage (part of the checkpoint).
struct KernelAdaptation {
  double rw_scale = 0.0;   // λ; 0 = not yet set (the first move uses 2.38/√d)
  double imh_share = 0.8;  // mixture: probability of an independent-MH proposal (start value)
  double t_share = 0.5;    // probability that an independent proposal is the Student-t one
};

// The independent proposals' families, both centred at m with scale matrix h²S = (hL)(hL)ᵀ:
// Gaussian N(m, h²S), and multivariate Student-t t_ν(m, h²S), ν = kStudentNu, drawn as
// θ' = m + hL z / √(χ²_ν/ν) (z ~ N(0, I_d), χ²_ν a sum of ν squared standard normals).
constexpr int kStudentNu = 5;
// log t_ν(w; 0, I_d) at ‖w‖² = r2: log Γ((ν+d)/2) − log Γ(ν/2) − (d/2) log(νπ)
// − ((ν+d)/2) log(1 + r2/ν). The MH ratio uses only the last term (the rest cancels).
double student_t_log_density(double r2, int d, double nu = kStudentNu);

// Sums over the particles of one move (or, added up, of a stage).
struct MoveStats {
  long proposals_rw = 0, proposals_imh = 0;
  long accepted_rw = 0, accepted_imh = 0;
  long evaluations_rw = 0, evaluations_imh = 0;
  long outside_support = 0;  // proposals rejected for lack of an in-support point (no call)
  // Delayed acceptance: surrogate calls per kernel, and the proposals stage 1 rejected.
  long surrogate_evaluations_rw = 0, surrogate_evaluations_imh = 0;
  long screened = 0;
  double jump_rw = 0.0, jump_imh = 0.0;  // Σ_i J_i, J_i = ‖L⁻¹(θ' − θ)‖² / (2d) if accepted
  // The Student-t proposals' share of the independent ones (included in the *_imh counts).
  long proposals_t = 0, accepted_t = 0, evaluations_t = 0, surrogate_evaluations_t = 0;
  double jump_t = 0.0;

  MoveStats& operator+=(const MoveStats& o);
  long proposals() const { return proposals_rw + proposals_imh; }
  long accepted() const { return accepted_rw + accepted_imh; }
};

class Rejuvenator {
 public:
  // workspaces: the run's, for the batches' threads (≥ threads of them); must outlive it.
  Rejuvenator(const Prior& prior, const LogLikelihood& loglik, int particles, int threads,
              WorkspacePool& workspaces);

  // Fixes the stage's proposal geometry from the weighted moments of the cloud before
  // resampling, and caches log q(θ_i) of the (resampled) cloud.
  void begin_stage(const ParticleCloud& cloud, const CloudMoments& moments, double imh_inflation);

  // One move of every particle. imh_share ∈ [0, 1]: probability of an independent proposal;
  // t_share ∈ [0, 1]: probability that an independent proposal is Student-t, not Gaussian.
  // With a surrogate (delayed acceptance), cloud.surrogate_log_likelihood must hold ℓ̃ of every
  // particle (the engine fills it).
  // Likelihood calls are tallied in tally, surrogate calls in surrogate_tally.
  // beta: the fidelity exponent of stage 2 (delayed acceptance only).
  MoveStats move(ParticleCloud& cloud, double zeta, double imh_share, double rw_scale,
                 std::uint64_t seed, int stage, int move, BatchTally& tally,
                 BatchTally& surrogate_tally, double beta = 1.0, double t_share = 0.0);

 private:
  // The per-particle loops, specialized for a compile-time dimension D (0 = d_ at run time).
  template <int D>
  void whiten(const ParticleCloud& cloud, const std::vector<double>& inv_packed);
  template <int D>
  void propose(double imh_share, double t_share, double rw_scale, std::uint64_t prefix);
  template <int D>
  MoveStats move_impl(ParticleCloud& cloud, double zeta, double imh_share, double t_share,
                      double rw_scale, std::uint64_t seed, int stage, int move, BatchTally& tally,
                      BatchTally& surrogate_tally, double beta);
  // Delayed acceptance, stage 1, on the first n_eval columns; compacts those that go on to the
  // left and returns their count.
  template <int D>
  int screen(const ParticleCloud& cloud, double zeta, int n_eval, const BatchContext& ctx,
             BatchTally& tally);
  // log p(θ') − log p(θ_i) [+ log q(θ_i) − log q(θ')] for batch column k of particle i.
  double log_prior_proposal_ratio(const ParticleCloud& cloud, int k, int i, double* lp) const;

  const Prior& prior_;
  const LogLikelihood& loglik_;
  const LogLikelihood* surrogate_;  // delayed acceptance's ℓ̃, or null
  int d_;
  int n_;
  int threads_;
  WorkspacePool& workspaces_;
  double inflation_ = 1.0;          // h
  Eigen::VectorXd mean_;            // m
  Eigen::MatrixXd chol_;            // L, L Lᵀ = S
  Eigen::MatrixXd chol_inv_;        // (hL)⁻¹
  std::vector<double> chol_packed_; // hL, lower triangle packed by rows
  // Whitened coordinates of the current particles, z_i = L⁻¹(θ_i − m)/h (d × N): they give
  // log q(θ_i) = −½‖z_i‖² and every jump distance in O(d).
  Eigen::MatrixXd white_;
  Eigen::VectorXd white_norm2_;           // N, ‖z_i‖²
  Eigen::VectorXd white_proposal_norm2_;  // N, ‖z_i'‖² (same compaction as the proposals)
  Eigen::MatrixXd proposal_;        // d × N; after step 2 its first n_eval columns are the batch
  Eigen::MatrixXd white_proposal_;  // d × N, whitened proposals (same compaction)
  Eigen::MatrixXd proposal_payload_;  // p × N, the batch's payloads (same compaction)
  Eigen::VectorXd batch_loglik_;    // N
  Eigen::VectorXd batch_surrogate_;  // N, ℓ̃' of the batch (delayed acceptance)
  Eigen::MatrixXd handoff_;  // h × N, the surrogate's handoffs to ℓ for the batch (same compaction)
  Eigen::VectorXd u_;               // N, acceptance uniforms (stage 1 with delayed acceptance)
  Eigen::VectorXd u2_;              // N, stage-2 uniforms (delayed acceptance)
  Eigen::VectorXd jump_;            // N, J_i of this move
  std::vector<unsigned char> independent_;  // N, kernel of particle i's proposal (Kernel in .cpp)
  std::vector<unsigned char> inside_;       // N, proposal in the prior support
  std::vector<unsigned char> accepted_;     // N
  std::vector<unsigned char> screened_;     // N, rejected by delayed acceptance's stage 1
  std::vector<int> eval_index_;             // particle of each batch column
};

}  // namespace kessel::smc
