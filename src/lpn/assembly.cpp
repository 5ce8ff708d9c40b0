#include "lpn/assembly.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace kessel::lpn {

namespace {

Stamp stamp_of(const Model& model, int i, Workspace& ws, double* c) {
  const Element& e = model.element(i);
  return Stamp(model.element_slots(i), static_cast<int>(e.variables().size()),
               e.first_equation(), ws.E.data(), ws.F.data(), ws.dc_dy.data(),
               ws.dc_dydot.data(), c);
}

EvalContext element_context(const EvalContext& ctx, Workspace& ws, int i) {
  EvalContext local = ctx;
  local.state_constants = ws.state_constants.data() + ws.state_offset[i];
  local.time_values = ws.time_values.data() + ws.time_offset[i];
  return local;
}

// The nonzeros of [E F] (values on the CSC pattern) by rows, F's columns shifted by n, and the
// time-varying elements' slots even where zero (updated in place, see update_time_entries).
void compress_matrices(const Model& model, Workspace& ws) {
  const CscPattern& A = model.pattern();
  const int n = A.n();
  const auto nnz = static_cast<std::size_t>(A.nnz());
  Workspace::Rows& rows = ws.M_rows;
  std::vector<int>& ptr = rows.ptr;
  auto kept = [&](std::size_t k, double v) { return v != 0.0 || ws.time_slot_flag[k] != 0; };
  std::fill(ptr.begin(), ptr.end(), 0);
  for (std::size_t k = 0; k < nnz; ++k) ptr[A.row_index()[k] + 1] += kept(k, ws.E[k]) + kept(k, ws.F[k]);
  for (int i = 0; i < n; ++i) ptr[i + 1] += ptr[i];
  rows.col.resize(static_cast<std::size_t>(ptr[n]));
  rows.val.resize(static_cast<std::size_t>(ptr[n]));
  std::fill(ws.M_pos.begin(), ws.M_pos.end(), -1);
  auto put = [&](int row, int col, double v, std::size_t pos) {
    const int slot = ptr[row]++;
    rows.col[slot] = col;
    rows.val[slot] = v;
    ws.M_pos[pos] = slot;
  };
  for (int c = 0; c < n; ++c)
    for (int k = A.col_ptr()[c]; k < A.col_ptr()[c + 1]; ++k) {
      const auto uk = static_cast<std::size_t>(k);
      if (kept(uk, ws.E[uk])) put(A.row_index()[k], c, ws.E[uk], uk);
      if (kept(uk, ws.F[uk])) put(A.row_index()[k], n + c, ws.F[uk], nnz + uk);
    }
  for (int i = n; i > 0; --i) ptr[i] = ptr[i - 1];  // undo the fill offsets
  ptr[0] = 0;
}

// The time-varying elements' E and F values into M_rows, where compress_matrices put them
// (before the first assemble_matrices there is no M_rows yet: it will be built with them).
void update_time_entries(Workspace& ws) {
  const std::size_t nnz = ws.E.size();
  for (const int k : ws.time_slots) {
    const auto uk = static_cast<std::size_t>(k);
    const int e = ws.M_pos[uk], f = ws.M_pos[nnz + uk];
    if (e < 0 || f < 0) return;  // no M_rows yet: compress_matrices will take these values
    ws.M_rows.val[static_cast<std::size_t>(e)] = ws.E[uk];
    ws.M_rows.val[static_cast<std::size_t>(f)] = ws.F[uk];
  }
}

void list_nonlinear_entries(const Model& model, Workspace& ws) {
  const CscPattern& A = model.pattern();
  for (int i : ws.nonlinear_rows) ws.row_flag[static_cast<std::size_t>(i)] = 1;
  ws.nonlinear_entries.clear();
  for (int c = 0; c < A.n(); ++c)
    for (int k = A.col_ptr()[c]; k < A.col_ptr()[c + 1]; ++k)
      if (ws.row_flag[static_cast<std::size_t>(A.row_index()[k])]) ws.nonlinear_entries.push_back({k, A.row_index()[k], c});
  for (int i : ws.nonlinear_rows) ws.row_flag[static_cast<std::size_t>(i)] = 0;
}

}  // namespace

void assemble_matrices(const Model& model, const double* params, const EvalContext& ctx,
                       Workspace& ws) {
  for (auto* v : {&ws.E, &ws.F, &ws.dc_dy, &ws.dc_dydot}) std::fill(v->begin(), v->end(), 0.0);
  std::fill(ws.c_time.begin(), ws.c_time.end(), 0.0);
  std::fill(ws.c_solution.begin(), ws.c_solution.end(), 0.0);
  ws.nonlinear.clear();
  ws.stenosis.clear();
  ws.nonlinear_other.clear();
  ws.nonlinear_rows.clear();
  for (int i = 0; i < model.num_elements(); ++i) {
    const Element& e = model.element(i);
    const double* p = params + e.first_parameter();
    const EvalContext local = element_context(ctx, ws, i);
    if (e.num_state_constants() > 0)
      e.compute_parameter_constants(p, local, ws.state_constants.data() + ws.state_offset[i]);
    e.stamp_matrices(p, local, stamp_of(model, i, ws, ws.c_time.data()));
    if (!e.nonlinear(p)) continue;
    ws.nonlinear.push_back(i);
    for (int eq = 0; eq < e.num_equations(); ++eq)
      ws.nonlinear_rows.push_back(e.first_equation() + eq);
    if (const auto* vessel = dynamic_cast<const BloodVessel*>(&e))
      ws.stenosis.push_back(vessel->stenosis_term(p, model.element_slots(i)));
    else
      ws.nonlinear_other.push_back(i);
  }
  compress_matrices(model, ws);
  list_nonlinear_entries(model, ws);
  ws.factor_current = false;
}

