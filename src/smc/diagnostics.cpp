#include "smc/diagnostics.hpp"

#include <algorithm>
#include <boost/math/distributions/normal.hpp>
#include <boost/math/distributions/students_t.hpp>
#include <boost/math/special_functions/erf.hpp>
#include <cmath>
#include <limits>
#include <numeric>

namespace kessel::smc {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

bool usable(const Eigen::Ref<const Eigen::MatrixXd>& x) {
  return x.rows() >= 4 && x.cols() >= 1 && x.allFinite();
}

// n × M → (n/2) × 2M: the first and second half of every chain (an odd n drops the middle draw).
Eigen::MatrixXd split_chains(const Eigen::Ref<const Eigen::MatrixXd>& x) {
  const Eigen::Index h = x.rows() / 2, M = x.cols();
  Eigen::MatrixXd out(h, 2 * M);
  for (Eigen::Index m = 0; m < M; ++m) {
    out.col(2 * m) = x.col(m).head(h);
    out.col(2 * m + 1) = x.col(m).tail(h);
  }
  return out;
}

// Average ranks (1…S) of all entries, ties sharing the mean of their ranks.
Eigen::MatrixXd ranks(const Eigen::Ref<const Eigen::MatrixXd>& x) {
  const Eigen::Index S = x.size();
  std::vector<Eigen::Index> order(static_cast<std::size_t>(S));
  std::iota(order.begin(), order.end(), Eigen::Index{0});
  const Eigen::MatrixXd values = x;  // contiguous whatever x's strides
  const double* v = values.data();
  Eigen::MatrixXd out(x.rows(), x.cols());
  std::stable_sort(order.begin(), order.end(), [&](Eigen::Index a, Eigen::Index b) { return v[a] < v[b]; });
  for (Eigen::Index i = 0; i < S;) {
    Eigen::Index j = i;
    while (j + 1 < S && v[order[static_cast<std::size_t>(j + 1)]] == v[order[static_cast<std::size_t>(i)]]) ++j;
    const double r = 0.5 * static_cast<double>(i + j) + 1.0;
    for (Eigen::Index k = i; k <= j; ++k) out.data()[order[static_cast<std::size_t>(k)]] = r;
    i = j + 1;
  }
  return out;
}

// z = Φ⁻¹((r − 3/8)/(S + 1/4)) of the pooled ranks r (Blom's offset).
Eigen::MatrixXd rank_normalize(const Eigen::Ref<const Eigen::MatrixXd>& x) {
  Eigen::MatrixXd z = ranks(x);
  const double S = static_cast<double>(x.size());
  for (Eigen::Index i = 0; i < z.size(); ++i) {
    const double p = (z.data()[i] - 0.375) / (S + 0.25);
    z.data()[i] = -std::sqrt(2.0) * boost::math::erfc_inv(2.0 * p);
  }
  return z;
}

// Classic potential scale reduction of M chains (columns) of n draws: √(var⁺ / W).
double basic_rhat(const Eigen::Ref<const Eigen::MatrixXd>& x) {
  const double n = static_cast<double>(x.rows());
  const Eigen::RowVectorXd means = x.colwise().mean();
  double W = 0.0;
  for (Eigen::Index m = 0; m < x.cols(); ++m) W += (x.col(m).array() - means(m)).square().sum() / (n - 1.0);
  W /= static_cast<double>(x.cols());
  const double B_over_n = x.cols() > 1 ? (means.array() - means.mean()).square().sum() / static_cast<double>(x.cols() - 1) : 0.0;
  if (!(W > 0.0)) return kNaN;
  return std::sqrt(((n - 1.0) / n * W + B_over_n) / W);
}

// Per-chain autocovariances at lag t (divided by n), computed on demand.
class Autocovariance {
 public:
  explicit Autocovariance(const Eigen::Ref<const Eigen::MatrixXd>& x)
      : centered_(x.rowwise() - x.colwise().mean()) {}
  // mean over chains of acov_m(t)
  double mean_at(Eigen::Index t) const {
    const Eigen::Index n = centered_.rows();
    double s = 0.0;
    for (Eigen::Index m = 0; m < centered_.cols(); ++m)
      s += centered_.col(m).head(n - t).dot(centered_.col(m).tail(n - t)) / static_cast<double>(n);
    return s / static_cast<double>(centered_.cols());
  }

