// The frozen-pivot sparse LU: refactorizations replayed on the frozen schedule must solve as
// accurately as a dense LU, and a pivot that degrades must be re-chosen, not used; a K changed
// only at its allowed entries is solved through the low-rank update as accurately as a dense LU.
#include <doctest/doctest.h>

#include <Eigen/Dense>
#include <cmath>
#include <random>
#include <utility>
#include <vector>

#include "lpn/sparse.hpp"
#include "lpn/sparse_lu.hpp"

namespace {

using namespace kessel::lpn;

// A tridiagonal pattern plus a few far entries (fill for the LU), n×n.
CscPattern test_pattern(int n) {
  std::vector<std::pair<int, int>> entries;
  for (int i = 0; i < n; ++i) {
    entries.emplace_back(i, i);
    if (i + 1 < n) {
      entries.emplace_back(i, i + 1);
      entries.emplace_back(i + 1, i);
    }
  }
  for (int i = 0; i + 5 < n; i += 3) entries.emplace_back(i + 5, i);
  entries.emplace_back(0, n - 1);
  return CscPattern(n, entries);
}

Eigen::MatrixXd dense(const CscPattern& A, const std::vector<double>& v) {
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(A.n(), A.n());
  for (int c = 0; c < A.n(); ++c)
    for (int k = A.col_ptr()[c]; k < A.col_ptr()[c + 1]; ++k) M(A.row_index()[k], c) = v[k];
  return M;
}

double solve_error(NumericLu& lu, const CscPattern& A, const std::vector<double>& v) {
  Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(A.n(), 1.0, 2.0);
  Eigen::VectorXd x = b;
  REQUIRE(lu.solve(x.data()));
  const Eigen::VectorXd expected = dense(A, v).partialPivLu().solve(b);
  return (x - expected).cwiseAbs().maxCoeff() / expected.cwiseAbs().maxCoeff();
}

}  // namespace

TEST_CASE("sparse LU: replayed refactorizations solve like a dense LU") {
  const CscPattern A = test_pattern(40);
  const SymbolicLu symbolic(A);
  NumericLu lu;
  std::mt19937_64 gen(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<double> v(static_cast<std::size_t>(A.nnz()));
    for (int c = 0; c < A.n(); ++c)
      for (int k = A.col_ptr()[c]; k < A.col_ptr()[c + 1]; ++k)
        v[k] = A.row_index()[k] == c ? 4.0 + u(gen) : u(gen);
    REQUIRE(lu.factor(A, symbolic, v.data()));
    CHECK(solve_error(lu, A, v) < 1e-13);
  }
  CHECK(lu.pivot_rebuilds() == 1);  // diagonally dominant: the first pivots stay valid
}

TEST_CASE("sparse LU: a frozen pivot that becomes zero is re-chosen by KLU") {
  const CscPattern A = test_pattern(12);
  const SymbolicLu symbolic(A);
  NumericLu lu;
  std::vector<double> v(static_cast<std::size_t>(A.nnz()));
  for (int c = 0; c < A.n(); ++c)
    for (int k = A.col_ptr()[c]; k < A.col_ptr()[c + 1]; ++k)
      v[k] = A.row_index()[k] == c ? 4.0 : 0.5 + 0.01 * k;
  REQUIRE(lu.factor(A, symbolic, v.data()));
  // Zero every diagonal entry: the frozen diagonal pivots are now 0 (or tiny after updates).
  for (int c = 0; c < A.n(); ++c)
    for (int k = A.col_ptr()[c]; k < A.col_ptr()[c + 1]; ++k)
      if (A.row_index()[k] == c) v[k] = 0.0;
  if (dense(A, v).fullPivLu().rank() == A.n()) {
    REQUIRE(lu.factor(A, symbolic, v.data()));
    CHECK(lu.pivot_rebuilds() == 2);
    CHECK(solve_error(lu, A, v) < 1e-10);
  }
  // A singular matrix is a status, never an abort.
  std::vector<double> zero(v.size(), 0.0);
  CHECK_FALSE(lu.factor(A, symbolic, zero.data()));
  CHECK_FALSE(lu.solve(v.data()));
}

