#include <doctest/doctest.h>

#include <boost/random/normal_distribution.hpp>
#include <cmath>
#include <concepts>
#include <random>
#include <set>
#include <vector>

#include "smc/rng.hpp"

using namespace kessel::smc;

static_assert(std::uniform_random_bit_generator<StreamEngine>);

TEST_CASE("splitmix64 matches the reference sequence") {
  // First outputs of the reference SplitMix64 (Vigna, splitmix64.c) seeded with 0: the state is
  // advanced by γ before each mix, as splitmix64() does.
  CHECK(splitmix64(0) == 0xe220a8397b1dcdafULL);
  CHECK(splitmix64(0x9e3779b97f4a7c15ULL) == 0x6e789e6aa1b965f4ULL);
  StreamEngine engine(0);
  CHECK(engine() == 0xe220a8397b1dcdafULL);
  CHECK(engine() == 0x6e789e6aa1b965f4ULL);
}

TEST_CASE("a stream is a pure function of its tuple and every field matters") {
  const std::uint64_t base = stream_key(7, StreamPurpose::kMove, 3, 1, 42);
  CHECK(stream_key(7, StreamPurpose::kMove, 3, 1, 42) == base);
  CHECK(stream_key(stream_prefix(7, StreamPurpose::kMove, 3, 1), 42) == base);
  std::set<std::uint64_t> keys{base,
                               stream_key(8, StreamPurpose::kMove, 3, 1, 42),
                               stream_key(7, StreamPurpose::kInit, 3, 1, 42),
                               stream_key(7, StreamPurpose::kMove, 4, 1, 42),
                               stream_key(7, StreamPurpose::kMove, 3, 2, 42),
                               stream_key(7, StreamPurpose::kMove, 3, 1, 43)};
  CHECK(keys.size() == 6);
  StreamEngine a(7, StreamPurpose::kMove, 3, 1, 42), b(base);
  for (int k = 0; k < 100; ++k) CHECK(a() == b());
}

TEST_CASE("uniform01 over the first draw of consecutive streams passes a chi-square test") {
  // Inter-stream independence is what the sampler relies on: particle i's first draw.
  constexpr int kBins = 20, kDraws = 200000;
  std::vector<int> counts(kBins, 0);
  const std::uint64_t prefix = stream_prefix(1, StreamPurpose::kMove, 1, 0);
  for (int i = 0; i < kDraws; ++i) {
    StreamEngine rng(stream_key(prefix, static_cast<std::uint64_t>(i)));
    const double u = uniform01(rng);
    REQUIRE(u >= 0.0);
    REQUIRE(u < 1.0);
    counts[static_cast<std::size_t>(u * kBins)] += 1;
  }
  const double expected = static_cast<double>(kDraws) / kBins;
  double chi2 = 0.0;
  for (int c : counts) chi2 += (c - expected) * (c - expected) / expected;
  CHECK(chi2 < 43.82);  // χ²(19) 0.999 quantile
}

TEST_CASE("Boost normal draws from the streams have unit moments") {
  constexpr int kDraws = 200000;
  double s1 = 0.0, s2 = 0.0, s4 = 0.0;
  boost::random::normal_distribution<double> normal;
  for (int i = 0; i < kDraws; ++i) {
    StreamEngine rng(1, StreamPurpose::kInit, 0, 0, static_cast<std::uint64_t>(i));
    const double z = normal(rng);
    s1 += z;
    s2 += z * z;
    s4 += z * z * z * z;
  }
  const double n = kDraws;
  CHECK(std::fabs(s1 / n) < 5.0 / std::sqrt(n));                  // sd of the mean 1/√n
  CHECK(std::fabs(s2 / n - 1.0) < 5.0 * std::sqrt(2.0 / n));        // sd of the variance √(2/n)
  CHECK(std::fabs(s4 / n - 3.0) < 5.0 * std::sqrt(96.0 / n));       // sd of m₄ √(96/n)
}