 private:
  Eigen::MatrixXd centered_;
};

}  // namespace

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return kNaN;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const auto hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (pos - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

double quantile(const Eigen::Ref<const Eigen::MatrixXd>& x, double q) {
  const Eigen::MatrixXd copy = x;  // contiguous whatever x's strides
  return quantile(std::vector<double>(copy.data(), copy.data() + copy.size()), q);
}

double effective_size(const Eigen::Ref<const Eigen::MatrixXd>& x) {
  if (!usable(x)) return kNaN;
  const Eigen::Index n = x.rows(), M = x.cols();
  const double nd = static_cast<double>(n), S = nd * static_cast<double>(M);
  const Autocovariance acov(x);
  const double mean_var = acov.mean_at(0) * nd / (nd - 1.0);  // W
  double var_plus = mean_var * (nd - 1.0) / nd;
  if (M > 1) {
    const Eigen::RowVectorXd means = x.colwise().mean();
    var_plus += (means.array() - means.mean()).square().sum() / static_cast<double>(M - 1);
  }
  if (!(var_plus > 0.0)) return kNaN;
  const auto rho = [&](Eigen::Index t) { return 1.0 - (mean_var - acov.mean_at(t)) / var_plus; };
  // Geyer's initial positive sequence of pair sums P_k = ρ_2k + ρ_2k+1, made monotone.
  std::vector<double> pairs{1.0 + rho(1)};
  for (Eigen::Index t = 2; t + 1 < n - 3; t += 2) {
    const double p = rho(t) + rho(t + 1);
    if (!(p > 0.0)) break;
    pairs.push_back(std::min(p, pairs.back()));
  }
  const double tau = std::max(-1.0 + 2.0 * std::accumulate(pairs.begin(), pairs.end(), 0.0),
                              1.0 / std::log10(S));
  return S / tau;
}

double split_rhat(const Eigen::Ref<const Eigen::MatrixXd>& x) {
  if (!usable(x)) return kNaN;
  const Eigen::MatrixXd s = split_chains(x);
  const double bulk = basic_rhat(rank_normalize(s));
  const double median = quantile(x, 0.5);
  const double folded = basic_rhat(rank_normalize((s.array() - median).abs().matrix()));
  if (std::isnan(bulk) || std::isnan(folded)) return kNaN;
  return std::max(bulk, folded);
}

double ess_bulk(const Eigen::Ref<const Eigen::MatrixXd>& x) {
  if (!usable(x)) return kNaN;
  return effective_size(rank_normalize(split_chains(x)));
}

double ess_tail(const Eigen::Ref<const Eigen::MatrixXd>& x) {
  if (!usable(x)) return kNaN;
  const Eigen::MatrixXd s = split_chains(x);
  const double q05 = quantile(x, 0.05), q95 = quantile(x, 0.95);
  const double low = effective_size((s.array() <= q05).cast<double>().matrix());
  const double high = effective_size((s.array() <= q95).cast<double>().matrix());
  if (std::isnan(low) || std::isnan(high)) return kNaN;
  return std::min(low, high);
}

double ess_mean(const Eigen::Ref<const Eigen::MatrixXd>& x) {
  if (!usable(x)) return kNaN;
  return effective_size(split_chains(x));
}

double mcse_mean(const Eigen::Ref<const Eigen::MatrixXd>& x) {
  if (!usable(x)) return kNaN;
  const double mean = x.mean();
  const double sd = std::sqrt((x.array() - mean).square().sum() / static_cast<double>(x.size() - 1));
  return sd / std::sqrt(ess_mean(x));
}

namespace {

// Σ_{eve_i = e} v_i per eve e ∈ [0, N) over the entries with W_i > 0 (in particle order, so
// reproducible); the eves without such an entry are left out.
std::vector<double> per_eve(const std::vector<int>& eve, const Eigen::Ref<const Eigen::VectorXd>& W,
                            const Eigen::VectorXd& v) {
  const auto N = static_cast<std::size_t>(W.size());
  std::vector<double> sums(N, 0.0);
  std::vector<char> seen(N, 0);
  for (std::size_t i = 0; i < N; ++i) {
    const auto e = static_cast<std::size_t>(eve[i]);
    if (!(W[static_cast<Eigen::Index>(i)] > 0.0) || e >= N) continue;
    sums[e] += v[static_cast<Eigen::Index>(i)];
    seen[e] = 1;
  }
  std::vector<double> out;
  for (std::size_t e = 0; e < N; ++e)
    if (seen[e]) out.push_back(sums[e]);
  return out;
}

}  // namespace

int genealogy_eves(const std::vector<int>& eve, const Eigen::Ref<const Eigen::VectorXd>& W) {
  if (eve.size() != static_cast<std::size_t>(W.size())) return 0;
  return static_cast<int>(per_eve(eve, W, W).size());
}

double genealogy_log_evidence_variance(const std::vector<int>& eve,
                                       const Eigen::Ref<const Eigen::VectorXd>& W, int resamplings) {
  const double N = static_cast<double>(W.size());
  if (W.size() < 2 || eve.size() != static_cast<std::size_t>(W.size())) return kNaN;
  double sum_sq = 0.0;  // Σ_e S_e²
  for (double mass : per_eve(eve, W, W)) sum_sq += mass * mass;
  const double factor = std::exp(static_cast<double>(resamplings + 1) * std::log(N / (N - 1.0)));
  const double V = 1.0 - factor * (1.0 - sum_sq);  // relative variance of Ẑ, eq. of Lee & Whiteley
  return std::log1p(std::max(V, 0.0));
}

double genealogy_mean_variance(const std::vector<int>& eve, const Eigen::Ref<const Eigen::VectorXd>& W,
                               const Eigen::Ref<const Eigen::VectorXd>& phi) {
  if (W.size() < 2 || eve.size() != static_cast<std::size_t>(W.size()) || phi.size() != W.size()) return kNaN;
  const double mean = W.dot(phi);
  const Eigen::VectorXd weighted = W.array() * (phi.array() - mean);
  double v = 0.0;
  for (double s : per_eve(eve, W, weighted)) v += s * s;
  return v;
}

double chain_mean_variance(const Eigen::Ref<const Eigen::VectorXd>& W,
                           const Eigen::Ref<const Eigen::VectorXd>& phi, int chain_length) {
  if (chain_length < 1) return kNaN;
  std::vector<int> chain(static_cast<std::size_t>(W.size()));
  for (std::size_t i = 0; i < chain.size(); ++i) chain[i] = static_cast<int>(i) / chain_length;
  return genealogy_mean_variance(chain, W, phi);
}

namespace {

// Run k's distance from the mean of the other runs in `in` (indices into log_z), in standard errors.
EvidenceOutlier distance_from_others(const Eigen::Ref<const Eigen::VectorXd>& log_z,
                                     const Eigen::Ref<const Eigen::VectorXd>& sd, bool use_sd,
                                     const std::vector<int>& in, int k) {
  const double k1 = static_cast<double>(in.size() - 1);
  double others = 0.0, var = 0.0, sq = 0.0;
  for (int j : in)
    if (j != k) others += log_z(j) / k1, var += sd(j) * sd(j);
  for (int j : in)
    if (j != k) sq += (log_z(j) - others) * (log_z(j) - others);
  const double se = use_sd ? std::sqrt(sd(k) * sd(k) + var / (k1 * k1))
                           : std::sqrt(sq / (k1 - 1.0) * (1.0 + 1.0 / k1));
  return {k, std::fabs(log_z(k) - others) / se, others};
}

}  // namespace

// Grubbs-style: the farthest run is flagged and left out, until the farthest is within the limit.
std::vector<EvidenceOutlier> log_evidence_outliers(const Eigen::Ref<const Eigen::VectorXd>& log_z,
                                                   const Eigen::Ref<const Eigen::VectorXd>& sd, bool use_sd) {
  std::vector<int> in(static_cast<std::size_t>(log_z.size()));
  std::iota(in.begin(), in.end(), 0);
  std::vector<EvidenceOutlier> out;
  while (in.size() >= (use_sd ? 2u : 3u) && sd.size() == log_z.size()) {
    const double dof = static_cast<double>(in.size()) - 2.0;
    const double limit = use_sd ? 3.0
                                : boost::math::quantile(boost::math::students_t(dof),
                                                        boost::math::cdf(boost::math::normal(), 3.0));
    EvidenceOutlier worst{-1, 0.0, 0.0};
    for (int k : in) {
      const EvidenceOutlier o = distance_from_others(log_z, sd, use_sd, in, k);
      if (std::isfinite(o.distance) && o.distance > worst.distance) worst = o;
    }
    if (worst.run < 0 || !(worst.distance > limit)) break;
    out.push_back(worst);
    in.erase(std::find(in.begin(), in.end(), worst.run));
  }
  return out;
}

}  // namespace kessel::smc
