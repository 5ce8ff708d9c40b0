#include "lpn/elements/blood_vessel_junction.hpp"

#include <cmath>

namespace kessel::lpn {

// Local node 0 is the inlet, node 1 + i the outlet i.
std::vector<std::pair<int, int>> BloodVesselJunction::structure() const {
  std::vector<std::pair<int, int>> out{{0, Q(0)}};
  for (int i = 0; i < n_outlets(); ++i) {
    out.emplace_back(0, Q(1 + i));
    out.emplace_back(1 + i, P(0));
    out.emplace_back(1 + i, P(1 + i));
    out.emplace_back(1 + i, Q(1 + i));
  }
  return out;
}

void BloodVesselJunction::stamp_matrices(const double* p, const EvalContext& ctx,
                                         const Stamp& s) const {
  s.F(0, Q(0), 1.0);
  for (int i = 0; i < n_outlets(); ++i) {
    s.F(0, Q(1 + i), -1.0);
    s.F(1 + i, P(0), 1.0);
    s.F(1 + i, P(1 + i), -1.0);
    s.F(1 + i, Q(1 + i), -param(R(i), p, ctx));
    s.E(1 + i, Q(1 + i), -param(L(i), p, ctx));
  }
}

void BloodVesselJunction::stamp_solution(const double* p, const double* y, const double* /*ydot*/,
                                         const EvalContext& /*ctx*/, const Stamp& s) const {
  for (int i = 0; i < n_outlets(); ++i) {
    const double Qi = y[Q(1 + i)], Si = p[S(i)];
    s.c(1 + i, -Si * std::fabs(Qi) * Qi);
    s.dc_dy(1 + i, Q(1 + i), -2.0 * Si * std::fabs(Qi));
  }
}

bool BloodVesselJunction::nonlinear(const double* p) const {
  for (int i = 0; i < n_outlets(); ++i)
    if (p[S(i)] != 0.0) return true;
  return false;
}

bool BloodVesselJunction::parameter_jacobian(const double* /*p*/, const double* y,
                                             const double* ydot,
                                             const ParameterJacobian& J) const {
  for (int row = 0; row < num_equations(); ++row)
    for (int k = 0; k < J.n_params; ++k) J(row, k) = 0.0;
  for (int i = 0; i < n_outlets(); ++i) {
    const double Qi = y[Q(1 + i)];
    J(1 + i, R(i)) = -Qi;
    J(1 + i, L(i)) = -ydot[Q(1 + i)];
    J(1 + i, S(i)) = -std::fabs(Qi) * Qi;
  }
  return true;
}

}  // namespace kessel::lpn
