#pragma once
// Resampling: draws offspring counts c_i (Σ c_i = M) with E[c_i] = M·W_i for normalized weights W
// (paper appendix C, "Resample"; Chopin & Papaspiliopoulos 2020, ch. 9).
//
// All four schemes are unbiased. Systematic (the default, as in the paper and `particles`) uses
// one uniform and gives c_i ∈ {⌊M W_i⌋, ⌈M W_i⌉}; stratified uses one uniform per stratum;
// multinomial draws M i.i.d. indices (sorted, via normalized exponential spacings, O(M));
// residual keeps ⌊M W_i⌋ copies and draws the rest multinomially from the residual weights.
//
// Robustness: a particle with W_i = 0 never gets offspring, whatever the rounding of the
// cumulative sums; weights need only be non-negative with a positive sum (they are renormalized
// on the fly), so degenerate weights (one particle holding all mass) are fine.
//
// Ancestor indices come out in ascending order, so the copy into the new cloud walks memory
// forward.

#include <Eigen/Core>
#include <string_view>
#include <vector>

#include "smc/rng.hpp"

namespace kessel::smc {

enum class ResamplingScheme { kSystematic, kStratified, kMultinomial, kResidual };

std::string_view to_string(ResamplingScheme scheme);
// Parses "systematic", "stratified", "multinomial", "residual"; false for anything else.
bool parse_resampling_scheme(std::string_view name, ResamplingScheme* scheme);

// Offspring counts (size W.size(), sum M) for weights W ≥ 0 with Σ W > 0.
void resample_offspring(ResamplingScheme scheme, const Eigen::Ref<const Eigen::VectorXd>& W,
                        int M, Rng& rng, std::vector<int>& counts);

// Systematic offspring for a given uniform u ∈ [0, 1): points (k + u)/M, k = 0..M−1.
void systematic_offspring(const Eigen::Ref<const Eigen::VectorXd>& W, int M, double u,
                          std::vector<int>& counts);

// Expands counts into ascending ancestor indices (size Σ counts).
void offspring_to_ancestors(const std::vector<int>& counts, std::vector<int>& ancestors);

}  // namespace kessel::smc
