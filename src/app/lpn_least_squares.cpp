#include "app/lpn_least_squares.hpp"

#include <algorithm>
#include <cmath>

#include "lpn/check.hpp"

namespace kessel::app {

LpnLeastSquares::LpnLeastSquares(const lpn::Model& model, std::vector<int> elements,
                                 std::vector<FreeParameter> free, std::vector<double> parameters,
                                 Trajectories data, bool scale_rows, double period)
    : model_(model),
      free_(std::move(free)),
      parameters_(std::move(parameters)),
      data_(std::move(data)),
      period_(period) {
  KESSEL_CHECK(static_cast<int>(parameters_.size()) ==
               static_cast<int>(model.default_parameters().size()));
  KESSEL_CHECK(data_.n_vars == model.num_variables());
  KESSEL_CHECK(data_.y.size() == static_cast<std::size_t>(data_.n_obs) * data_.n_vars &&
               data_.ydot.size() == data_.y.size());
  std::size_t next_free = 0;
  for (int index : elements) {
    const lpn::Element& el = model.element(index);
    ElementData e;
    e.index = index;
    e.first_row = n_eq_;
    e.n_eq = el.num_equations();
    e.n_vars = static_cast<int>(el.variables().size());
    e.n_params = el.num_parameters();
    e.first_free = static_cast<int>(next_free);
    while (next_free < free_.size() && free_[next_free].element == index) {
      KESSEL_CHECK(free_[next_free].local < e.n_params);
      e.free_local.push_back(free_[next_free].local);
      ++next_free;
    }
    e.n_free = static_cast<int>(e.free_local.size());
    e.structure = el.structure();
    e.slots.assign(static_cast<std::size_t>(e.n_eq * e.n_vars), -1);
    for (std::size_t s = 0; s < e.structure.size(); ++s)
      e.slots[e.structure[s].first * e.n_vars + e.structure[s].second] = static_cast<int>(s);
    n_eq_ += e.n_eq;
    elements_.push_back(std::move(e));
  }
  KESSEL_CHECK(next_free == free_.size());  // every free parameter belongs to a listed element

  // Row scales from F at zero parameters.
  row_scale_.assign(n_eq_, 1.0);
  if (scale_rows) {
    lpn::EvalContext ctx;
    ctx.period = period_;
    for (const auto& e : elements_) {
      const lpn::Element& el = model.element(e.index);
      const std::size_t ns = e.structure.size();
      std::vector<double> E(ns, 0.0), F(ns, 0.0), dcdy(ns), dcdydot(ns), c(e.n_eq), p0(e.n_params);
      el.stamp_matrices(p0.data(), ctx,
                        lpn::Stamp(e.slots.data(), e.n_vars, 0, E.data(), F.data(), dcdy.data(),
                                   dcdydot.data(), c.data()));
      for (int k = 0; k < e.n_eq; ++k) {
        double s = 0.0;
        for (int o = 0; o < data_.n_obs; ++o) {
          const double* y = data_.y.data() + static_cast<std::size_t>(o) * data_.n_vars;
          for (std::size_t q = 0; q < ns; ++q)
            if (e.structure[q].first == k)
              s = std::max(s, std::fabs(F[q] * y[el.variables()[e.structure[q].second]]));
        }
        row_scale_[e.first_row + k] = s > 0.0 && std::isfinite(s) ? s : 1.0;
      }
    }
  }

  // Pattern: row (o, e, k) holds e's free parameters.
  pattern_.rows = data_.n_obs * n_eq_;
  pattern_.cols = static_cast<int>(free_.size());
  pattern_.row_start.assign(1, 0);
  pattern_.row_start.reserve(pattern_.rows + 1);
  for (int o = 0; o < data_.n_obs; ++o)
    for (const auto& e : elements_)
      for (int k = 0; k < e.n_eq; ++k) {
        for (int f = 0; f < e.n_free; ++f) pattern_.col.push_back(e.first_free + f);
        pattern_.row_start.push_back(pattern_.nnz());
      }
}

std::vector<double> LpnLeastSquares::model_parameters(const double* x) const {
  std::vector<double> p = parameters_;
  for (std::size_t f = 0; f < free_.size(); ++f)
    p[model_.element(free_[f].element).first_parameter() + free_[f].local] = x[f];
  return p;
}

std::vector<double> LpnLeastSquares::initial_x() const {
  std::vector<double> x(free_.size());
  for (std::size_t f = 0; f < free_.size(); ++f)
    x[f] = parameters_[model_.element(free_[f].element).first_parameter() + free_[f].local];
  return x;
}

bool LpnLeastSquares::evaluate(const double* x, double* residuals, double* jacobian) const {
  const std::vector<double> p = model_parameters(x);
  std::size_t max_s = 0, max_v = 0, max_eq = 0, max_pj = 0;
  for (const auto& e : elements_) {
    max_s = std::max(max_s, e.structure.size());
    max_v = std::max(max_v, static_cast<std::size_t>(e.n_vars));
    max_eq = std::max(max_eq, static_cast<std::size_t>(e.n_eq));
    max_pj = std::max(max_pj, static_cast<std::size_t>(e.n_eq * e.n_params));
  }
  std::vector<double> E(max_s), F(max_s), dcdy(max_s), dcdydot(max_s), c(max_eq), yl(max_v),
      ydl(max_v), pj(max_pj);
  lpn::EvalContext ctx;
  ctx.period = period_;
  const int n_vars = data_.n_vars;
  for (const auto& e : elements_) {
    const lpn::Element& el = model_.element(e.index);
    const double* pe = p.data() + el.first_parameter();
    const lpn::Stamp stamp(e.slots.data(), e.n_vars, 0, E.data(), F.data(), dcdy.data(),
                           dcdydot.data(), c.data());
    std::fill(E.begin(), E.end(), 0.0);
    std::fill(F.begin(), F.end(), 0.0);
    el.stamp_matrices(pe, ctx, stamp);
    const bool nonlinear = el.nonlinear(pe);
    const std::vector<int>& vars = el.variables();
    const lpn::ParameterJacobian PJ{pj.data(), e.n_params};
    for (int o = 0; o < data_.n_obs; ++o) {
      const double* y = data_.y.data() + static_cast<std::size_t>(o) * n_vars;
      const double* ydot = data_.ydot.data() + static_cast<std::size_t>(o) * n_vars;
      for (int v = 0; v < e.n_vars; ++v) {
        yl[v] = y[vars[v]];
        ydl[v] = ydot[vars[v]];
      }
      std::fill(c.begin(), c.begin() + e.n_eq, 0.0);
      if (nonlinear) el.stamp_solution(pe, yl.data(), ydl.data(), ctx, stamp);
      const std::size_t base = static_cast<std::size_t>(o) * n_eq_ + e.first_row;
      double* r = residuals + base;
      for (int k = 0; k < e.n_eq; ++k) r[k] = c[k];
      for (std::size_t s = 0; s < e.structure.size(); ++s) {
        const auto [eq, var] = e.structure[s];
        r[eq] += E[s] * ydl[var] + F[s] * yl[var];
      }
      for (int k = 0; k < e.n_eq; ++k) r[k] /= row_scale_[e.first_row + k];
      if (jacobian == nullptr || e.n_free == 0) continue;
      if (!el.parameter_jacobian(pe, yl.data(), ydl.data(), PJ)) return false;
      for (int k = 0; k < e.n_eq; ++k) {
        double* row = jacobian + pattern_.row_start[base + k];
        const double s = row_scale_[e.first_row + k];
        for (int f = 0; f < e.n_free; ++f) row[f] = PJ(k, e.free_local[f]) / s;
      }
    }
  }
  return true;
}

}  // namespace kessel::app
