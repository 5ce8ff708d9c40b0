// Levenberg–Marquardt on problems with certified answers: NIST StRD nonlinear regression
// (Misra1a, lower difficulty; BoxBOD, higher difficulty; certified values from
// itl.nist.gov/div898/strd/nls), Rosenbrock's valley, a bound-constrained linear problem with a
// closed-form answer, and the failure channels.
#include <doctest/doctest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <vector>

#include "optim/levenberg_marquardt.hpp"

namespace {

using namespace kessel::optim;

// Residuals r_i(b) with a dense Jacobian, from callbacks.
class Dense final : public LeastSquaresProblem {
 public:
  using Fn = std::function<void(const double* b, double* r, double* J)>;
  Dense(int m, int n, Fn fn) : fn_(std::move(fn)) {
    p_.rows = m;
    p_.cols = n;
    for (int i = 0; i < m; ++i) {
      for (int j = 0; j < n; ++j) p_.col.push_back(j);
      p_.row_start.push_back(p_.nnz());
    }
  }
  const SparsityPattern& jacobian_pattern() const override { return p_; }
  bool evaluate(const double* b, double* r, double* J) const override {
    fn_(b, r, J);
    return true;
  }

 private:
  Fn fn_;
  SparsityPattern p_;
};

// y = b1·(1 − exp(−b2·x)), residual y_i − f(x_i): Misra1a and BoxBOD share the model.
Dense exponential(std::vector<double> x, std::vector<double> y) {
  const int m = static_cast<int>(x.size());
  return Dense(m, 2, [x, y](const double* b, double* r, double* J) {
    for (std::size_t i = 0; i < x.size(); ++i) {
      const double e = std::exp(-b[1] * x[i]);
      r[i] = y[i] - b[0] * (1.0 - e);
      if (J) {
        J[2 * i] = -(1.0 - e);
        J[2 * i + 1] = -b[0] * x[i] * e;
      }
    }
  });
}

const std::vector<double> kMisraX = {77.6,  114.9, 141.1, 190.8, 239.9, 289.0, 332.8,
                                     378.4, 434.8, 477.3, 536.8, 593.1, 689.1, 760.0};
const std::vector<double> kMisraY = {10.07, 14.73, 17.94, 23.93, 29.61, 35.18, 40.02,
                                     44.82, 50.76, 55.05, 61.01, 66.40, 75.47, 81.78};
constexpr double kMisraB1 = 2.3894212918E+02, kMisraB2 = 5.5015643181E-04;
constexpr double kMisraRss = 1.2455138894E-01;

const std::vector<double> kBoxX = {1, 2, 3, 5, 7, 10};
const std::vector<double> kBoxY = {109, 149, 149, 191, 213, 224};
constexpr double kBoxB1 = 2.1380940889E+02, kBoxB2 = 5.4723748542E-01;
constexpr double kBoxRss = 1.1680088766E+03;

LmOptions tight(StepControl control) {
  LmOptions o;
  o.step_control = control;
  o.cholesky = control == StepControl::kAcceptReject ? CholeskyMode::kFixZeroColumns
                                                     : CholeskyMode::kEigenLlt;
  // ‖Jᵀr‖ at these optima is ~1e-8 from rounding (J ~ b1·x ~ 1e5), so 1e-6 is reachable.
  o.gradient_tolerance = 1e-6;
  o.increment_tolerance = 1e-12;
  o.max_iterations = 500;
  return o;
}

// NIST's certified values carry 11 significant digits.
void check_certified(const double* b, double b1, double b2, double rss, const LmSummary& s) {
  CAPTURE(s.brief_report());
  CHECK(s.usable());
  CHECK(b[0] == doctest::Approx(b1).epsilon(1e-8));
  CHECK(b[1] == doctest::Approx(b2).epsilon(1e-8));
  CHECK(s.final_cost == doctest::Approx(rss).epsilon(1e-9));
}

}  // namespace

TEST_CASE("levenberg-marquardt: NIST Misra1a from both certified starts, both step controls") {
  const Dense problem = exponential(kMisraX, kMisraY);
  for (StepControl control : {StepControl::kGradientRatio, StepControl::kAcceptReject})
    for (const auto& start : {std::vector<double>{500.0, 1e-4}, std::vector<double>{250.0, 5e-4}}) {
      std::vector<double> b = start;
      const LmSummary s = minimize(problem, tight(control), b.data());
      check_certified(b.data(), kMisraB1, kMisraB2, kMisraRss, s);
      CHECK(s.termination == Termination::kConverged);
    }
}

