#include "optim/levenberg_marquardt.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>

namespace kessel::optim {

namespace {

std::string num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

std::string exact(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.15g", v);
  if (std::strtod(buf, nullptr) != v) std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

bool all_finite(const std::vector<double>& v) {
  for (double x : v)
    if (!std::isfinite(x)) return false;
  return true;
}

double sum_of_squares(const std::vector<double>& r) {
  double s = 0.0;
  for (double x : r) s += x * x;
  return s;
}

// Everything one run mutates, sized once.
class Solver {
 public:
  Solver(const LeastSquaresProblem& problem, const LmOptions& options, LmSummary& summary,
         const IterationCallback& callback)
      : problem_(problem),
        o_(options),
        s_(summary),
        callback_(callback),
        n_(problem.num_parameters()),
        m_(problem.num_residuals()),
        ne_(problem.jacobian_pattern()),
        r_(m_),
        r_trial_(m_),
        J_(problem.jacobian_pattern().nnz()),
        delta_(n_),
        x_trial_(n_),
        x_previous_(n_),
        step_(n_),
        Ah_(n_),
        rhs_(n_),
        scale2_(n_, 0.0),
        fixed_(n_, 0) {
    s_.parameters = n_;
    s_.residuals = m_;
    s_.largest_group = ne_.largest_group();
  }

  void run(double* x) {
    project(x);
    if (!linearize(x)) return fail_non_finite("at the initial point");
    s_.initial_cost = s_.final_cost = cost_;
    double lambda = o_.initial_damping, nu = 2.0, previous_gnorm = -1.0;
    for (int it = 0; it < o_.max_iterations; ++it) {
      LmIteration rec;
      rec.iteration = it + 1;
      rec.cost = cost_;
      const double gnorm = hold_active_bounds(x, rec.held);
      rec.gradient_norm = gnorm;
      if (o_.scale_columns)
        for (int j = 0; j < n_; ++j) scale2_[j] = std::max(scale2_[j], ne_.diagonal(j));
      const double* damping = o_.scale_columns ? scale2_.data() : nullptr;

      std::copy(x, x + n_, x_previous_.begin());
      if (o_.step_control == StepControl::kGradientRatio) {
        if (it > 0 && previous_gnorm > 0.0) lambda *= gnorm / previous_gnorm;
        previous_gnorm = gnorm;
        if (!trial_step(x, lambda, damping, rec)) return fail_non_finite("in the step");
        std::copy(x_trial_.begin(), x_trial_.end(), x);
      } else {
        bool accepted = false;
        while (!accepted) {
          const bool ok = trial_step(x, lambda, damping, rec);
          double trial_cost = std::numeric_limits<double>::infinity();
          if (ok) trial_cost = evaluate_cost(x_trial_.data());
          if (ok && gnorm < o_.gradient_tolerance && rec.step_norm < o_.increment_tolerance) {
            // Converged whether or not this last tiny step lowers S at working precision.
            if (trial_cost <= cost_) std::copy(x_trial_.begin(), x_trial_.end(), x);
            ++s_.iterations;
            s_.gradient_norm = gnorm;
            s_.step_norm = rec.step_norm;
            s_.lambda = lambda;
            s_.final_cost = std::min(trial_cost, cost_);
            finish_history(rec, true);
            return stop(Termination::kConverged, "|g| = " + num(gnorm) + " < " +
                                                     num(o_.gradient_tolerance) +
                                                     " and |dx| = " + num(rec.step_norm) + " < " +
                                                     num(o_.increment_tolerance));
          }
          double predicted = 0.0;
          if (ok) {
            // Predicted decrease S − ‖r + J·h‖² = −2gᵀh − hᵀJᵀJh with h = x_trial − x.
            ne_.multiply(step_.data(), Ah_.data());
            double gh = 0.0, hAh = 0.0;
            for (int j = 0; j < n_; ++j) {
              gh += ne_.gradient()[j] * step_[j];
              hAh += step_[j] * Ah_[j];
            }
            predicted = -2.0 * gh - hAh;
          }
          // Near the optimum the decrease a step can make falls below what comparing two
          // rounded values of S resolves; such a step is taken on the model's prediction
          // unless S grows by more than that.
          const double noise = o_.cost_resolution * cost_;
          const bool negligible = predicted <= noise && trial_cost <= cost_ + noise;
          if (ok && (trial_cost < cost_ || negligible)) {
            const double rho =
                predicted > noise && trial_cost < cost_ ? (cost_ - trial_cost) / predicted : 1.0;
            rec.lambda = lambda;
            lambda *= std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * rho - 1.0, 3));
            nu = 2.0;
            accepted = true;
            std::copy(x_trial_.begin(), x_trial_.end(), x);
          } else {
            ++rec.rejected;
            ++s_.rejected_steps;
            lambda *= nu;
            nu *= 2.0;
            if (!(lambda <= o_.max_damping)) {
              s_.lambda = lambda;
              s_.final_cost = cost_;
              finish_history(rec, false);
              return stop(Termination::kNoFurtherDecrease,
                          "no step lowers the cost (damping " + num(lambda) + " after " +
                              std::to_string(rec.rejected) + " rejected trial steps)");
            }
          }
        }
      }
      ++s_.iterations;
      s_.gradient_norm = gnorm;
      s_.step_norm = rec.step_norm;
      s_.lambda = rec.lambda;
      finish_history(rec, true);
      if (gnorm < o_.gradient_tolerance && rec.step_norm < o_.increment_tolerance) {
        s_.final_cost = evaluate_cost(x);
        return stop(Termination::kConverged,
                    "|g| = " + num(gnorm) + " < " + num(o_.gradient_tolerance) +
                        " and |dx| = " + num(rec.step_norm) + " < " + num(o_.increment_tolerance));
      }
      if (it + 1 == o_.max_iterations) {
        s_.final_cost = evaluate_cost(x);
        if (!std::isfinite(s_.final_cost)) return fail_non_finite("at the last step");
        return stop(Termination::kMaxIterations,
                    "maximum number of iterations (" + std::to_string(o_.max_iterations) +
                        ") reached with |g| = " + num(gnorm) + ", |dx| = " + num(rec.step_norm));
      }
      if (!linearize(x)) {
        // Keep the last point with finite values.
        std::copy(x_previous_.begin(), x_previous_.end(), x);
        s_.final_cost = evaluate_cost(x);
        return fail_non_finite("after step " + std::to_string(it + 1));
      }
    }
  }

