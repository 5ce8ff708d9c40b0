#include "smc/tempering.hpp"

#include <cmath>
#include <limits>

#include "smc/check.hpp"

namespace kessel::smc {

namespace {

// Sums of the surviving particles for one δ, in particle order on one thread.
struct CessSums {
  // Σ w u, Σ w u², Σ w u ℓ̃, Σ w u² ℓ̃, Σ w u ℓ̃², Σ w u² ℓ̃²  with u = exp(δ ℓ̃)
  double A, B, A1, B1, A2, B2;
};

CessSums cess_sums(const Eigen::ArrayXd& w, const Eigen::ArrayXd& l, double delta,
                   Eigen::ArrayXd& u) {
  CessSums s{0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  for (Eigen::Index i = 0; i < w.size(); ++i) {
    // std::exp: glibc's is faster here than Eigen's SSE2 packet exp (3.3 against 5.1 ns).
    const double ui = std::exp(delta * l[i]);
    u[i] = ui;
    const double wu = w[i] * ui;
    const double wuu = wu * ui;
    s.A += wu;
    s.B += wuu;
    s.A1 += wu * l[i];
    s.B1 += wuu * l[i];
    s.A2 += wu * l[i] * l[i];
    s.B2 += wuu * l[i] * l[i];
  }
  return s;
}

// Small-δ expansion CESS/(sN) ≈ 1/(1 + δ² Var ℓ) (W/s-weighted variance) set to α, clamped to
// (0, max_delta]. ℓ over prior draws is heavy-tailed, so this can be off by a factor ~3; Halley's
// method recovers from that in two passes.
double initial_guess(const Eigen::ArrayXd& w, const Eigen::ArrayXd& l, double s, double alpha,
                     double max_delta) {
  const double mean = (w * l).sum() / s;
  const double var = (w * (l - mean).square()).sum() / s;
  if (!(var > 0.0)) return max_delta;
  return std::min(std::sqrt((1.0 / alpha - 1.0) / var), max_delta);
}

}  // namespace

TemperingStep next_tempering_step(const Eigen::Ref<const Eigen::VectorXd>& W,
                                  const Eigen::Ref<const Eigen::VectorXd>& loglik,
                                  double max_delta, double alpha, Eigen::VectorXd* W_next) {
  KESSEL_SMC_CHECK(W.size() == loglik.size(), "weights and log-likelihoods differ in size");
  KESSEL_SMC_CHECK(max_delta > 0.0 && alpha > 0.0 && alpha < 1.0, "bad tempering arguments");
  TemperingStep step;

  // Compact the surviving particles; shift ℓ by its maximum so that u ∈ [0, 1].
  const Eigen::Index n = W.size();
  double l_max = -std::numeric_limits<double>::infinity();
  Eigen::Index m = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (W[i] > 0.0 && std::isfinite(loglik[i])) {
      ++m;
      if (loglik[i] > l_max) l_max = loglik[i];
    }
  }
  if (m == 0) return step;
  Eigen::ArrayXd w(m), l(m), u(m);
  double s = 0.0;
  for (Eigen::Index i = 0, k = 0; i < n; ++i) {
    if (W[i] > 0.0 && std::isfinite(loglik[i])) {
      w[k] = W[i];
      l[k] = loglik[i] - l_max;
      s += W[i];
      ++k;
    }
  }
  step.ok = true;
  const double log_target = std::log(alpha * s);

  // f(δ) = log(A²/B) − log(α s): positive at 0⁺, the root is the step.
  CessSums sums{};
  double sums_delta = -1.0;  // the δ that sums belong to
  auto f = [&](double delta) {
    sums = cess_sums(w, l, delta, u);
    sums_delta = delta;
    ++step.iterations;
    return 2.0 * std::log(sums.A) - std::log(sums.B) - log_target;
  };
  auto finish = [&](double delta) {
    step.delta = delta;
    step.cess_fraction = sums.A * sums.A / sums.B;
    step.log_increment = std::log(sums.A) + delta * l_max;
    if (W_next != nullptr) {
      W_next->setZero(n);
      const double inv_a = 1.0 / sums.A;
      for (Eigen::Index i = 0, k = 0; i < n; ++i) {
        if (W[i] > 0.0 && std::isfinite(loglik[i])) {
          (*W_next)[i] = w[k] * u[k] * inv_a;
          ++k;
        }
      }
    }
    return step;
  };

  // Halley's method from the small-δ guess; δ = max_delta is tried only when the
  // iteration heads there, which saves a pass in every stage that cannot jump to the end.
  double lo = 0.0;
  double hi = max_delta;
  double x = initial_guess(w, l, s, alpha, max_delta);
  double best = x;
  double f_best = std::numeric_limits<double>::infinity();
  bool max_tested = false;
  for (int it = 0; it < 200; ++it) {
    const double fx = f(x);
    if (x == max_delta) {
      if (fx >= 0.0) {
        step.reached_max = true;
        return finish(max_delta);
      }
      max_tested = true;
    }
    if (std::fabs(fx) < std::fabs(f_best)) {
      best = x;
      f_best = fx;
    }
    if (std::fabs(fx) <= 1e-6) break;
    if (fx > 0.0) {
      lo = x;
    } else {
      hi = x;
    }
    if (hi - lo <= 1e-15 * hi) break;
    // g = 2 log A − log B: g' = 2A'/A − B'/B, g'' = 2(A''/A − (A'/A)²) − (B''/B − (B'/B)²),
    // with A' = A1, A'' = A2, B' = 2 B1, B'' = 4 B2.
    const double a1 = sums.A1 / sums.A, b1 = 2.0 * sums.B1 / sums.B;
    const double dfx = 2.0 * a1 - b1;
    const double d2fx =
        2.0 * (sums.A2 / sums.A - a1 * a1) - (4.0 * sums.B2 / sums.B - b1 * b1);
    const double halley_denominator = 2.0 * dfx * dfx - fx * d2fx;
    double next = lo - 1.0;  // forces bisection unless a step below applies
    if (dfx < 0.0) {
      next = halley_denominator > 0.0 ? x - 2.0 * fx * dfx / halley_denominator : x - fx / dfx;
    }
    if (next >= hi && !max_tested) {
      next = max_delta;  // the root may lie beyond: test the jump
    } else if (!(next > lo && next < hi)) {
      next = (lo > 0.0 && hi > 4.0 * lo) ? std::sqrt(lo * hi) : 0.5 * (lo + hi);
    }
    x = next;
  }
  if (sums_delta != best) f(best);
  return finish(best);
}

}  // namespace kessel::smc