TEST_CASE(
    "sparse LU: after reset() the same pivots reuse their schedule and other pivots rebuild it, "
    "each solving to the bit like a fresh factorization") {
  const CscPattern A = test_pattern(30);
  std::vector<int> levels(30, 0);  // also with column levels: a partial replay afterwards
  for (const int c : {4, 11, 23}) levels[static_cast<std::size_t>(c)] = 1;
  for (const bool with_levels : {false, true}) {
    const SymbolicLu symbolic = with_levels ? SymbolicLu(A, levels) : SymbolicLu(A);
    auto values = [&](double diagonal) {
      std::vector<double> v(static_cast<std::size_t>(A.nnz()));
      for (int c = 0; c < A.n(); ++c)
        for (int k = A.col_ptr()[c]; k < A.col_ptr()[c + 1]; ++k)
          v[k] = A.row_index()[k] == c ? diagonal * (1.0 + 0.01 * c) : 0.5 + 0.01 * k;
      return v;
    };
    auto solution = [&](NumericLu& lu) {
      std::vector<double> x(static_cast<std::size_t>(A.n()));
      for (int i = 0; i < A.n(); ++i) x[static_cast<std::size_t>(i)] = 1.0 + 0.1 * i;
      REQUIRE(lu.solve(x.data()));
      return x;
    };
    NumericLu lu;
    REQUIRE(lu.factor(A, symbolic, values(4.0).data()));
    // Other values with KLU's same pivots (diagonally dominant), and then values whose diagonal
    // is too small to pivot on: each after reset(), against a NumericLu that never saw another K.
    for (const double diagonal : {5.0, 1e-9}) {
      const std::vector<double> v = values(diagonal);
      REQUIRE(dense(A, v).fullPivLu().rank() == A.n());
      lu.reset();
      REQUIRE(lu.factor(A, symbolic, v.data()));
      NumericLu fresh;
      REQUIRE(fresh.factor(A, symbolic, v.data()));
      CHECK(solution(lu) == solution(fresh));
      CHECK(solve_error(lu, A, v) < 1e-10);
      // KLU pivots after every reset(); the schedule is frozen anew only for other pivots.
      CHECK(lu.schedule_builds() == (diagonal == 5.0 ? 1 : 2));
    }
    CHECK(lu.pivot_rebuilds() == 3);
    // A refactorization after the kept schedule (from the first changed column with levels).
    std::vector<double> v = values(5.0);
    for (const int c : {11, 23})
      for (int k = A.col_ptr()[c]; k < A.col_ptr()[c + 1]; ++k)
        v[static_cast<std::size_t>(k)] *= 1.01;
    lu.reset();
    REQUIRE(lu.factor(A, symbolic, values(5.0).data()));
    REQUIRE(lu.factor(A, symbolic, v.data()));
    NumericLu fresh;
    REQUIRE(fresh.factor(A, symbolic, v.data()));
    CHECK(solution(lu) == solution(fresh));
  }
}

namespace {

// Random diagonally dominant values on A; the slot of (row, col) in A.
std::vector<double> random_values(const CscPattern& A, std::mt19937_64& gen) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<double> v(static_cast<std::size_t>(A.nnz()));
  for (int c = 0; c < A.n(); ++c)
    for (int k = A.col_ptr()[c]; k < A.col_ptr()[c + 1]; ++k)
      v[k] = A.row_index()[k] == c ? 4.0 + u(gen) : u(gen);
  return v;
}

int slot_of(const CscPattern& A, int row, int col) {
  for (int k = A.col_ptr()[col]; k < A.col_ptr()[col + 1]; ++k)
    if (A.row_index()[k] == row) return k;
  return -1;
}

}  // namespace

