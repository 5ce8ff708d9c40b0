#pragma once
// Counter-derived random streams for kessel::smc.
//
// Every random number the sampler draws comes from a stream identified by the tuple
// (seed, purpose, stage, move, index): the prior draw of particle i uses (seed, kInit, 0, 0, i),
// the MCMC move m of particle i in stage s uses (seed, kMove, s, m, i), the resampling of stage s
// uses (seed, kResample, s, 0, 0). A stream is a pure function of its tuple, so a result does not
// depend on the thread that computes a particle, on the thread count, or on what was computed
// before (which is what makes resuming from a checkpoint bit-identical).
//
// The engine (StreamEngine below) is counter-based SplitMix64 keyed by a hash of the tuple.
// Boost 1.74 has no engine whose seeding is cheap enough for ~10^5 fresh streams per run
// (seeding mt19937 costs ~1 µs; the whole per-run overhead budget is 20 ms), so the engine is
// written here; it satisfies UniformRandomBitGenerator and normal variates are drawn with
// boost::random::normal_distribution (ziggurat), exponentials with
// boost::random::exponential_distribution.
//
// Thread safety: an engine is a small value owned by one thread; the free functions are pure.

#include <cstdint>

namespace kessel::smc {

// SplitMix64 step (Steele, Lea & Flood 2014): adds the golden-ratio increment and applies the
// bijective 64-bit finalizer. Used to hash stream tuples and as the engine (StreamEngine).
constexpr std::uint64_t splitmix64(std::uint64_t x) noexcept {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// What a stream is used for; part of the stream tuple so that streams of different purposes never
// coincide.
// kRun derives the seeds of independent runs (runs.hpp).
enum class StreamPurpose : std::uint64_t { kInit = 1, kResample = 2, kMove = 3, kRun = 4 };

// Version of the stream derivation below; stored in checkpoints so that a checkpoint written by a
// build with a different derivation is refused rather than silently continued.
inline constexpr int kStreamDerivationVersion = 1;


// 64-bit key of the stream (seed, purpose, stage, move, index): a chain of SplitMix64 mixes, each
// field xor-ed into the running hash before the next mix. The prefix over (seed, purpose, stage,
// move) is shared by all particles of a move, so hot loops compute it once and then pay one mix
// per particle: stream_key(...) == stream_key(stream_prefix(seed, purpose, stage, move), index).
constexpr std::uint64_t stream_prefix(std::uint64_t seed, StreamPurpose purpose,
                                      std::uint64_t stage, std::uint64_t move) noexcept {
  std::uint64_t h = splitmix64(seed);
  h = splitmix64(h ^ static_cast<std::uint64_t>(purpose));
  h = splitmix64(h ^ stage);
  return splitmix64(h ^ move);
}
constexpr std::uint64_t stream_key(std::uint64_t prefix, std::uint64_t index) noexcept {
  return splitmix64(prefix ^ index);
}
constexpr std::uint64_t stream_key(std::uint64_t seed, StreamPurpose purpose, std::uint64_t stage,
                                   std::uint64_t move, std::uint64_t index) noexcept {
  return stream_key(stream_prefix(seed, purpose, stage, move), index);
}

// Counter-based SplitMix64 engine: draw k of the stream with key K is splitmix64(K + k·γ),
// γ = 0x9e3779b97f4a7c15 (the golden-ratio Weyl increment). Constructing a stream costs nothing
// beyond its key, which is what lets every particle of every move own a fresh stream. SplitMix64
// passes TestU01's BigCrush (Steele, Lea & Flood 2014) and is the generator behind Java's
// SplittableRandom. Two streams could only share draws if their (pseudo-random, 64-bit) keys
// differed by a multiple k·γ with |k| below the draws per stream (~10), a chance of order
// 10⁻⁸ per run of 10⁵ streams — and a shared draw would be harmless.
class StreamEngine {
 public:
  using result_type = std::uint64_t;

  explicit constexpr StreamEngine(std::uint64_t key) noexcept : counter_(key) {}
  StreamEngine(std::uint64_t seed, StreamPurpose purpose, std::uint64_t stage, std::uint64_t move,
               std::uint64_t index) noexcept
      : StreamEngine(stream_key(seed, purpose, stage, move, index)) {}

  static constexpr result_type min() noexcept { return 0; }
  static constexpr result_type max() noexcept { return ~result_type{0}; }

  constexpr result_type operator()() noexcept {
    const std::uint64_t out = splitmix64(counter_);
    counter_ += 0x9e3779b97f4a7c15ULL;
    return out;
  }

 private:
  std::uint64_t counter_;
};

// The engine type every sampler component and Prior::sample receives.
using Rng = StreamEngine;

// Uniform on [0, 1) from the top 53 bits of one draw, (x >> 11)·2⁻⁵³: exact multiples of 2⁻⁵³,
// the standard conversion for 64-bit engines. Used on the sampler's hot paths instead of
// boost::random::uniform_01, which costs a division per draw (measured 4.6 ns against ~1 ns);
// normal variates come from boost::random::normal_distribution.
inline double uniform01(Rng& rng) noexcept {
  return static_cast<double>(rng() >> 11) * 0x1.0p-53;
}

}  // namespace kessel::smc
