#include "lpn/elements/coronary_var_res_bc.hpp"

#include <cmath>
#include <numbers>

#include "lpn/time_wrap.hpp"

namespace kessel::lpn {

OpenLoopCoronary::Values CoronaryVarResBC::values(const double* p, const EvalContext& ctx) const {
  const double Rmin = param(kRamMin, p, ctx), Rmax = param(kRamMax, p, ctx);
  const double Tvc = param(kTvc, p, ctx), Tvr = param(kTvr, p, ctx);
  const double tau = fmod_period(ctx.t, ctx.period);
  double e = 0.0;
  if (tau <= Tvc) {
    e = 0.5 * (1.0 - std::cos(std::numbers::pi * tau / Tvc));
  } else if (tau <= Tvc + Tvr) {
    e = 0.5 * (1.0 + std::cos(std::numbers::pi * (tau - Tvc) / Tvr));
  }
  const double root = std::sqrt(Rmin) + (std::sqrt(Rmax) - std::sqrt(Rmin)) * e;
  const double Ram = ctx.steady ? Rmin : root * root;
  return {param(kRa, p, ctx), Ram, param(kRv, p, ctx), param(kCa, p, ctx),
          param(kCim, p, ctx), param(kPim, p, ctx), param(kPv, p, ctx)};
}

}  // namespace kessel::lpn
