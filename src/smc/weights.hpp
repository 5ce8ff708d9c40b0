#pragma once
// Importance weights in log space: log-sum-exp, normalization, effective sample size.
//
// Weights are stored as log-weights (any additive constant); −∞ is a zero weight. All sums run
// on one thread in a fixed order, so the results depend only on the input values.

#include <Eigen/Core>

namespace kessel::smc {

// log Σ_i exp(x_i), computed as m + log Σ exp(x_i − m) with m = max x_i. −∞ if every x_i = −∞ or
// x is empty. NaN entries count as −∞.
double log_sum_exp(const Eigen::Ref<const Eigen::VectorXd>& x);

// W_i = exp(log_w_i) / Σ_j exp(log_w_j). Returns log Σ_j exp(log_w_j); if that is −∞ (every
// weight zero) W is left all zero and −∞ is returned. Equal log-weights (the state after
// resampling) are normalized without any exp.
double normalize_log_weights(const Eigen::Ref<const Eigen::VectorXd>& log_w,
                             Eigen::Ref<Eigen::VectorXd> W);

// ESS = 1 / Σ W_i² for normalized weights (paper appendix C), in [1, N]; 0 for all-zero weights.
double effective_sample_size(const Eigen::Ref<const Eigen::VectorXd>& W);

// ESS of unnormalized log-weights: (Σ w)² / Σ w².
double effective_sample_size_log(const Eigen::Ref<const Eigen::VectorXd>& log_w);

}  // namespace kessel::smc
