#pragma once
// with_dimension(d, f): calls f(std::integral_constant<int, d>) for 1 ≤ d ≤ 8, else
// f(std::integral_constant<int, 0>) (0 = "use the run-time d"), so that per-particle loops over
// the d coordinates unroll for the small dimensions of Windkessel calibration. Internal helper.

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

}  // namespace kessel::smc::detail
