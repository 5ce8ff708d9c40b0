// NormalEquations against Eigen's own dense LLT (what svZeroDSolver's calibrator calls): the
// block-diagonal grouping, the damped solve bit-for-bit in its zero pattern and to rounding in
// its values, Eigen's behaviour after a failed pivot, and the zero-column mode.
#include <doctest/doctest.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cmath>
#include <random>
#include <vector>

#include "optim/normal_equations.hpp"

namespace {

using kessel::optim::CholeskyMode;
using kessel::optim::NormalEquations;
using kessel::optim::SolveStatus;
using kessel::optim::SparsityPattern;

// A dense m×n Jacobian whose rows each touch one group of columns; zero_cols are all zero.
struct Problem {
  Eigen::MatrixXd J;
  Eigen::VectorXd r;
  SparsityPattern pattern;
  std::vector<double> values;
};

Problem make_problem(int m, const std::vector<std::vector<int>>& groups,
                     const std::vector<int>& zero_cols, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int n = 0;
  for (const auto& g : groups)
    for (int c : g) n = std::max(n, c + 1);
  Problem p;
  p.J = Eigen::MatrixXd::Zero(m, n);
  p.r = Eigen::VectorXd(m);
  p.pattern.rows = m;
  p.pattern.cols = n;
  for (int i = 0; i < m; ++i) {
    std::vector<int> cols = groups[static_cast<std::size_t>(i) % groups.size()];
    std::sort(cols.begin(), cols.end());
    for (int c : cols) {
      const bool zero = std::find(zero_cols.begin(), zero_cols.end(), c) != zero_cols.end();
      // Column scales spanning 1e-6 … 1e3, as R, C, L, S do.
      const double v = zero ? 0.0 : u(rng) * std::pow(10.0, (c % 4) * 3 - 6);
      p.J(i, c) = v;
      p.pattern.col.push_back(c);
      p.values.push_back(v);
    }
    p.pattern.row_start.push_back(p.pattern.nnz());
    p.r(i) = u(rng);
  }
  return p;
}

// Eigen's LLT of JᵀJ + λ·diag(JᵀJ) on the dense matrix, as the peer computes the step.
Eigen::VectorXd eigen_step(const Problem& p, double lambda) {
  const Eigen::MatrixXd A = p.J.transpose() * p.J;
  Eigen::MatrixXd D = A;
  D.diagonal() += lambda * A.diagonal();
  const Eigen::VectorXd g = p.J.transpose() * p.r;
  return Eigen::LLT<Eigen::MatrixXd>(D).solve(g);
}

std::vector<double> kessel_step(const Problem& p, double lambda, CholeskyMode mode,
                                SolveStatus* status = nullptr, const char* fixed = nullptr) {
  NormalEquations ne(p.pattern);
  ne.accumulate(p.values.data(), p.r.data());
  std::vector<double> delta(static_cast<std::size_t>(p.pattern.cols));
  const SolveStatus s = ne.solve(lambda, nullptr, fixed, mode, ne.gradient().data(), delta.data());
  if (status) *status = s;
  return delta;
}

void check_same(const Eigen::VectorXd& ref, const std::vector<double>& got) {
  REQUIRE(static_cast<std::size_t>(ref.size()) == got.size());
  for (int j = 0; j < ref.size(); ++j) {
    CAPTURE(j);
    if (ref(j) == 0.0) {
      CHECK(got[j] == 0.0);  // the peer's exact zeros are kept exactly
    } else {
      CHECK(std::isfinite(got[j]));
      CHECK(std::fabs(got[j] - ref(j)) <= 1e-9 * std::fabs(ref(j)));
    }
  }
}

}  // namespace

TEST_CASE("normal equations: columns that never share a row form independent groups") {
  // Rows alternate between columns {0, 2, 4} and {1, 3}; column 5 appears in no row.
  SparsityPattern p;
  p.rows = 2;
  p.cols = 6;
  p.col = {0, 2, 4, 1, 3};
  p.row_start = {0, 3, 5};
  NormalEquations ne(p);
  CHECK(ne.num_groups() == 3);
  CHECK(ne.group_size(0) == 3);  // numbered by smallest column
  CHECK(ne.group_size(1) == 2);
  CHECK(ne.group_size(2) == 1);
  CHECK(ne.largest_group() == 3);
}

TEST_CASE("normal equations: JᵀJ, Jᵀr and A·v equal the dense products") {
  const Problem p = make_problem(40, {{0, 2, 5}, {1, 3}, {4}}, {}, 7);
  NormalEquations ne(p.pattern);
  ne.accumulate(p.values.data(), p.r.data());
  const Eigen::MatrixXd A = p.J.transpose() * p.J;
  const Eigen::VectorXd g = p.J.transpose() * p.r;
  const Eigen::VectorXd v = Eigen::VectorXd::LinSpaced(6, 1.0, 2.0);
  std::vector<double> Av(6);
  ne.multiply(v.data(), Av.data());
  const Eigen::VectorXd ref = A * v;
  for (int j = 0; j < 6; ++j) {
    CHECK(ne.diagonal(j) == doctest::Approx(A(j, j)).epsilon(1e-13));
    CHECK(ne.gradient()[j] == doctest::Approx(g(j)).epsilon(1e-12).scale(g.norm()));
    CHECK(Av[j] == doctest::Approx(ref(j)).epsilon(1e-12).scale(ref.norm()));
  }
}

