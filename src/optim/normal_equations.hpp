#pragma once
// Normal equations A = JᵀJ, g = Jᵀr of a sparse least-squares problem, and the damped solve
// (A + λ·M) δ = g of a Levenberg–Marquardt step (paper appendix B.1, eq. B.1).
//
// Structure: parameters that never share a residual row are independent, so the columns split
// into groups (connected components of the graph "appear in the same row"), A is block
// diagonal over the groups, and each block is stored and factored densely. A group keeps its
// columns in increasing global order. For an LPN the groups are the elements (4 parameters of
// a BloodVessel, 3n of a BloodVesselJunction), so a step costs O(n) instead of O(n³).
// The grouping is computed once from the pattern; accumulate() only writes values.
//
// Cholesky semantics (CholeskyMode):
//   kEigenLlt — exactly what Eigen::LLT<MatrixXd> does on the whole matrix, which is what
//     svZeroDSolver's calibrator uses: the unblocked in-place left-looking factorization stops
//     at the first non-positive pivot (in global column order) and leaves that column and all
//     later ones unfactored; the triangular solves skip every row whose running right-hand
//     side is exactly 0 and divide by whatever the diagonal holds otherwise. So a parameter
//     with zero gradient gets δ = 0 exactly, which the steadyFlow_calibration case relies on
//     (C and L have zero columns). Same result as Eigen whenever the factorization succeeds,
//     and also after a failure for n < 32; for n ≥ 32 Eigen switches to a blocked variant
//     whose unfactored entries after a failure differ (its result there is arbitrary anyway).
//   kFixZeroColumns — a column whose damped diagonal is 0 (it carries no information) gets
//     δ = 0; any other non-positive pivot is reported as kNotPositiveDefinite.
// Columns flagged in `fixed` get δ = 0 in both modes (active bounds).
//
// Not thread-safe: one instance per solver run.
#include <vector>

#include "optim/least_squares.hpp"

namespace kessel::optim {

enum class CholeskyMode { kEigenLlt, kFixZeroColumns };
enum class SolveStatus { kOk, kEigenLltPivotFailure, kNotPositiveDefinite };

class NormalEquations {
 public:
  explicit NormalEquations(const SparsityPattern& pattern);

  int num_parameters() const { return n_; }
  int num_groups() const { return static_cast<int>(group_size_.size()); }
  int group_size(int g) const { return group_size_[g]; }
  int largest_group() const;

  // A = JᵀJ and g = Jᵀr for Jacobian values in pattern order.
  void accumulate(const double* jacobian, const double* residuals);
  const std::vector<double>& gradient() const { return gradient_; }
  // A_jj.
  double diagonal(int col) const { return jtj_[diag_slot_[col]]; }
  // A·v for a vector of parameters (used for predicted decrease); out has size n.
  void multiply(const double* v, double* out) const;

  // Solves (A + λ·M) δ = rhs with M = diag(A) if damping_diagonal is null, else
  // M = diag(damping_diagonal); fixed (may be null) marks columns held at δ = 0.
  // delta has size n. kEigenLltPivotFailure is informational (δ is still what Eigen returns).
  SolveStatus solve(double lambda, const double* damping_diagonal, const char* fixed,
                    CholeskyMode mode, const double* rhs, double* delta);

 private:
  int n_ = 0;
  std::vector<int> row_start_, col_;            // the pattern
  std::vector<int> group_of_, local_of_;        // per column
  std::vector<int> group_size_, group_offset_;  // per group: m, start of its m×m block
  std::vector<int> group_first_col_;            // per group: start in cols_by_group_
  std::vector<int> cols_by_group_;              // global columns, grouped, increasing
  std::vector<int> diag_slot_;                  // per column: index of A_jj in jtj_
  std::vector<double> jtj_, factor_, gradient_, work_;
};

}  // namespace kessel::optim
