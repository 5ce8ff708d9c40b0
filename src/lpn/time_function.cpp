#include "lpn/time_function.hpp"

#include <algorithm>
#include <cmath>

#include "lpn/check.hpp"

namespace kessel::lpn {

TimeFunction::TimeFunction(double value) : value_(value) {}

TimeFunction::TimeFunction(std::vector<double> t, std::vector<double> v)
    : t_(std::move(t)), v_(std::move(v)) {
  KESSEL_CHECK(t_.size() == v_.size() && t_.size() >= 2);
  value_ = v_.front();
}

double TimeFunction::operator()(double t) const {
  if (t_.empty()) return value_;
  const double tau = std::fmod(t, period());
  auto it = std::lower_bound(t_.begin(), t_.end(), tau);
  if (it != t_.end() && *it == tau) return v_[static_cast<std::size_t>(it - t_.begin())];
  std::size_t k = it == t_.end() ? t_.size() - 1 : static_cast<std::size_t>(it - t_.begin());
  if (k == 0) k = 1;
  const std::size_t m = k - 1;
  return v_[m] + (v_[k] - v_[m]) / (t_[k] - t_[m]) * (tau - t_[m]);
}

double TimeFunction::mean() const {
  if (t_.empty()) return value_;
  double sum = 0.0;
  for (double v : v_) sum += v;
  return sum / static_cast<double>(v_.size());
}

}  // namespace kessel::lpn
