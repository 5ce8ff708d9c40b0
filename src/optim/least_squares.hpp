#pragma once
// The problem interface of kessel::optim: a residual vector r(x) ∈ ℝᵐ of n parameters with a
// sparse Jacobian J = ∂r/∂x whose pattern is fixed for the problem's lifetime, minimized in the
// least-squares sense, S(x) = Σᵢ rᵢ(x)² (the paper's eq. 11; note: no factor ½).
// A problem is used through const& and keeps no mutable state: evaluate() writes only into the
// buffers it is given, so one problem may serve several solvers on different threads.
#include <string>
#include <vector>

namespace kessel::optim {

// Compressed sparse rows: the columns of row i are col[row_start[i] .. row_start[i+1]),
// strictly increasing. Values of J are passed as one array in this order (size nnz()).
struct SparsityPattern {
  int rows = 0;
  int cols = 0;
  std::vector<int> row_start{0};
  std::vector<int> col;

  int nnz() const { return static_cast<int>(col.size()); }
  // True iff the arrays are consistent (sizes, bounds, increasing columns); else writes why.
  bool validate(std::string* why) const;
};

class LeastSquaresProblem {
 public:
  virtual ~LeastSquaresProblem() = default;
  virtual const SparsityPattern& jacobian_pattern() const = 0;
  int num_residuals() const { return jacobian_pattern().rows; }
  int num_parameters() const { return jacobian_pattern().cols; }
  // r(x) into residuals[rows]; when jacobian != nullptr also J(x) into jacobian[nnz] in pattern
  // order. Returns false if the values cannot be computed; non-finite values need not be
  // reported here (the solver checks them).
  virtual bool evaluate(const double* x, double* residuals, double* jacobian) const = 0;
};

}  // namespace kessel::optim
