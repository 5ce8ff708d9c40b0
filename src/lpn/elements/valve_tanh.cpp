#include "lpn/elements/valve_tanh.hpp"

#include <cmath>

namespace kessel::lpn {

namespace {
enum : int { Pin = 0, Qin = 1, Pout = 2, Qout = 3, Status = 4 };
}  // namespace

std::vector<std::pair<int, int>> ValveTanh::structure() const {
  return {{0, Pin}, {0, Qin}, {0, Pout}, {1, Qin}, {1, Qout}, {2, Pin}, {2, Pout}, {2, Status}};
}

void ValveTanh::stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const {
  s.F(0, Pin, 1.0);
  s.F(0, Qin, -0.5 * (param(kRmax, p, ctx) + param(kRmin, p, ctx)));
  s.F(0, Pout, -1.0);
  s.F(1, Qin, 1.0);
  s.F(1, Qout, -1.0);
  s.F(2, Status, 1.0);
}

void ValveTanh::stamp_solution(const double* p, const double* y, const double* /*ydot*/,
                               const EvalContext& /*ctx*/, const Stamp& s) const {
  const double dR = p[kRmax] - p[kRmin], k = p[kSteepness];
  const double th = std::tanh(k * (y[Pout] - y[Pin]));
  const double sech2 = 1.0 - th * th;
  s.c(0, -0.5 * dR * y[Qin] * th);
  s.c(2, -0.5 * (1.0 + th));
  s.dc_dy(0, Pin, 0.5 * k * dR * y[Qin] * sech2);
  s.dc_dy(0, Qin, -0.5 * dR * th);
  s.dc_dy(0, Pout, -0.5 * k * dR * y[Qin] * sech2);
  s.dc_dy(2, Pin, 0.5 * k * sech2);
  s.dc_dy(2, Pout, -0.5 * k * sech2);
}

}  // namespace kessel::lpn