 private:
  void project(double* x) const {
    for (int j = 0; j < n_; ++j) {
      if (!o_.lower_bounds.empty()) x[j] = std::max(x[j], o_.lower_bounds[j]);
      if (!o_.upper_bounds.empty()) x[j] = std::min(x[j], o_.upper_bounds[j]);
    }
  }

  // r, J, JᵀJ, Jᵀr and S at x; false if anything is not finite.
  bool linearize(const double* x) {
    ++s_.residual_evaluations;
    ++s_.jacobian_evaluations;
    if (!problem_.evaluate(x, r_.data(), J_.data()) || !all_finite(r_) || !all_finite(J_))
      return false;
    cost_ = sum_of_squares(r_);
    ne_.accumulate(J_.data(), r_.data());
    return std::isfinite(cost_) && all_finite(ne_.gradient());
  }

  double evaluate_cost(const double* x) {
    ++s_.residual_evaluations;
    if (!problem_.evaluate(x, r_trial_.data(), nullptr))
      return std::numeric_limits<double>::infinity();
    const double c = sum_of_squares(r_trial_);
    return std::isfinite(c) ? c : std::numeric_limits<double>::infinity();
  }

  // Marks parameters on a bound whose descent direction −g leaves the box; returns ‖g‖ over
  // the others.
  double hold_active_bounds(const double* x, int& held) {
    const auto& g = ne_.gradient();
    double s = 0.0;
    held = 0;
    for (int j = 0; j < n_; ++j) {
      const bool at_lower = !o_.lower_bounds.empty() && x[j] <= o_.lower_bounds[j] && g[j] > 0.0;
      const bool at_upper = !o_.upper_bounds.empty() && x[j] >= o_.upper_bounds[j] && g[j] < 0.0;
      fixed_[j] = at_lower || at_upper;
      held += fixed_[j];
      rhs_[j] = fixed_[j] ? 0.0 : g[j];
      if (!fixed_[j]) s += g[j] * g[j];
    }
    return std::sqrt(s);
  }

  // δ for this λ, x_trial = P(x − δ), step = x_trial − x; false if not finite / not solvable.
  bool trial_step(const double* x, double lambda, const double* damping, LmIteration& rec) {
    const SolveStatus status =
        ne_.solve(lambda, damping, fixed_.data(), o_.cholesky, rhs_.data(), delta_.data());
    rec.lambda = lambda;
    rec.eigen_llt_pivot_failure = status == SolveStatus::kEigenLltPivotFailure;
    if (status == SolveStatus::kNotPositiveDefinite || !all_finite(delta_)) return false;
    for (int j = 0; j < n_; ++j) x_trial_[j] = x[j] - delta_[j];
    project(x_trial_.data());
    // ‖δ‖ as the peer tests it, except where a bound cut the step.
    double s = 0.0;
    for (int j = 0; j < n_; ++j) {
      step_[j] = x_trial_[j] - x[j];
      const double d = x_trial_[j] == x[j] - delta_[j] ? delta_[j] : step_[j];
      s += d * d;
    }
    rec.step_norm = std::sqrt(s);
    return true;
  }

