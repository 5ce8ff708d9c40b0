#include "lpn/integrator.hpp"

#include <cmath>

#include "lpn/assembly.hpp"

namespace kessel::lpn {

namespace {
// A reused factorization is kept while each iteration shrinks max|r| at least this much.
constexpr double kChordContraction = 0.1;
}  // namespace

GeneralizedAlpha::GeneralizedAlpha(const Model& model, IntegratorSettings settings)
    : model_(model), settings_(settings) {
  const double rho = settings.rho_infty;
  alpha_m_ = (3.0 - rho) / (2.0 * (1.0 + rho));  // appendix B.1 (Jansen et al.)
  alpha_f_ = 1.0 / (1.0 + rho);
  gamma_ = 0.5 + alpha_m_ - alpha_f_;
}

void GeneralizedAlpha::begin(const double* params, const EvalContext& ctx, Workspace& ws) const {
  assemble_matrices(model_, params, ctx, ws);
}

bool GeneralizedAlpha::refactor(Workspace& ws) const {
  const double a = alpha_m_, b = alpha_f_ * gamma_ * settings_.dt;
  const std::size_t nnz = ws.K.size();
  for (std::size_t k = 0; k < nnz; ++k)
    ws.K[k] = a * (ws.E[k] + ws.dc_dydot[k]) + b * (ws.F[k] + ws.dc_dy[k]);
  ++ws.counters.factorizations;
  ws.factor_current = ws.lu.factor(model_.pattern(), model_.symbolic_lu(), ws.K.data());
  return ws.factor_current;
}

SolveStatus GeneralizedAlpha::step(const double* params, double t_n, const EvalContext& ctx,
                                   Workspace& ws) const {
  const int n = model_.num_variables();
  const double dt = settings_.dt;
  const double* y = ws.y.data();
  const double* yd = ws.ydot.data();
  double* y1 = ws.y_next.data();
  double* yd1 = ws.ydot_next.data();
  for (int i = 0; i < n; ++i) {
    y1[i] = y[i];
    yd1[i] = yd[i] * (gamma_ - 1.0) / gamma_;
  }
  EvalContext at = ctx;
  at.t = t_n + alpha_f_ * dt;
  assemble_time(model_, params, at, ws);
  const bool nonlinear = !ws.nonlinear.empty();
  double previous = 0.0;
  for (int k = 0; k < settings_.maximum_nonlinear_iterations; ++k) {
    for (int i = 0; i < n; ++i) {
      ws.y_af[i] = y[i] + alpha_f_ * (y1[i] - y[i]);
      ws.ydot_am[i] = yd[i] + alpha_m_ * (yd1[i] - yd[i]);
    }
    if (nonlinear) assemble_solution(model_, params, ws.y_af.data(), ws.ydot_am.data(), ws);
    const double res = assemble_residual(model_, ws.y_af.data(), ws.ydot_am.data(), ws);
    if (std::isnan(res) || std::isinf(res)) return SolveStatus::kNonFinite;
    if (res < settings_.absolute_tolerance) {
      for (int i = 0; i < n; ++i) {
        ws.y[i] = y1[i];
        ws.ydot[i] = yd1[i];
      }
      ++ws.counters.steps;
      return SolveStatus::kOk;
    }
    if (k + 1 == settings_.maximum_nonlinear_iterations) break;
    const bool slow = nonlinear && k > 0 && res > kChordContraction * previous;
    if (!ws.factor_current || slow) {
      if (!refactor(ws)) return SolveStatus::kSingularMatrix;
    }
    previous = res;
    ++ws.counters.newton_iterations;
    if (!ws.lu.solve(model_.symbolic_lu(), ws.r.data())) return SolveStatus::kSingularMatrix;
    const double* d = ws.r.data();
    for (int i = 0; i < n; ++i) {
      yd1[i] += d[i];
      y1[i] += gamma_ * dt * d[i];
    }
  }
  return SolveStatus::kNewtonDidNotConverge;
}

}  // namespace kessel::lpn
