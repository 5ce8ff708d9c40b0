#pragma once
// Convergence diagnostics and Monte-Carlo errors of a posterior given as draws of several
// independent SMC runs ("chains"), and the single-run errors from the particle genealogy.
//
// Across chains (Vehtari, Gelman, Simpson, Carpenter & Bürkner 2021, "Rank-normalization,
// folding, and localization: an improved R̂"): every chain is split in half (a chain of odd length
// drops its middle draw), so that one run already gives two; draws are rank-normalized over all
// chains (z = Φ⁻¹((r − 3/8)/(S + 1/4)), average ranks for ties).
//   rhat      max of the split-R̂ of the rank-normalized draws and of the rank-normalized |θ − median|
//   ess_bulk  ESS of the rank-normalized split chains
//   ess_tail  min of the ESS of the indicators θ ≤ q₀.₀₅ and θ ≤ q₀.₉₅
//   ess_mean  ESS of the split chains themselves, and mcse_mean = sd / √ess_mean
// ESS = M·n / τ̂ with τ̂ = −1 + 2 Σ P̂_t from Geyer's initial monotone sequence of the pair sums
// P̂_t = ρ̂_2t + ρ̂_2t+1 of the multi-chain autocorrelations ρ̂_t = 1 − (W − mean_m s²_m ρ̂_t,m)/var⁺,
// capped at M·n·log₁₀(M·n). For SMC output the draw order is the particles' (neighbours share
// ancestors after resampling), so the autocorrelation measures what the genealogy leaves.
//
// Layout: x is n × M, column m = chain m (Eigen column-major: each chain contiguous). Every
// function needs finite values and n ≥ 4 (n ≥ 8 for the ESS of split chains); otherwise it
// returns NaN. Pure functions.
//
// Genealogy (one run): each particle carries the index of its stage-0 ancestor, its eve
// (ParticleCloud::eve). With the final normalized weights W and the eves' masses S_e = Σ_{eve_i = e} W_i
// after R resampling events:
//   relative variance of Ẑ:  V̂ = 1 − (N/(N−1))^(R+1) (1 − Σ_e S_e²)  (Lee & Whiteley 2018, the
//                            estimator they prove unbiased for multinomial resampling), and
//                            var(log Ẑ) ≈ log(1 + max(V̂, 0)) (log-normal Ẑ)
//   variance of Σ W_i φ_i:   Σ_e (Σ_{eve_i = e} W_i (φ_i − φ̄))²  (Chan & Lai 2013)
// Both degenerate as the eves coalesce (one eve left gives V̂ = 1 and a zero variance of means):
// trust them only with many distinct eves (genealogy_eves()). V̂'s correction (N/(N−1))^(R+1) is
// that of multinomial resampling; after systematic or stratified resampling, which make fewer
// copies, the sd of log Ẑ comes out about half the true one (benchmarks/smc_gaussian), while the
// variance of means stays within ±15 %.
//
// Runs that disagree: run k's log Ẑ against the mean of the others, in standard errors — from the
// runs' genealogy sds (use_sd, where they are calibrated), compared with 3; else from the other
// runs' spread, compared with the Student-t quantile (K − 2 degrees of freedom) of a normal's 3-sd
// tail probability, so that either flags a run that agrees by chance 0.27 % of the time (K ≥ 3;
// a set of K agreeing runs, about K × 0.27 %).
// The farthest run is flagged and left out, then the rest tested again (an outlier would
// otherwise shift the others' mean and make them look far too).

#include <Eigen/Core>
#include <vector>

namespace kessel::smc {

double split_rhat(const Eigen::Ref<const Eigen::MatrixXd>& x);
double ess_bulk(const Eigen::Ref<const Eigen::MatrixXd>& x);
double ess_tail(const Eigen::Ref<const Eigen::MatrixXd>& x);
double ess_mean(const Eigen::Ref<const Eigen::MatrixXd>& x);
double mcse_mean(const Eigen::Ref<const Eigen::MatrixXd>& x);

// The q-quantile of all entries, linear between order statistics (type 7); NaN if empty.
double quantile(std::vector<double> v, double q);
double quantile(const Eigen::Ref<const Eigen::MatrixXd>& x, double q);

// ESS of the chains as they are (no split, no normalization): the estimator the ones above share.
double effective_size(const Eigen::Ref<const Eigen::MatrixXd>& x);

// Number of distinct eves among the particles with positive weight.
int genealogy_eves(const std::vector<int>& eve, const Eigen::Ref<const Eigen::VectorXd>& W);
// var(log Ẑ) from the genealogy (above); W normalized, resamplings = R.
double genealogy_log_evidence_variance(const std::vector<int>& eve,
                                       const Eigen::Ref<const Eigen::VectorXd>& W, int resamplings);
// var(Σ W_i φ_i) from the genealogy (above), φ_i = phi[i].
double genealogy_mean_variance(const std::vector<int>& eve, const Eigen::Ref<const Eigen::VectorXd>& W,
                               const Eigen::Ref<const Eigen::VectorXd>& phi);
// Waste-free SMC (options.hpp, waste_free = P): var(Σ W_i φ_i) with the final cloud's chains
// (particles jP … jP + P − 1) as independent blocks, Σ_j (Σ_{i∈j} W_i (φ_i − φ̄))² — the
// genealogy estimate with the chains as eves; it counts the correlation along each chain,
// not what the chains' starts share through earlier stages. NaN if P < 1 or sizes differ.
double chain_mean_variance(const Eigen::Ref<const Eigen::VectorXd>& W,
                           const Eigen::Ref<const Eigen::VectorXd>& phi, int chain_length);

struct EvidenceOutlier {
  int run = 0;
  double distance = 0.0;  // |log Ẑ_k − others| in standard errors
  double others = 0.0;    // the other runs' mean log Ẑ
};
std::vector<EvidenceOutlier> log_evidence_outliers(const Eigen::Ref<const Eigen::VectorXd>& log_z,
                                                   const Eigen::Ref<const Eigen::VectorXd>& sd, bool use_sd);

}  // namespace kessel::smc