TEST_CASE(
    "sparse LU: a K changed only at its allowed entries is solved by the low-rank update like a "
    "dense LU") {
  const CscPattern A = test_pattern(40);
  const SymbolicLu symbolic(A);
  NumericLu lu;
  // Four entries in four columns, as four chambers' E(t): two diagonal, two off it.
  const std::vector<int> slots{slot_of(A, 3, 3), slot_of(A, 11, 10), slot_of(A, 20, 21),
                               slot_of(A, 30, 30)};
  for (int s : slots) REQUIRE(s >= 0);
  lu.allow_updates(A, slots);
  std::mt19937_64 gen(11);
  std::vector<double> v = random_values(A, gen);
  REQUIRE(lu.factor(A, symbolic, v.data()));
  CHECK_FALSE(lu.last_was_update());
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  for (int trial = 0; trial < 20; ++trial) {
    for (int s : slots) v[static_cast<std::size_t>(s)] += u(gen);  // far from the base: up to ±60
    REQUIRE(lu.factor(A, symbolic, v.data()));
    CHECK(lu.last_was_update());
    CHECK(solve_error(lu, A, v) < 1e-12);
    // Several right-hand sides at once (the shooting tangent's solve), row-major n×3.
    Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> B(A.n(), 3);
    for (int i = 0; i < A.n(); ++i)
      for (int c = 0; c < 3; ++c) B(i, c) = std::sin(1.0 + i + 7.0 * c);
    const Eigen::MatrixXd expected = dense(A, v).partialPivLu().solve(Eigen::MatrixXd(B));
    REQUIRE(lu.solve(B.data(), 3));
    CHECK((Eigen::MatrixXd(B) - expected).cwiseAbs().maxCoeff() <
          1e-12 * expected.cwiseAbs().maxCoeff());
  }
  CHECK(lu.pivot_rebuilds() == 1);
  // An entry outside the allowed ones changes: a full factorization, the new base.
  v[static_cast<std::size_t>(slot_of(A, 5, 5))] += 0.5;
  REQUIRE(lu.factor(A, symbolic, v.data()));
  CHECK_FALSE(lu.last_was_update());
  CHECK(solve_error(lu, A, v) < 1e-13);
  // An allowed entry that makes K nearly singular (cond ~1e11, still regular): the update's
  // small system is then ill-conditioned too, and K is factorized afresh. With all else fixed,
  // det K is affine in one entry: the value that zeros it is found from two.
  const auto s0 = static_cast<std::size_t>(slots[0]);
  const std::vector<double> regular = v;
  REQUIRE(lu.factor(A, symbolic, v.data()));  // the base
  const double d1 = dense(A, v).determinant();
  v[s0] += 1.0;
  const double d2 = dense(A, v).determinant();
  v[s0] += -1.0 - d1 / (d2 - d1) + 1e-11;
  const Eigen::FullPivLU<Eigen::MatrixXd> near(dense(A, v));
  REQUIRE(near.rank() == A.n());
  CHECK(std::fabs(near.determinant()) < 1e-9 * std::fabs(d1));
  REQUIRE(lu.factor(A, symbolic, v.data()));
  CHECK_FALSE(lu.last_was_update());
  // reset() forgets the base: after it, a K changed only at an allowed entry is factorized.
  v = regular;
  REQUIRE(lu.factor(A, symbolic, v.data()));
  lu.reset();
  v[s0] += 0.5;
  REQUIRE(lu.factor(A, symbolic, v.data()));
  CHECK_FALSE(lu.last_was_update());
  CHECK(solve_error(lu, A, v) < 1e-13);
}

TEST_CASE(
    "sparse LU: one allowed entry that makes K nearly singular, and back, is factorized afresh "
    "both times") {
  const CscPattern A = test_pattern(16);
  const SymbolicLu symbolic(A);
  const int slot = slot_of(A, 6, 6);
  NumericLu lu;
  lu.allow_updates(A, {slot});
  std::mt19937_64 gen(23);
  std::vector<double> v = random_values(A, gen);
  const std::vector<double> regular = v;
  REQUIRE(lu.factor(A, symbolic, v.data()));
  const auto s = static_cast<std::size_t>(slot);
  const double d1 = dense(A, v).determinant();  // det K is affine in the entry
  v[s] += 1.0;
  const double d2 = dense(A, v).determinant();
  v[s] += -1.0 - d1 / (d2 - d1) + 1e-11;
  REQUIRE(Eigen::FullPivLU<Eigen::MatrixXd>(dense(A, v)).rank() == A.n());
  REQUIRE(lu.factor(A, symbolic, v.data()));
  CHECK_FALSE(lu.last_was_update());  // S = 1 + W·δ ≈ 1e-11: far from 1
  v = regular;
  REQUIRE(lu.factor(A, symbolic, v.data()));
  CHECK_FALSE(lu.last_was_update());  // from the nearly singular base, S ≈ 1e11
  CHECK(solve_error(lu, A, v) < 1e-13);
}

