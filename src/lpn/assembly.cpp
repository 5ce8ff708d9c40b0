#include "lpn/assembly.hpp"

#include <algorithm>
#include <cmath>

namespace kessel::lpn {

namespace {

Stamp stamp_of(const Model& model, int i, Workspace& ws, double* c) {
  const Element& e = model.element(i);
  return Stamp(model.element_slots(i), static_cast<int>(e.variables().size()),
               e.first_equation(), ws.E.data(), ws.F.data(), ws.dc_dy.data(),
               ws.dc_dydot.data(), c);
}

EvalContext element_context(const EvalContext& ctx, const Workspace& ws, int i) {
  EvalContext local = ctx;
  local.state_constants = ws.state_constants.data() + ws.state_offset[i];
  return local;
}

}  // namespace

void assemble_matrices(const Model& model, const double* params, const EvalContext& ctx,
                       Workspace& ws) {
  for (auto* v : {&ws.E, &ws.F, &ws.dc_dy, &ws.dc_dydot}) std::fill(v->begin(), v->end(), 0.0);
  std::fill(ws.c_time.begin(), ws.c_time.end(), 0.0);
  std::fill(ws.c_solution.begin(), ws.c_solution.end(), 0.0);
  ws.nonlinear.clear();
  for (int i = 0; i < model.num_elements(); ++i) {
    const Element& e = model.element(i);
    const double* p = params + e.first_parameter();
    e.stamp_matrices(p, element_context(ctx, ws, i), stamp_of(model, i, ws, ws.c_time.data()));
    if (e.nonlinear(p)) ws.nonlinear.push_back(i);
  }
  ws.factor_current = false;
}

void assemble_time(const Model& model, const double* params, const EvalContext& ctx,
                   Workspace& ws) {
  for (int i : model.time_dependent_elements()) {
    const Element& e = model.element(i);
    e.stamp_time(params + e.first_parameter(), element_context(ctx, ws, i),
                 stamp_of(model, i, ws, ws.c_time.data()));
  }
  if (model.time_varying_matrix()) ws.factor_current = false;
}

void assemble_solution(const Model& model, const double* params, const double* y,
                       const double* ydot, Workspace& ws) {
  for (int i : ws.nonlinear) {
    const Element& e = model.element(i);
    const auto& vars = e.variables();
    for (std::size_t k = 0; k < vars.size(); ++k) {
      ws.local_y[k] = y[vars[k]];
      ws.local_ydot[k] = ydot[vars[k]];
    }
    e.stamp_solution(params + e.first_parameter(), ws.local_y.data(), ws.local_ydot.data(),
                     stamp_of(model, i, ws, ws.c_solution.data()));
  }
}

double assemble_residual(const Model& model, const double* y, const double* ydot,
                         Workspace& ws) {
  const CscPattern& A = model.pattern();
  const int n = A.n();
  double* r = ws.r.data();
  for (int i = 0; i < n; ++i) r[i] = ws.c_time[i] + ws.c_solution[i];
  const int* cp = A.col_ptr().data();
  const int* ri = A.row_index().data();
  const double* E = ws.E.data();
  const double* F = ws.F.data();
  for (int c = 0; c < n; ++c) {
    const double yc = y[c], dyc = ydot[c];
    for (int k = cp[c]; k < cp[c + 1]; ++k) r[ri[k]] += E[k] * dyc + F[k] * yc;
  }
  double max_abs = 0.0;
  for (int i = 0; i < n; ++i) {
    r[i] = -r[i];
    const double a = std::fabs(r[i]);
    if (!(a <= max_abs)) max_abs = std::isnan(a) ? a : std::max(max_abs, a);
  }
  return max_abs;
}

void compute_state_constants(const Model& model, const double* params, const EvalContext& ctx,
                             Workspace& ws) {
  for (int i = 0; i < model.num_elements(); ++i) {
    const Element& e = model.element(i);
    if (e.num_state_constants() == 0) continue;
    const auto& vars = e.variables();
    for (std::size_t k = 0; k < vars.size(); ++k) {
      ws.local_y[k] = ws.y[vars[k]];
      ws.local_ydot[k] = ws.ydot[vars[k]];
    }
    e.compute_state_constants(params + e.first_parameter(), ws.local_y.data(),
                              ws.local_ydot.data(), ctx,
                              ws.state_constants.data() + ws.state_offset[i]);
  }
}

}  // namespace kessel::lpn