TEST_CASE("normal equations: kEigenLlt equals Eigen::LLT when the factorization succeeds") {
  for (unsigned seed = 1; seed <= 20; ++seed) {
    CAPTURE(seed);
    const Problem p = make_problem(60, {{0, 1, 2, 3}, {4, 6, 8}, {5, 7}}, {}, seed);
    for (double lambda : {0.0, 1e-3, 1.0, 1e3}) {
      SolveStatus status;
      const auto got = kessel_step(p, lambda, CholeskyMode::kEigenLlt, &status);
      CHECK(status == SolveStatus::kOk);
      check_same(eigen_step(p, lambda), got);
    }
  }
}

TEST_CASE("normal equations: kEigenLlt reproduces Eigen::LLT after a failed pivot") {
  // Zero columns make A singular; Eigen stops at the first one (in global order, even across
  // groups) and solves with the unfactored rest. The peer's steadyFlow_calibration relies on
  // the exact zeros this gives.
  const std::vector<std::vector<std::vector<int>>> layouts = {
      {{0, 1, 2, 3}},          // one BloodVessel: R, C, L, S
      {{0, 2, 4}, {1, 3, 5}},  // interleaved groups
      {{0, 1, 2, 3}, {4, 5, 6, 7}, {8, 9}},
  };
  const std::vector<std::vector<int>> zeros = {{1, 2}, {1}, {2, 9}, {0}, {5}};
  int failures = 0;
  for (const auto& groups : layouts)
    for (const auto& zero : zeros)
      for (unsigned seed = 1; seed <= 5; ++seed) {
        int n = 0;
        for (const auto& g : groups) n += static_cast<int>(g.size());
        if (*std::max_element(zero.begin(), zero.end()) >= n) continue;
        const Problem p = make_problem(30, groups, zero, seed);
        SolveStatus status;
        const auto got = kessel_step(p, 0.5, CholeskyMode::kEigenLlt, &status);
        failures += status == SolveStatus::kEigenLltPivotFailure;
        const Eigen::VectorXd ref = eigen_step(p, 0.5);
        for (int j = 0; j < ref.size(); ++j) {
          CAPTURE(j);
          if (!std::isfinite(ref(j))) {
            CHECK(!std::isfinite(got[j]));
          } else if (ref(j) == 0.0) {
            CHECK(got[j] == 0.0);
          } else {
            CHECK(std::fabs(got[j] - ref(j)) <= 1e-9 * std::fabs(ref(j)));
          }
        }
        for (int z : zero) CHECK(got[z] == 0.0);  // zero gradient → exactly no step
      }
  CHECK(failures > 0);
}

TEST_CASE("normal equations: kFixZeroColumns holds empty and fixed columns, solves the rest") {
  const Problem p = make_problem(50, {{0, 1, 2, 3}, {4, 5}}, {1, 2}, 3);
  SolveStatus status;
  std::vector<char> fixed(6, 0);
  fixed[4] = 1;
  const auto got = kessel_step(p, 0.25, CholeskyMode::kFixZeroColumns, &status, fixed.data());
  CHECK(status == SolveStatus::kOk);
  // Reference: the damped system restricted to the informative, free columns {0, 3, 5}.
  const std::vector<int> keep = {0, 3, 5};
  Eigen::MatrixXd Jr(p.J.rows(), 3);
  for (int k = 0; k < 3; ++k) Jr.col(k) = p.J.col(keep[k]);
  Eigen::MatrixXd A = Jr.transpose() * Jr;
  A.diagonal() *= 1.25;
  const Eigen::VectorXd ref = A.llt().solve(Jr.transpose() * p.r);
  CHECK(got[1] == 0.0);
  CHECK(got[2] == 0.0);
  CHECK(got[4] == 0.0);
  for (int k = 0; k < 3; ++k) CHECK(got[keep[k]] == doctest::Approx(ref(k)).epsilon(1e-10));
}

TEST_CASE("normal equations: a genuinely singular system is reported in kFixZeroColumns") {
  // Two identical columns (3, 4): JᵀJ = 25·[1 1; 1 1], whose second pivot is exactly 0.
  Problem p;
  p.J = Eigen::MatrixXd(2, 2);
  p.J << 3, 3, 4, 4;
  p.r = Eigen::VectorXd::Ones(2);
  p.pattern.rows = 2;
  p.pattern.cols = 2;
  p.pattern.col = {0, 1, 0, 1};
  p.pattern.row_start = {0, 2, 4};
  p.values = {3, 3, 4, 4};
  SolveStatus status;
  kessel_step(p, 0.0, CholeskyMode::kFixZeroColumns, &status);
  CHECK(status == SolveStatus::kNotPositiveDefinite);
  kessel_step(p, 0.0, CholeskyMode::kEigenLlt, &status);
  CHECK(status == SolveStatus::kEigenLltPivotFailure);
  kessel_step(p, 1e-3, CholeskyMode::kFixZeroColumns, &status);  // damping cures it
  CHECK(status == SolveStatus::kOk);
}