  void finish_history(LmIteration& rec, bool taken) {
    if (taken && rec.eigen_llt_pivot_failure) ++s_.eigen_llt_pivot_failures;
    s_.history.push_back(rec);
    if (callback_ && taken) callback_(rec);
  }

  void stop(Termination t, std::string why) {
    s_.termination = t;
    s_.message = std::move(why);
  }

  void fail_non_finite(const std::string& where) {
    stop(Termination::kNonFinite, "non-finite residual, Jacobian or step " + where);
  }

  const LeastSquaresProblem& problem_;
  const LmOptions& o_;
  LmSummary& s_;
  const IterationCallback& callback_;
  int n_, m_;
  NormalEquations ne_;
  std::vector<double> r_, r_trial_, J_, delta_, x_trial_, x_previous_, step_, Ah_, rhs_, scale2_;
  std::vector<char> fixed_;
  double cost_ = 0.0;
};

}  // namespace

bool LmOptions::validate(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(gradient_tolerance >= 0.0) || !std::isfinite(gradient_tolerance))
    return fail("gradient_tolerance = " + exact(gradient_tolerance) + ": must be finite and >= 0");
  if (!(increment_tolerance >= 0.0) || !std::isfinite(increment_tolerance))
    return fail("increment_tolerance = " + exact(increment_tolerance) +
                ": must be finite and >= 0");
  if (max_iterations < 1)
    return fail("max_iterations = " + std::to_string(max_iterations) + ": must be >= 1");
  if (!(initial_damping >= 0.0) || !std::isfinite(initial_damping))
    return fail("initial_damping = " + exact(initial_damping) + ": must be finite and >= 0");
  if (step_control == StepControl::kAcceptReject && !(initial_damping > 0.0))
    return fail("initial_damping = " + exact(initial_damping) +
                ": must be > 0 with accept/reject step control");
  if (!(cost_resolution >= 0.0 && cost_resolution < 1e-3))
    return fail("cost_resolution = " + exact(cost_resolution) + ": must be in [0, 1e-3)");
  if (!(max_damping > initial_damping))
    return fail("max_damping = " + exact(max_damping) + ": must be > initial_damping");
  if (!lower_bounds.empty() && !upper_bounds.empty()) {
    if (lower_bounds.size() != upper_bounds.size())
      return fail("lower_bounds and upper_bounds must have the same size");
    for (std::size_t j = 0; j < lower_bounds.size(); ++j)
      if (!(lower_bounds[j] <= upper_bounds[j]))
        return fail("lower_bounds[" + std::to_string(j) + "] = " + exact(lower_bounds[j]) +
                    ": must be <= upper_bounds[" + std::to_string(j) +
                    "] = " + exact(upper_bounds[j]));
  }
  for (const auto* b : {&lower_bounds, &upper_bounds})
    for (double v : *b)
      if (std::isnan(v)) return fail("bounds must not be NaN");
  return true;
}

const char* to_string(Termination t) {
  switch (t) {
    case Termination::kConverged:
      return "converged";
    case Termination::kNoFurtherDecrease:
      return "no further decrease";
    case Termination::kMaxIterations:
      return "maximum iterations";
    case Termination::kNonFinite:
      return "non-finite values";
    case Termination::kInvalidOptions:
      return "invalid options";
  }
  return "?";
}

std::string LmSummary::brief_report() const {
  std::string out = "Levenberg-Marquardt: ";
  out += to_string(termination);
  out += " (" + message + ") after " + std::to_string(iterations) + " iteration" +
         (iterations == 1 ? "" : "s");
  if (rejected_steps > 0) out += " (" + std::to_string(rejected_steps) + " rejected steps)";
  out += "; cost " + num(initial_cost) + " -> " + num(final_cost);
  out += "; " + std::to_string(parameters) + " parameters, " + std::to_string(residuals) +
         " residuals";
  return out;
}

LmSummary minimize(const LeastSquaresProblem& problem, const LmOptions& options, double* x,
                   const IterationCallback& callback) {
  LmSummary summary;
  std::string why;
  const auto n = static_cast<std::size_t>(problem.num_parameters());
  if (!options.validate(&why)) {
    summary.message = why;
    return summary;
  }
  if ((!options.lower_bounds.empty() && options.lower_bounds.size() != n) ||
      (!options.upper_bounds.empty() && options.upper_bounds.size() != n)) {
    summary.message = "bounds must have one entry per parameter (" + std::to_string(n) + ")";
    return summary;
  }
  Solver(problem, options, summary, callback).run(x);
  return summary;
}

}  // namespace kessel::optim
