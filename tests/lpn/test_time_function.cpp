// The periodic time inputs' fast paths against the plain definitions: fmod_period against
// std::fmod to the bit, and TimeFunction's sample lookup against a linear scan for the first
// sample at or after the wrapped time (svZeroDSolver's interpolation rule).
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "lpn/time_function.hpp"
#include "lpn/time_wrap.hpp"

namespace {

using kessel::lpn::fmod_period;
using kessel::lpn::TimeFunction;

bool same_bits(double a, double b) {
  return (std::isnan(a) && std::isnan(b)) || (a == b && std::signbit(a) == std::signbit(b));
}

// The rule itself, by a scan: the sample itself at a sample time, else linear interpolation on
// the interval ending at the first sample ≥ τ = fmod(t, period) (the first or last interval
// outside [t₀, t_n]).
double by_scan(const std::vector<double>& ts, const std::vector<double>& vs, double t) {
  const double tau = std::fmod(t, ts.back() - ts.front());
  std::size_t k = 0;
  while (k < ts.size() && ts[k] < tau) ++k;
  if (k < ts.size() && ts[k] == tau) return vs[k];
  k = std::min(std::max<std::size_t>(k, 1), ts.size() - 1);
  return vs[k - 1] + (vs[k] - vs[k - 1]) / (ts[k] - ts[k - 1]) * (tau - ts[k - 1]);
}

}  // namespace

TEST_CASE("fmod_period: std::fmod's value to the bit, at multiples, near multiples and far out") {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (const double T : {1.0, 0.8567, 0.1, 1.0 / 3.0, 0.7003, 2.5e-3}) {
    for (int i = 0; i < 20000; ++i) {
      const double t = u(rng) * 1e4 * T;
      REQUIRE(same_bits(fmod_period(t, T), std::fmod(t, T)));
      const double n = std::floor(u(rng) * 1000.0), m = n * T;  // t/T rounds to an integer
      for (const double s : {m, std::nextafter(m, 0.0), std::nextafter(m, 1e300), n * T + 0.5 * T,
                             static_cast<double>(i) * (T / 100.0)})
        CHECK(same_bits(fmod_period(s, T), std::fmod(s, T)));
    }
  }
  const double inf = std::numeric_limits<double>::infinity();
  for (const double t : {-0.3, -7.25, 0.0, -0.0, inf, -inf, std::nan("")})
    CHECK(same_bits(fmod_period(t, 0.8), std::fmod(t, 0.8)));
  CHECK(std::isnan(fmod_period(1.0, 0.0)));
  for (const double t : {9e15, 4.5e15 + 0.3, 1e300})  // quotients beyond 2^52
    CHECK(same_bits(fmod_period(t, 0.8), std::fmod(t, 0.8)));
  CHECK(same_bits(fmod_period(1.0, 5e-324), std::fmod(1.0, 5e-324)));
}

TEST_CASE("TimeFunction: sample lookup on uniform, perturbed and irregular grids equals a scan") {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<std::vector<double>> grids;
  std::vector<double> uniform, perturbed, irregular;
  for (int k = 0; k <= 100; ++k) {
    uniform.push_back(0.01 * k);                            // the peer's 101-sample inflows
    perturbed.push_back(0.2 + 0.0085 * k + 1e-4 * u(rng));  // printed times: not exact
  }
  double t = 0.0;
  for (int k = 0; k < 40; ++k) irregular.push_back(t += 0.001 + 0.1 * u(rng) * u(rng));
  for (const auto& ts : {uniform, perturbed, irregular}) {
    std::vector<double> vs;
    for (std::size_t k = 0; k < ts.size(); ++k) vs.push_back(std::sin(3.0 * ts[k]) + 0.1 * u(rng));
    const TimeFunction f(ts, vs);
    const double T = ts.back() - ts.front();
    for (std::size_t k = 0; k < ts.size(); ++k)  // at the samples, and a cycle later
      for (const double s :
           {ts[k], ts[k] + T, std::nextafter(ts[k], 0.0), std::nextafter(ts[k], 1.0)})
        REQUIRE(same_bits(f(s), by_scan(ts, vs, s)));
    for (int i = 0; i < 20000; ++i) {
      const double s = u(rng) * 30.0 * T;
      REQUIRE(same_bits(f(s), by_scan(ts, vs, s)));
    }
    for (const double s : {0.0, 0.5 * ts.front(), ts.back() + 0.1 * T})  // outside [t₀, t_n]
      CHECK(same_bits(f(s), by_scan(ts, vs, s)));
  }
}
