#include "smc/resampling.hpp"

#include <algorithm>
#include <boost/random/exponential_distribution.hpp>
#include <boost/random/uniform_01.hpp>
#include <cmath>

#include "smc/check.hpp"

namespace kessel::smc {

namespace {

// Counts how many of the ascending points point(k) · total, k = 0..M−1, with point(k) ∈ [0, 1],
// fall into each cell [C_{j−1}, C_j) of the cumulative weights C. The first cell with C_j > p is
// taken, so a zero-weight cell (C_j = C_{j−1}) is never chosen; a point that rounding pushes past
// C_n goes to the last particle with positive weight.
template <class Point>
void count_points(const Eigen::Ref<const Eigen::VectorXd>& W, int M, Point point,
                  std::vector<int>& counts) {
  const Eigen::Index n = W.size();
  counts.assign(static_cast<std::size_t>(n), 0);
  double total = 0.0;
  Eigen::Index last_positive = -1;
  for (Eigen::Index j = 0; j < n; ++j) {
    KESSEL_SMC_CHECK(W[j] >= 0.0, "resampling weights must be non-negative");
    total += W[j];
    if (W[j] > 0.0) last_positive = j;
  }
  KESSEL_SMC_CHECK(last_positive >= 0 && std::isfinite(total),
                   "resampling needs a finite, positive weight sum");
  Eigen::Index j = 0;
  double cumulative = W[0];
  for (int k = 0; k < M; ++k) {
    const double p = point(k) * total;
    while (cumulative <= p && j + 1 < n) cumulative += W[++j];
    counts[static_cast<std::size_t>(cumulative > p ? j : last_positive)] += 1;
  }
}

void multinomial_offspring(const Eigen::Ref<const Eigen::VectorXd>& W, int M, Rng& rng,
                           std::vector<int>& counts) {
  // Sorted uniforms as normalized partial sums of M + 1 exponentials (Devroye 1986, V.3).
  boost::random::exponential_distribution<double> exponential(1.0);
  std::vector<double> spacing(static_cast<std::size_t>(M) + 1);
  double sum = 0.0;
  for (double& e : spacing) {
    e = exponential(rng);
    sum += e;
  }
  double partial = 0.0;
  std::size_t next = 0;
  count_points(
      W, M,
      [&](int) {
        partial += spacing[next++];
        return partial / sum;
      },
      counts);
}

}  // namespace

std::string_view to_string(ResamplingScheme scheme) {
  switch (scheme) {
    case ResamplingScheme::kSystematic:
      return "systematic";
    case ResamplingScheme::kStratified:
      return "stratified";
    case ResamplingScheme::kMultinomial:
      return "multinomial";
    case ResamplingScheme::kResidual:
      return "residual";
  }
  return "unknown";
}

bool parse_resampling_scheme(std::string_view name, ResamplingScheme* scheme) {
  for (ResamplingScheme s : {ResamplingScheme::kSystematic, ResamplingScheme::kStratified,
                             ResamplingScheme::kMultinomial, ResamplingScheme::kResidual}) {
    if (name == to_string(s)) {
      *scheme = s;
      return true;
    }
  }
  return false;
}

void systematic_offspring(const Eigen::Ref<const Eigen::VectorXd>& W, int M, double u,
                          std::vector<int>& counts) {
  // Point k lands in cell j iff a_{j−1} ≤ k + u < a_j with a_j = M C_j / C_n (C the cumulative
  // weights), so c_j = ⌈a_j − u⌉ − ⌈a_{j−1} − u⌉: no data-dependent branch (the search loop of
  // count_points mispredicts about once per particle). A zero weight gives a_j = a_{j−1}, hence
  // c_j = 0; the counts telescope to ⌈M − u⌉ − ⌈−u⌉ = M because C_n / C_n is exactly 1.
  const Eigen::Index n = W.size();
  double total = 0.0;
  for (Eigen::Index j = 0; j < n; ++j) {
    KESSEL_SMC_CHECK(W[j] >= 0.0, "resampling weights must be non-negative");
    total += W[j];
  }
  KESSEL_SMC_CHECK(total > 0.0 && std::isfinite(total),
                   "resampling needs a finite, positive weight sum");
  counts.resize(static_cast<std::size_t>(n));
  double cumulative = 0.0;
  double previous = 0.0;  // ⌈a_{−1} − u⌉ = ⌈−u⌉ = 0
  for (Eigen::Index j = 0; j < n; ++j) {
    cumulative += W[j];
    const double next = std::ceil(cumulative / total * M - u);
    counts[static_cast<std::size_t>(j)] = static_cast<int>(next - previous);
    previous = next;
  }
}

void resample_offspring(ResamplingScheme scheme, const Eigen::Ref<const Eigen::VectorXd>& W,
                        int M, Rng& rng, std::vector<int>& counts) {
  KESSEL_SMC_CHECK(M > 0 && W.size() > 0, "resampling needs particles");
  boost::random::uniform_01<double> unit;
  const double inv_m = 1.0 / M;
  switch (scheme) {
    case ResamplingScheme::kSystematic:
      systematic_offspring(W, M, unit(rng), counts);
      return;
    case ResamplingScheme::kStratified:
      count_points(W, M, [&](int k) { return (k + unit(rng)) * inv_m; }, counts);
      return;
    case ResamplingScheme::kMultinomial:
      multinomial_offspring(W, M, rng, counts);
      return;
    case ResamplingScheme::kResidual: {
      double total = 0.0;
      for (Eigen::Index j = 0; j < W.size(); ++j) total += W[j];
      KESSEL_SMC_CHECK(total > 0.0 && std::isfinite(total),
                       "resampling needs a finite, positive weight sum");
      const Eigen::Index n = W.size();
      std::vector<int> deterministic(static_cast<std::size_t>(n));
      Eigen::VectorXd residual(n);
      int kept = 0;
      for (Eigen::Index j = 0; j < n; ++j) {
        const double expected = M * (W[j] / total);
        const double whole = std::floor(expected);
        deterministic[static_cast<std::size_t>(j)] = static_cast<int>(whole);
        kept += static_cast<int>(whole);
        residual[j] = expected - whole;
      }
      // Rounding of M·W_j/total can, in pathological cases, make Σ⌊·⌋ exceed M by a few.
      while (kept > M) {
        const auto largest = std::max_element(deterministic.begin(), deterministic.end());
        *largest -= 1;
        kept -= 1;
      }
      const int rest = M - kept;
      if (rest > 0 && residual.sum() > 0.0) {
        multinomial_offspring(residual, rest, rng, counts);
      } else {
        counts.assign(static_cast<std::size_t>(n), 0);
        // Rounding can leave a few points without residual mass: give them to the largest weight.
        if (rest > 0) {
          Eigen::Index best = 0;
          W.maxCoeff(&best);
          counts[static_cast<std::size_t>(best)] = rest;
        }
      }
      for (std::size_t j = 0; j < counts.size(); ++j) counts[j] += deterministic[j];
      return;
    }
  }
}

void offspring_to_ancestors(const std::vector<int>& counts, std::vector<int>& ancestors) {
  // Particle j's copies start at offset o_j = Σ_{i<j} c_i. Writing j at ancestors[o_j] for every
  // j in increasing order leaves, at each start, the particle whose copies start there (the last
  // j with that offset; zero-count particles before it are overwritten), and a running maximum
  // fills the rest of each block: no branch on the counts.
  int total = 0;
  for (int c : counts) total += c;
  ancestors.assign(static_cast<std::size_t>(total) + 1, -1);
  int offset = 0;
  for (std::size_t j = 0; j < counts.size(); ++j) {
    ancestors[static_cast<std::size_t>(offset)] = static_cast<int>(j);
    offset += counts[j];
  }
  ancestors.pop_back();  // the slot at offset = total only absorbed trailing zero counts
  int running = 0;
  for (int& a : ancestors) {
    running = std::max(running, a);
    a = running;
  }
}

}  // namespace kessel::smc
