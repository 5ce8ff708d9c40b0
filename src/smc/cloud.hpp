#pragma once
// The particle cloud {θ_i, w_i} approximating π_ζ (paper appendix C), stored as structure of
// arrays, and the weighted moments the MCMC kernels are built from.
//
// Layout: theta is d × N, column i is particle i (contiguous, so θ_i can be handed to a
// per-particle callback as a double*); the per-particle scalars are length-N vectors.
// log_weight is unnormalized (−∞ = zero weight); log_likelihood is −∞ for a failed evaluation.

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <vector>

namespace kessel::smc {

struct ParticleCloud {
  Eigen::MatrixXd theta;           // d × N
  Eigen::VectorXd log_weight;      // N
  Eigen::VectorXd log_likelihood;  // N, ℓ(θ_i)
  Eigen::VectorXd log_prior;       // N, log p(θ_i)
  Eigen::MatrixXd payload;         // p × N payloads (likelihood.hpp), p = 0: none
  // N, ℓ̃(θ_i) of the likelihood's surrogate (delayed acceptance, mcmc.hpp); NaN = not yet
  // evaluated. Where ℓ̃ failed it holds ℓ (the surrogate is then defined as ℓ itself).
  Eigen::VectorXd surrogate_log_likelihood;
  // N, the index of each particle's stage-0 ancestor (its eve): resampling copies it, moves keep
  // it; the genealogy's error estimates use it (diagnostics.hpp). Empty: not known (a state
  // resumed from a checkpoint without it).
  std::vector<int> eve;

  int size() const { return static_cast<int>(theta.cols()); }
  int dimension() const { return static_cast<int>(theta.rows()); }
  // Sizes every member for n particles of dimension d and payloads of p values (set to zero;
  // surrogate_log_likelihood to NaN; eve to 0…n−1, every particle its own eve).
  void resize(int d, int n, int p = 0);

  // W_i = w_i / Σ w_j.
  Eigen::VectorXd normalized_weights() const;
  // Σ W_i θ_i and Σ W_i (θ_i − mean)(θ_i − mean)ᵀ.
  Eigen::VectorXd mean() const;
  Eigen::MatrixXd covariance() const;
  // Index of the particle with the highest posterior density p(θ) L(θ) (the paper's MAP
  // estimate among the particles); −1 if every log_likelihood is −∞.
  int map_index() const;
};

// The index of the largest log_prior + log_likelihood (ParticleCloud::map_index() of arrays,
// e.g. several runs' clouds side by side); −1 if none is finite.
int map_index(const Eigen::Ref<const Eigen::VectorXd>& log_likelihood,
              const Eigen::Ref<const Eigen::VectorXd>& log_prior);

// Weighted mean and covariance of the columns of theta with normalized weights W, summed on one
// thread in particle order (reproducible), and the Cholesky factor of the covariance. A covariance
// that is not positive definite (a degenerate or collapsed cloud) gets a diagonal jitter, growing
// until the factorization succeeds, so chol is always usable.
struct CloudMoments {
  Eigen::VectorXd mean;
  Eigen::MatrixXd covariance;
  Eigen::MatrixXd chol;  // lower triangular L, L Lᵀ = covariance (+ jitter)
  double jitter = 0.0;   // added to the diagonal, 0 if none was needed
};

CloudMoments cloud_moments(const Eigen::Ref<const Eigen::MatrixXd>& theta,
                           const Eigen::Ref<const Eigen::VectorXd>& W);

}  // namespace kessel::smc
