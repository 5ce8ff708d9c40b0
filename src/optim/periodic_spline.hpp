#pragma once
// Periodic cubic spline interpolation (paper section 3.1: "fitting a periodic cubic spline to y,
// taking its derivative, and resampling"): the C² piecewise cubic s with s(t_k) = v_k and
// s(t + T) = s(t), s', s'' continuous across t_0 + T. Knots t_0 < … < t_{n−1} < t_0 + T,
// n ≥ 3, any spacing. The knots' cyclic tridiagonal system (moments M_k = s''(t_k)) is
// factored once in the constructor (Sherman–Morrison on the Thomas algorithm, O(n)); each
// series costs O(n) to fit and O(log n) per evaluation. Immutable, thread-safe.
#include <vector>

namespace kessel::optim {

class PeriodicSpline {
 public:
  PeriodicSpline(std::vector<double> knots, double period);

  int num_knots() const { return static_cast<int>(t_.size()); }
  // For one series v (size num_knots()): s and s' at each point of `at` (any real times).
  // value_out or derivative_out may be null.
  void resample(const double* v, const std::vector<double>& at, double* value_out,
                double* derivative_out) const;

 private:
  void moments(const double* v, double* M) const;  // s'' at the knots
  std::vector<double> t_, h_;  // h_k = t_{k+1} − t_k (cyclic, h_{n−1} = t_0 + T − t_{n−1})
  double period_;
  // Thomas factors of the modified tridiagonal system, and its solution for the correction.
  std::vector<double> lower_, diag_, upper_, z_;
  double gamma_ = 0.0, corner_ = 0.0;
};

}  // namespace kessel::optim
