#pragma once
// with_dimension(d, f): calls f(std::integral_constant<int, d>) for 1 ≤ d ≤ 8, else
// f(std::integral_constant<int, 0>) (0 = "use the run-time d"), so that per-particle loops over
// the d coordinates unroll for the small dimensions of Windkessel calibration. Internal helpers.

#include <type_traits>

namespace kessel::smc::detail {

template <class F>
decltype(auto) with_dimension(int d, F&& f) {
  switch (d) {
    case 1: return f(std::integral_constant<int, 1>{});
    case 2: return f(std::integral_constant<int, 2>{});
    case 3: return f(std::integral_constant<int, 3>{});
    case 4: return f(std::integral_constant<int, 4>{});
    case 5: return f(std::integral_constant<int, 5>{});
    case 6: return f(std::integral_constant<int, 6>{});
    case 7: return f(std::integral_constant<int, 7>{});
    case 8: return f(std::integral_constant<int, 8>{});
    default: return f(std::integral_constant<int, 0>{});
  }
}

// d doubles from src to dst; unrolled for a compile-time D (a run-time length makes GCC call
// memmove, measured at 6 % of the sampler's time for d = 5).
template <int D>
inline void copy_coordinates(const double* src, double* dst, int run_time_d) {
  const int d = D > 0 ? D : run_time_d;
  for (int a = 0; a < d; ++a) dst[a] = src[a];
}

}  // namespace kessel::smc::detail
