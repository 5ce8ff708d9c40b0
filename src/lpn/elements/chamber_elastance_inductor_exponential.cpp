#include "lpn/elements/chamber_elastance_inductor_exponential.hpp"

#include <cmath>

namespace kessel::lpn {

void ChamberElastanceInductorExponential::stamp_solution(const double* p, const double* y,
                                                         const double* /*ydot*/,
                                                         const EvalContext& ctx,
                                                         const Stamp& s) const {
  constexpr int Vc = 4;
  const double passive = 1.0 - activation_at(p, ctx);
  const double e = std::exp(p[kKxv] * (y[Vc] - p[kVaso]));
  s.c(0, -passive * p[kKxp] * (e - 1.0));
  s.dc_dy(0, Vc, -passive * p[kKxp] * p[kKxv] * e);
}

}  // namespace kessel::lpn
