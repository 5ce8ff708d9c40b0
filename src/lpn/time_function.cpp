#include "lpn/time_function.hpp"

#include <algorithm>
#include <cmath>

#include "lpn/check.hpp"
#include "lpn/time_wrap.hpp"

namespace kessel::lpn {

TimeFunction::TimeFunction(double value) : value_(value) {}

TimeFunction::TimeFunction(std::vector<double> t, std::vector<double> v)
    : t_(std::move(t)), v_(std::move(v)) {
  KESSEL_CHECK(t_.size() == v_.size() && t_.size() >= 2);
  value_ = v_.front();
  const double h = (t_.back() - t_.front()) / static_cast<double>(t_.size() - 1);
  bool uniform = h > 0.0;
  for (std::size_t k = 0; k < t_.size() && uniform; ++k)
    uniform = std::fabs(t_[k] - (t_.front() + static_cast<double>(k) * h)) <= 0.25 * h;
  inv_spacing_ = uniform ? 1.0 / h : 0.0;
}

// std::lower_bound's answer, the first sample ≥ tau: on a (nearly) uniform grid from the
// guess ⌈(tau − t₀)/h⌉ and a step or two, otherwise by bisection.
std::size_t TimeFunction::first_at_or_after(double tau) const {
  const std::size_t n = t_.size();
  if (inv_spacing_ == 0.0 || !(tau > t_.front()) || !(tau <= t_.back()))
    return static_cast<std::size_t>(std::lower_bound(t_.begin(), t_.end(), tau) - t_.begin());
  auto k = static_cast<std::size_t>(std::ceil((tau - t_.front()) * inv_spacing_));
  k = std::min(k, n - 1);
  while (k > 0 && t_[k - 1] >= tau) --k;
  while (k < n && t_[k] < tau) ++k;
  return k;
}

double TimeFunction::operator()(double t) const {
  if (t_.empty()) return value_;
  const double tau = fmod_period(t, period());
  std::size_t k = first_at_or_after(tau);
  if (k < t_.size() && t_[k] == tau) return v_[k];
  if (k == t_.size()) k = t_.size() - 1;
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