TEST_CASE(
    "sparse LU: eight allowed entries and ten right-hand sides at once are updated like a dense "
    "LU") {
  const CscPattern A = test_pattern(30);
  const SymbolicLu symbolic(A);
  std::vector<int> slots;
  for (int c = 1; c < 30; c += 4) slots.push_back(slot_of(A, c, c));  // 8 diagonal entries
  REQUIRE(slots.size() == 8);
  NumericLu lu;
  lu.allow_updates(A, slots);
  std::mt19937_64 gen(17);
  std::vector<double> v = random_values(A, gen);
  REQUIRE(lu.factor(A, symbolic, v.data()));
  for (int s : slots) v[static_cast<std::size_t>(s)] *= 2.5;
  REQUIRE(lu.factor(A, symbolic, v.data()));
  CHECK(lu.last_was_update());
  constexpr int m = 10;  // more than the correction's block of 8 columns
  Eigen::Matrix<double, Eigen::Dynamic, m, Eigen::RowMajor> B(A.n(), m);
  for (int i = 0; i < A.n(); ++i)
    for (int c = 0; c < m; ++c) B(i, c) = std::cos(0.3 * i + 1.7 * c);
  const Eigen::MatrixXd expected = dense(A, v).partialPivLu().solve(Eigen::MatrixXd(B));
  REQUIRE(lu.solve(B.data(), m));
  CHECK((Eigen::MatrixXd(B) - expected).cwiseAbs().maxCoeff() <
        1e-12 * expected.cwiseAbs().maxCoeff());
  CHECK(solve_error(lu, A, v) < 1e-12);  // one right-hand side: the generic correction (k > 4)
}

TEST_CASE(
    "sparse LU: entries sharing a column, or more than the update's bound, are never updated") {
  const CscPattern A = test_pattern(20);
  const SymbolicLu symbolic(A);
  std::mt19937_64 gen(5);
  std::vector<double> v = random_values(A, gen);
  std::vector<int> nine_diagonal;  // distinct columns, one more than the bound
  for (int c = 0; c < 18; c += 2) nine_diagonal.push_back(slot_of(A, c, c));
  for (const std::vector<int>& slots :
       {std::vector<int>{slot_of(A, 4, 4), slot_of(A, 5, 4)}, nine_diagonal}) {
    NumericLu lu;
    lu.allow_updates(A, slots);
    REQUIRE(lu.factor(A, symbolic, v.data()));
    for (int s : slots) v[static_cast<std::size_t>(s)] += 0.25;
    REQUIRE(lu.factor(A, symbolic, v.data()));
    CHECK_FALSE(lu.last_was_update());
    CHECK(solve_error(lu, A, v) < 1e-13);
  }
}

