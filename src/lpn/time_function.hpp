#pragma once
// A block parameter that is either a constant or a periodic piecewise-linear function of time
// given by samples (t_k, v_k), as svZeroDSolver reads `t` + value arrays. Immutable.
#include <vector>

namespace kessel::lpn {

class TimeFunction {
 public:
  TimeFunction() = default;
  explicit TimeFunction(double value);
  // t strictly increasing, same length as v, at least two points; period = t.back() - t.front().
  TimeFunction(std::vector<double> t, std::vector<double> v);

  bool is_constant() const { return t_.empty(); }
  double constant_value() const { return value_; }
  double period() const { return t_.empty() ? 0.0 : t_.back() - t_.front(); }
  // Value at time t, as svZeroDSolver evaluates it: t is wrapped to fmod(t, period) (relative
  // to 0, not t_0), an exact sample time returns its sample, otherwise linear interpolation on
  // the interval that ends at the first sample >= the wrapped time (the first interval when the
  // wrapped time precedes t_0, the last when it follows t_n).
  double operator()(double t) const;
  // The value used in steady mode: the plain average of the samples (svZeroDSolver's rule; not
  // a time average, so a duplicated end point counts twice).
  double mean() const;
  const std::vector<double>& times() const { return t_; }
  const std::vector<double>& values() const { return v_; }

 private:
  std::size_t first_at_or_after(double tau) const;
  double value_ = 0.0;
  std::vector<double> t_, v_;
  double inv_spacing_ = 0.0;  // 1/h where the samples lie within h/4 of a uniform grid, else 0
};

}  // namespace kessel::lpn
