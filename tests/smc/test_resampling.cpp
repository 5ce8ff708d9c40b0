#include <doctest/doctest.h>

#include <cmath>
#include <numeric>
#include <vector>

#include "smc/resampling.hpp"
#include "smc/rng.hpp"

using namespace kessel::smc;

namespace {

const ResamplingScheme kSchemes[] = {ResamplingScheme::kSystematic, ResamplingScheme::kStratified,
                                     ResamplingScheme::kMultinomial, ResamplingScheme::kResidual};

int total(const std::vector<int>& counts) { return std::accumulate(counts.begin(), counts.end(), 0); }

}  // namespace

TEST_CASE("systematic resampling on fixed uniforms") {
  Eigen::VectorXd W(4);
  W << 0.1, 0.2, 0.3, 0.4;  // cumulative 0.1 0.3 0.6 1.0
  std::vector<int> counts;
  systematic_offspring(W, 4, 0.5, counts);  // points 0.125 0.375 0.625 0.875
  CHECK(counts == std::vector<int>{0, 1, 1, 2});
  systematic_offspring(W, 4, 0.0, counts);  // points 0 0.25 0.5 0.75
  CHECK(counts == std::vector<int>{1, 1, 1, 1});
  systematic_offspring(W, 4, 0.999, counts);  // points ≈ 0.2498 0.4998 0.7498 0.9998
  CHECK(counts == std::vector<int>{0, 1, 1, 2});
  std::vector<int> ancestors;
  offspring_to_ancestors(std::vector<int>{0, 1, 1, 2}, ancestors);
  CHECK(ancestors == std::vector<int>{1, 2, 3, 3});
}

TEST_CASE("systematic offspring are floor or ceil of N W") {
  constexpr int n = 50;
  Eigen::VectorXd W(n);
  StreamEngine rng(11);
  for (int r = 0; r < 200; ++r) {
    for (int i = 0; i < n; ++i) W[i] = std::pow(uniform01(rng), 4.0);  // skewed weights
    W /= W.sum();
    std::vector<int> counts;
    resample_offspring(ResamplingScheme::kSystematic, W, n, rng, counts);
    REQUIRE(total(counts) == n);
    for (int i = 0; i < n; ++i) {
      const double e = n * W[i];
      CHECK((counts[i] == static_cast<int>(std::floor(e)) ||
             counts[i] == static_cast<int>(std::ceil(e))));
    }
  }
}

TEST_CASE("every scheme is unbiased: E[offspring] = N W over many replicates") {
  constexpr int n = 8, replicates = 40000;
  Eigen::VectorXd W(n);
  W << 0.01, 0.19, 0.05, 0.3, 0.0, 0.125, 0.2, 0.125;
  for (ResamplingScheme scheme : kSchemes) {
    CAPTURE(to_string(scheme));
    std::vector<double> sum(n, 0.0), sum2(n, 0.0);
    std::vector<int> counts;
    for (int r = 0; r < replicates; ++r) {
      StreamEngine rng(5, StreamPurpose::kResample, static_cast<std::uint64_t>(r), 0,
                       static_cast<std::uint64_t>(scheme));
      resample_offspring(scheme, W, n, rng, counts);
      REQUIRE(total(counts) == n);
      for (int i = 0; i < n; ++i) {
        sum[i] += counts[i];
        sum2[i] += counts[i] * counts[i];
      }
    }
    for (int i = 0; i < n; ++i) {
      CAPTURE(i);
      const double mean = sum[i] / replicates;
      const double var = std::max(sum2[i] / replicates - mean * mean, 1e-4);
      CHECK(std::fabs(mean - n * W[i]) <= 5.0 * std::sqrt(var / replicates));
    }
    CHECK(sum[4] == 0.0);  // zero weight, zero offspring
  }
}

TEST_CASE("residual resampling keeps the integer parts") {
  constexpr int n = 10;
  Eigen::VectorXd W(n);
  W << 0.25, 0.125, 0.125, 0.0625, 0.0625, 0.0625, 0.125, 0.125, 0.0625, 0.0;  // dyadic: exact sums
  StreamEngine rng(3);
  std::vector<int> counts;
  for (int r = 0; r < 100; ++r) {
    resample_offspring(ResamplingScheme::kResidual, W, n, rng, counts);
    REQUIRE(total(counts) == n);
    for (int i = 0; i < n; ++i) CHECK(counts[i] >= static_cast<int>(std::floor(n * W[i])));
  }
}

TEST_CASE("degenerate and unnormalized weights") {
  constexpr int n = 1000;
  for (ResamplingScheme scheme : kSchemes) {
    CAPTURE(to_string(scheme));
    StreamEngine rng(17);
    std::vector<int> counts;
    // All mass on one particle.
    Eigen::VectorXd W = Eigen::VectorXd::Zero(n);
    W[617] = 1.0;
    resample_offspring(scheme, W, n, rng, counts);
    CHECK(counts[617] == n);
    // Zero weights interleaved with tiny and unnormalized ones: zeros never get offspring.
    for (int i = 0; i < n; ++i) W[i] = (i % 3 == 0) ? 0.0 : (i % 3 == 1 ? 1e-300 : 7.0);
    W[n - 1] = 0.0;
    for (int r = 0; r < 20; ++r) {
      resample_offspring(scheme, W, n, rng, counts);
      REQUIRE(total(counts) == n);
      for (int i = 0; i < n; i += 3) CHECK(counts[i] == 0);
      CHECK(counts[n - 1] == 0);
    }
  }
}

TEST_CASE("resampling scheme names round-trip") {
  for (ResamplingScheme scheme : kSchemes) {
    ResamplingScheme parsed = ResamplingScheme::kSystematic;
    CHECK(parse_resampling_scheme(to_string(scheme), &parsed));
    CHECK(parsed == scheme);
  }
  ResamplingScheme parsed;
  CHECK_FALSE(parse_resampling_scheme("Systematic", &parsed));
}

TEST_CASE("closed-form systematic counts equal the point-by-point definition") {
  // Reference: point k = (k + u)/M · ΣW goes to the first cell whose cumulative weight exceeds it.
  constexpr int n = 300;
  Eigen::VectorXd W(n);
  StreamEngine rng(21);
  for (int r = 0; r < 200; ++r) {
    for (int i = 0; i < n; ++i) W[i] = (i % 7 == 3) ? 0.0 : std::pow(uniform01(rng), 3.0);
    const int M = 50 + r * 3;  // also M ≠ n
    const double u = uniform01(rng);
    std::vector<int> counts;
    systematic_offspring(W, M, u, counts);
    std::vector<int> reference(n, 0);
    const double total = W.sum();
    for (int k = 0; k < M; ++k) {
      const double p = (k + u) / M * total;
      double c = 0.0;
      int j = 0;
      while (j < n - 1 && c + W[j] <= p) c += W[j++];
      reference[j] += 1;
    }
    REQUIRE(counts == reference);
  }
}

TEST_CASE("ancestor expansion handles leading, inner and trailing zero counts") {
  std::vector<int> ancestors;
  offspring_to_ancestors({0, 2, 0, 0, 1, 3, 0}, ancestors);
  CHECK(ancestors == std::vector<int>{1, 1, 4, 5, 5, 5});
  offspring_to_ancestors({0, 0, 5}, ancestors);
  CHECK(ancestors == std::vector<int>{2, 2, 2, 2, 2});
  offspring_to_ancestors({1, 0, 0}, ancestors);
  CHECK(ancestors == std::vector<int>{0});
  offspring_to_ancestors({}, ancestors);
  CHECK(ancestors.empty());
}