TEST_CASE("levenberg-marquardt: NIST BoxBOD (higher difficulty)") {
  const Dense problem = exponential(kBoxX, kBoxY);
  for (StepControl control : {StepControl::kGradientRatio, StepControl::kAcceptReject})
    for (bool scale : {false, true}) {
      std::vector<double> b = {100.0, 0.75};  // start 2
      LmOptions o = tight(control);
      o.scale_columns = scale;
      const LmSummary s = minimize(problem, o, b.data());
      check_certified(b.data(), kBoxB1, kBoxB2, kBoxRss, s);
      CHECK(s.termination == Termination::kConverged);
      if (control == StepControl::kAcceptReject)  // S never grows beyond its resolution
        for (std::size_t k = 1; k < s.history.size(); ++k)
          CHECK(s.history[k].cost <= s.history[k - 1].cost * (1.0 + o.cost_resolution));
    }
  // Start 1 (b = 1, 1) defeats Marquardt damping without a trust region: the first steps
  // throw b2 onto the plateau b2 → ∞, where f = b1 and the best b1 is mean(y) = 172.5. The
  // paper's rule then produces non-finite values; accept/reject stops on the plateau with a
  // usable answer and the plateau's cost Σ(y − ȳ)² = 9771.5.
  std::vector<double> b = {1.0, 1.0};
  LmSummary s = minimize(problem, tight(StepControl::kGradientRatio), b.data());
  CHECK(s.termination == Termination::kNonFinite);
  b = {1.0, 1.0};
  s = minimize(problem, tight(StepControl::kAcceptReject), b.data());
  CHECK(s.usable());
  CHECK(s.final_cost == doctest::Approx(9771.5).epsilon(1e-6));
  CHECK(b[0] == doctest::Approx(172.5).epsilon(1e-6));
}

TEST_CASE("levenberg-marquardt: Rosenbrock's valley with accept/reject and column scaling") {
  const Dense problem(2, 2, [](const double* x, double* r, double* J) {
    r[0] = 10.0 * (x[1] - x[0] * x[0]);
    r[1] = 1.0 - x[0];
    if (J) {
      J[0] = -20.0 * x[0];
      J[1] = 10.0;
      J[2] = -1.0;
      J[3] = 0.0;
    }
  });
  for (bool scale : {false, true}) {
    std::vector<double> x = {-1.2, 1.0};
    LmOptions o = tight(StepControl::kAcceptReject);
    o.scale_columns = scale;
    const LmSummary s = minimize(problem, o, x.data());
    CAPTURE(s.brief_report());
    CHECK(s.usable());
    CHECK(x[0] == doctest::Approx(1.0).epsilon(1e-9));
    CHECK(x[1] == doctest::Approx(1.0).epsilon(1e-9));
    CHECK(s.final_cost < 1e-20);
  }
}

TEST_CASE("levenberg-marquardt: lower bounds give the projected least-squares answer") {
  // r = (x0 + 1, x1 − 2, x0 − x1 + 0.5): unconstrained optimum has x0 < 0; with x ≥ 0 the
  // answer is x0 = 0, x1 = argmin (x1 − 2)² + (0.5 − x1)² = 1.25.
  const Dense problem(3, 2, [](const double* x, double* r, double* J) {
    r[0] = x[0] + 1.0;
    r[1] = x[1] - 2.0;
    r[2] = x[0] - x[1] + 0.5;
    if (J) {
      const double v[] = {1, 0, 0, 1, 1, -1};
      std::copy(v, v + 6, J);
    }
  });
  for (StepControl control : {StepControl::kGradientRatio, StepControl::kAcceptReject}) {
    std::vector<double> x = {3.0, 3.0};
    LmOptions o = tight(control);
    o.lower_bounds = {0.0, 0.0};
    const LmSummary s = minimize(problem, o, x.data());
    CAPTURE(s.brief_report());
    CHECK(s.termination == Termination::kConverged);
    CHECK(x[0] == 0.0);
    CHECK(x[1] == doctest::Approx(1.25).epsilon(1e-10));
    CHECK(s.final_cost == doctest::Approx(1.0 + 0.75 * 0.75 * 2).epsilon(1e-12));
  }
}