TEST_CASE("sparse LU: small systems solved again with one factorization (K⁻¹) match a dense LU") {
  std::mt19937_64 gen(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (const int n : {2, 3, 4, 5, 8, 9, 12, 13, 16, 17}) {  // 17: above the dense-inverse size
    CAPTURE(n);
    const CscPattern A = test_pattern(n);
    const SymbolicLu symbolic(A);
    NumericLu lu;
    std::vector<double> v = random_values(A, gen);
    // Rows scaled over 10 orders of magnitude, as an LPN's (1 for a junction, R ~ 1e5, C ~ 1e-5).
    for (int c = 0; c < n; ++c)
      for (int k = A.col_ptr()[c]; k < A.col_ptr()[c + 1]; ++k)
        v[k] *= std::pow(10.0, (A.row_index()[k] % 5) * 2.5 - 5.0);
    REQUIRE(lu.factor(A, symbolic, v.data()));
    const Eigen::MatrixXd K = dense(A, v);
    for (int solve = 0; solve < 4; ++solve) {  // the 2nd and later use K⁻¹ where n ≤ 16
      Eigen::VectorXd b(n);
      for (int i = 0; i < n; ++i) b[i] = u(gen) * std::pow(10.0, (i % 5) * 2.5 - 5.0);
      Eigen::VectorXd x = b;
      REQUIRE(lu.solve(x.data()));
      const Eigen::VectorXd expected = K.fullPivLu().solve(b);
      CHECK((x - expected).cwiseAbs().maxCoeff() <= 1e-11 * expected.cwiseAbs().maxCoeff());
    }
    // A new factorization forgets the old K⁻¹.
    for (double& x : v) x *= 1.0 + 0.1 * u(gen);
    REQUIRE(lu.factor(A, symbolic, v.data()));
    for (int solve = 0; solve < 3; ++solve) CHECK(solve_error(lu, A, v) < 1e-11);
  }
}

TEST_CASE("sparse LU: the low-rank update on a small system's K⁻¹ matches a dense LU") {
  const CscPattern A = test_pattern(13);  // chamber_elastance_inductor's size
  const SymbolicLu symbolic(A);
  NumericLu lu;
  const std::vector<int> slots{slot_of(A, 4, 4), slot_of(A, 7, 8)};
  for (int s : slots) REQUIRE(s >= 0);
  lu.allow_updates(A, slots);
  std::mt19937_64 gen(17);
  std::vector<double> v = random_values(A, gen);
  REQUIRE(lu.factor(A, symbolic, v.data()));
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 10; ++trial) {
    for (int s : slots) v[static_cast<std::size_t>(s)] += u(gen);
    REQUIRE(lu.factor(A, symbolic, v.data()));
    CHECK(lu.last_was_update());
    for (int solve = 0; solve < 2; ++solve) CHECK(solve_error(lu, A, v) < 1e-12);
  }
}

TEST_CASE(
    "sparse LU: with column levels, a refactorization from the first changed column equals a full "
    "one") {
  const CscPattern A = test_pattern(30);
  std::vector<int> levels(30, 0);
  for (const int c : {3, 9, 17, 25}) levels[c] = 1;  // once per step
  for (const int c : {6, 21}) levels[c] = 2;         // every iterate
  const SymbolicLu symbolic(A, levels);
  REQUIRE(symbolic.partial_replay());
  NumericLu lu;
  std::mt19937_64 gen(23);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  std::vector<double> v = random_values(A, gen);
  const std::vector<double> v0 = v;
  REQUIRE(lu.factor(A, symbolic, v.data()));
  auto change_columns = [&](int at_least_level) {
    for (int c = 0; c < A.n(); ++c)
      if (levels[static_cast<std::size_t>(c)] >= at_least_level)
        for (int k = A.col_ptr()[c]; k < A.col_ptr()[c + 1]; ++k) v[k] += u(gen);
  };
  for (int trial = 0; trial < 12; ++trial) {
    change_columns(trial % 3 == 0 ? 0 : trial % 3);  // all, the level ≥ 1, the level-2 columns
    REQUIRE(lu.factor(A, symbolic, v.data()));
    // The same pivots (KLU's for v0), then every column replayed: column 0 differs from v0.
    NumericLu full;
    REQUIRE(full.factor(A, symbolic, v0.data()));
    REQUIRE(v[0] != v0[0]);
    REQUIRE(full.factor(A, symbolic, v.data()));
    REQUIRE(full.pivot_rebuilds() == 1);
    Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(A.n(), -1.0, 2.0), x = b, y = b;
    REQUIRE(lu.solve(x.data()));
    REQUIRE(full.solve(y.data()));
    CHECK((x - y).cwiseAbs().maxCoeff() == 0.0);  // to the bit
    CHECK(solve_error(lu, A, v) < 1e-12);
  }
  CHECK(lu.pivot_rebuilds() == 1);
}
