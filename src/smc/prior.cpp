#include "smc/prior.hpp"

#include <boost/random/uniform_01.hpp>
#include <cmath>
#include <sstream>

#include "smc/check.hpp"

namespace kessel::smc {

UniformBoxPrior::UniformBoxPrior(Eigen::VectorXd lower, Eigen::VectorXd upper)
    : lower_(std::move(lower)), upper_(std::move(upper)) {
  std::string why;
  KESSEL_SMC_CHECK(valid_bounds(lower_, upper_, &why), why.c_str());
  log_density_ = -(upper_ - lower_).array().log().sum();
}

bool UniformBoxPrior::valid_bounds(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
                                   std::string* why) {
  std::ostringstream msg;
  if (lower.size() == 0 || lower.size() != upper.size()) {
    msg << "UniformBoxPrior: lower has " << lower.size() << " entries and upper " << upper.size()
        << "; they must have the same, non-zero size";
  } else {
    for (Eigen::Index k = 0; k < lower.size(); ++k) {
      if (!std::isfinite(lower[k]) || !std::isfinite(upper[k]) || !(lower[k] < upper[k])) {
        msg << "UniformBoxPrior: bounds[" << k << "] = [" << lower[k] << ", " << upper[k]
            << "] must be finite with lower < upper";
        break;
      }
    }
  }
  const std::string text = msg.str();
  if (why != nullptr && !text.empty()) *why = text;
  return text.empty();
}

bool UniformBoxPrior::in_support(const double* theta) const {
  const Eigen::Index d = lower_.size();
  const double* lo = lower_.data();
  const double* hi = upper_.data();
  bool inside = true;
  // Branch-free over k; written so that a NaN coordinate is outside.
  for (Eigen::Index k = 0; k < d; ++k) inside &= (theta[k] >= lo[k]) & (theta[k] <= hi[k]);
  return inside;
}

double UniformBoxPrior::log_density(const double* /*theta*/) const { return log_density_; }

void UniformBoxPrior::sample(Rng& rng, double* theta) const {
  boost::random::uniform_01<double> unit;
  const Eigen::Index d = lower_.size();
  for (Eigen::Index k = 0; k < d; ++k) theta[k] = lower_[k] + (upper_[k] - lower_[k]) * unit(rng);
}

}  // namespace kessel::smc