TEST_CASE("levenberg-marquardt: gradient-ratio damping as the paper's eq. B.1") {
  // On a linear problem J is constant: λ₁ = λ₀·‖g₁‖/‖g₀‖ and, with λ → 0, Gauss–Newton.
  const Dense problem(2, 1, [](const double* x, double* r, double* J) {
    r[0] = 2.0 * x[0] - 4.0;
    r[1] = x[0] - 2.0;
    if (J) {
      J[0] = 2.0;
      J[1] = 1.0;
    }
  });
  std::vector<double> x = {0.0};
  LmOptions o;
  o.initial_damping = 1.0;
  std::vector<LmIteration> seen;
  const LmSummary s =
      minimize(problem, o, x.data(), [&](const LmIteration& it) { seen.push_back(it); });
  REQUIRE(seen.size() >= 2);
  // Step 1: (5 + 5)δ = g = −10 → x = 1; g₁ = −5 → λ₁ = 0.5; (5 + 2.5)δ = −5 → x = 5/3.
  CHECK(seen[0].lambda == 1.0);
  CHECK(seen[0].gradient_norm == doctest::Approx(10.0));
  CHECK(seen[1].lambda == doctest::Approx(0.5));
  CHECK(seen[1].step_norm == doctest::Approx(2.0 / 3.0));
  CHECK(s.termination == Termination::kConverged);
  CHECK(x[0] == doctest::Approx(2.0).epsilon(1e-12));
  CHECK(s.iterations == static_cast<int>(seen.size()));
}

TEST_CASE("levenberg-marquardt: iteration limit, non-finite values and invalid options") {
  const Dense problem = exponential(kMisraX, kMisraY);
  std::vector<double> b = {500.0, 1e-4};
  LmOptions o = tight(StepControl::kGradientRatio);
  o.max_iterations = 2;
  LmSummary s = minimize(problem, o, b.data());
  CHECK(s.termination == Termination::kMaxIterations);
  CHECK(s.usable());
  CHECK(s.iterations == 2);

  const Dense nan(1, 1, [](const double* x, double* r, double* J) {
    r[0] = x[0] > 0.5 ? std::numeric_limits<double>::quiet_NaN() : x[0] - 1.0;
    if (J) J[0] = 1.0;
  });
  std::vector<double> x = {0.0};
  s = minimize(nan, LmOptions{}, x.data());
  CHECK(s.termination == Termination::kNonFinite);
  CHECK(!s.usable());
  // Steps 0 → 0.5 → 5/6, where r is NaN: x is the last point with finite values.
  CHECK(x[0] == doctest::Approx(0.5).epsilon(1e-15));
  CHECK(s.iterations == 2);
  // With accept/reject a non-finite trial is only rejected: x creeps up to the edge 0.5.
  LmOptions ar;
  ar.step_control = StepControl::kAcceptReject;
  x = {0.0};
  s = minimize(nan, ar, x.data());
  CHECK(s.usable());
  CHECK(s.rejected_steps > 0);
  CHECK(x[0] <= 0.5);
  CHECK(x[0] > 0.49);
  CHECK(std::isfinite(s.final_cost));

  std::string why;
  LmOptions bad;
  bad.max_iterations = 0;
  CHECK(!bad.validate(&why));
  CHECK(why.find("max_iterations = 0") != std::string::npos);
  bad = LmOptions{};
  bad.gradient_tolerance = -1.0;
  CHECK(!bad.validate(&why));
  CHECK(why.find("gradient_tolerance = -1") != std::string::npos);
  bad = LmOptions{};
  bad.step_control = StepControl::kAcceptReject;
  bad.initial_damping = 0.0;
  CHECK(!bad.validate(&why));
  CHECK(why.find("initial_damping") != std::string::npos);
  s = minimize(problem, bad, b.data());
  CHECK(s.termination == Termination::kInvalidOptions);
  CHECK(LmOptions{}.validate(nullptr));
  CHECK(s.brief_report().find("invalid options") != std::string::npos);
}