void assemble_time(const Model& model, const double* params, const EvalContext& ctx,
                   Workspace& ws) {
  for (int i : model.time_dependent_elements()) {
    const Element& e = model.element(i);
    e.stamp_time(params + e.first_parameter(), element_context(ctx, ws, i),
                 stamp_of(model, i, ws, ws.c_time.data()));
  }
  if (model.time_varying_matrix()) {
    update_time_entries(ws);
    ws.factor_current = false;
  }
}

void assemble_solution(const Model& model, const double* params, const double* y,
                       const double* ydot, const EvalContext& ctx, Workspace& ws) {
  for (const StenosisTerm& term : ws.stenosis)
    term.stamp(y, ydot, ws.c_solution.data(), ws.dc_dy.data(), ws.dc_dydot.data());
  for (int i : ws.nonlinear_other) {
    const Element& e = model.element(i);
    const auto& vars = e.variables();
    for (std::size_t k = 0; k < vars.size(); ++k) {
      ws.local_y[k] = y[vars[k]];
      ws.local_ydot[k] = ydot[vars[k]];
    }
    e.stamp_solution(params + e.first_parameter(), ws.local_y.data(), ws.local_ydot.data(),
                     element_context(ctx, ws, i), stamp_of(model, i, ws, ws.c_solution.data()));
  }
}

double assemble_residual(const Model& model, const double* z, Workspace& ws) {
  const int n = model.num_variables();
  const int* ptr = ws.M_rows.ptr.data();
  const int* col = ws.M_rows.col.data();
  const double* val = ws.M_rows.val.data();
  double max_abs = 0.0;
  bool nan = false;  // std::max drops a NaN
  for (int i = 0; i < n; ++i) {
    double s = ws.c_time[i] + ws.c_solution[i];
    for (int k = ptr[i]; k < ptr[i + 1]; ++k) s += val[k] * z[col[k]];
    ws.r[i] = -s;
    nan |= std::isnan(s);
    max_abs = std::max(max_abs, std::fabs(s));
  }
  return std::isfinite(max_abs) && !nan ? max_abs : std::numeric_limits<double>::quiet_NaN();
}

double assemble_nonlinear_residual(const double* z, Workspace& ws) {
  const int* ptr = ws.M_rows.ptr.data();
  const int* col = ws.M_rows.col.data();
  const double* val = ws.M_rows.val.data();
  std::fill(ws.r.begin(), ws.r.end(), 0.0);
  double max_abs = 0.0;
  bool nan = false;
  for (int i : ws.nonlinear_rows) {
    double s = ws.c_time[i] + ws.c_solution[i];
    for (int k = ptr[i]; k < ptr[i + 1]; ++k) s += val[k] * z[col[k]];
    ws.r[i] = -s;
    nan |= std::isnan(s);
    max_abs = std::max(max_abs, std::fabs(s));
  }
  return std::isfinite(max_abs) && !nan ? max_abs : std::numeric_limits<double>::quiet_NaN();
}

double assemble_stenosis_residual(const double* z, int n, const double* d, Workspace& ws) {
  const double* yd_am = z;
  const double* y_af = z + n;
  double* c = ws.c_solution.data();
  double* r = ws.r.data();
  const double* k = ws.stenosis_k.data();
  std::fill(ws.r.begin(), ws.r.end(), 0.0);
  double max_abs = 0.0;
  bool nan = false;
  for (const StenosisTerm& term : ws.stenosis) {
    const int q = term.q_in, i = term.row0;
    const StenosisTerm::Values v = term.at(y_af, yd_am);
    const double r0 = k[0] * d[q] - (v.c0 - c[i]), r1 = k[1] * d[q] - (v.c1 - c[i + 1]);
    k += 2;
    r[i] = r0;  // the loads above before the stores below: the arrays may alias for all we know
    r[i + 1] = r1;
    term.store(v, c, ws.dc_dy.data(), ws.dc_dydot.data());
    nan |= std::isnan(r0) | std::isnan(r1);
    max_abs = std::max(max_abs, std::max(std::fabs(r0), std::fabs(r1)));
  }
  return std::isfinite(max_abs) && !nan ? max_abs : std::numeric_limits<double>::quiet_NaN();
}

double assemble_residual(const Model& model, const double* y, const double* ydot, Workspace& ws) {
  const int n = model.num_variables();
  std::copy(ydot, ydot + n, ws.z.begin());
  std::copy(y, y + n, ws.z.begin() + n);
  return assemble_residual(model, ws.z.data(), ws);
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
