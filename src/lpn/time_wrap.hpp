#pragma once
// t mod T as std::fmod gives it (the same value to the bit: the remainder t − n·T is exactly
// representable, and one fused multiply-add with the right quotient n yields it), in a few
// nanoseconds instead of std::fmod's long division; every periodic input of a step wraps its
// time with it.
#include <cmath>

namespace kessel::lpn {

inline double fmod_period(double t, double T) {
  if (!(t >= 0.0) || !(T > 0.0) || !std::isfinite(t)) return std::fmod(t, T);  // the rare cases
  if (t < T) return t;
  if (!(t / T < 0x1p52)) return std::fmod(t, T);  // a quotient beyond exact integers
  double q = std::trunc(t / T);  // n, or n ± 1 where t/T rounds across an integer
  double r = std::fma(-q, T, t);
  if (r < 0.0) {
    q -= 1.0;
    r = std::fma(-q, T, t);
  } else if (r >= T) {
    q += 1.0;
    r = std::fma(-q, T, t);
  }
  return r;
}

}  // namespace kessel::lpn
