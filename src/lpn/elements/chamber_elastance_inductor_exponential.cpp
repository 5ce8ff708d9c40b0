#include "lpn/elements/chamber_elastance_inductor_exponential.hpp"

namespace kessel::lpn {

void ChamberElastanceInductorExponential::stamp_solution(const double* p, const double* y,
                                                         const double* /*ydot*/,
                                                         const EvalContext& ctx,
                                                         const Stamp& s) const {
  constexpr int Vc = 4;
  const double passive = 1.0 - activation_at(p, ctx);
  const PassivePressure psi = exponential_passive(p[kKxp], p[kKxv], p[kVaso], y[Vc]);
  s.c(0, -passive * psi.value);
  s.dc_dy(0, Vc, -passive * psi.slope);
}

}  // namespace kessel::lpn
