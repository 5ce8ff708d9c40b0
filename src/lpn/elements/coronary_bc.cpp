#include "lpn/elements/coronary_bc.hpp"

namespace kessel::lpn {

namespace {
enum : int { kP = 0, kQ = 1, kV = 2 };
}  // namespace

std::vector<std::pair<int, int>> OpenLoopCoronary::structure() const {
  return {{0, kP}, {0, kQ}, {0, kV}, {1, kP}, {1, kQ}, {1, kV}};
}

void OpenLoopCoronary::stamp_matrices(const double* p, const EvalContext& ctx,
                                      const Stamp& s) const {
  const Values v = values(p, ctx);
  if (ctx.steady) {
    s.F(0, kV, 1.0);
    s.F(1, kP, -1.0);
    s.F(1, kQ, v.Ra + Ram_initial(p, ctx) + v.Rv);
    return;
  }
  s.F(0, kQ, v.Cim * v.Rv);
  s.F(0, kV, -1.0);
  s.E(0, kP, -v.Ca * v.Cim * v.Rv);
  s.E(0, kQ, v.Ra * v.Ca * v.Cim * v.Rv);
  s.E(0, kV, -v.Cim * v.Rv);
  s.F(1, kP, v.Cim * v.Rv);
  s.F(1, kQ, -v.Cim * v.Rv * v.Ra);
  stamp_Ram_terms(v, s);
}

void OpenLoopCoronary::stamp_Ram_terms(const Values& v, const Stamp& s) const {
  s.F(1, kV, -(v.Rv + v.Ram));
  s.E(1, kV, -v.Cim * v.Rv * v.Ram);
}

void OpenLoopCoronary::stamp_time(const double* p, const EvalContext& ctx, const Stamp& s) const {
  const Values v = values(p, ctx);
  if (ctx.steady) {
    s.c(0, 0.0);
    s.c(1, v.Pv);
    return;
  }
  const double Pim0 = ctx.state_constants[0], Pcim0 = ctx.state_constants[1];
  s.c(0, v.Cim * (-v.Pim + v.Pv + Pim0 - Pcim0));
  s.c(1, v.Ram * v.Cim * v.Pv - v.Cim * (v.Rv + v.Ram) * (v.Pim + Pcim0 - Pim0));
  if (time_varying_matrix()) stamp_Ram_terms(v, s);
}

void OpenLoopCoronary::compute_state_constants(const double* p, const double* y,
                                               const double* ydot, const EvalContext& ctx,
                                               double* out) const {
  const Values v = values(p, ctx);
  const double P_Ca = y[kP] - v.Ra * y[kQ];
  const double Q_am = y[kQ] - v.Ca * (ydot[kP] - v.Ra * ydot[kQ]);
  out[0] = v.Pim;
  out[1] = P_Ca - Ram_initial(p, ctx) * Q_am;
}

OpenLoopCoronary::Values CoronaryBC::values(const double* p, const EvalContext& ctx) const {
  return {param(kRa, p, ctx), param(kRam, p, ctx), param(kRv, p, ctx), param(kCa, p, ctx),
          param(kCim, p, ctx), param(kPim, p, ctx), param(kPv, p, ctx)};
}

}  // namespace kessel::lpn
