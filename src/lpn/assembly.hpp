#pragma once
// Assembly of the global system E·ẏ + F·y + c (paper eq. 6) from the elements, into the value
// arrays of a Workspace, each part only when what it depends on changed.
#include "lpn/model.hpp"
#include "lpn/workspace.hpp"

namespace kessel::lpn {

// E and F from the parameters, for a steady or unsteady phase; also selects the nonlinear
// elements for these parameters. Clears c and dc/dy, dc/dẏ.
void assemble_matrices(const Model& model, const double* params, const EvalContext& ctx,
                       Workspace& ws);
// Time-dependent c (and E, F entries of time-varying elements) at ctx.t.
void assemble_time(const Model& model, const double* params, const EvalContext& ctx,
                   Workspace& ws);
// Solution-dependent c, dc/dy, dc/dẏ at (y, ẏ) and ctx.t.
void assemble_solution(const Model& model, const double* params, const double* y,
                       const double* ydot, const EvalContext& ctx, Workspace& ws);
// r = −(E·ẏ + F·y + c_time + c_solution); returns max_i |r_i| (NaN if any entry is not finite).
double assemble_residual(const Model& model, const double* y, const double* ydot, Workspace& ws);
// The same with z = [ẏ; y] stacked (the integrator's layout, no copies).
double assemble_residual(const Model& model, const double* z, Workspace& ws);
// The same on ws.nonlinear_rows only, the other entries of r set to 0; returns their max |r_i|.
// After a Newton correction the rows no solution-dependent part touches are zero up to the
// round-off of the solve: there K's rows are α_m·E + α_f·γ·Δt·F exactly, and r is linear in z.
double assemble_nonlinear_residual(const double* z, Workspace& ws);
// The same after a correction d (Δẏ; the iterate z already moved by [α_m·d; α_f·γ·Δt·d], appendix
// B.1) solved on a factorization of K_f, where the only nonlinear elements are stenosis terms:
// from K_f·d = r_old, r_new = r_old − (α_m·E + α_f·γ·Δt·F)·d − Δc = (K_f − K_lin)·d − Δc, i.e.
// ws.stenosis_k·d_Q minus the change of each term's c: a few operations per term (and zeroing r)
// instead of a product over the rows (the linear part is exact up to the solve's round-off, as
// for the linear rows above).
// Stamps c, dc/dy, dc/dẏ at z like assemble_solution.
double assemble_stenosis_residual(const double* z, int n, const double* d, Workspace& ws);
// Initial-state constants of every element that has them (coronary BCs).
void compute_state_constants(const Model& model, const double* params, const EvalContext& ctx,
                             Workspace& ws);

}  // namespace kessel::lpn
