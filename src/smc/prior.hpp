#pragma once
// The prior p(θ) of an SMC run (paper eq. for π_0; appendix C "Initialize").
//
// The sampler needs three things from a prior: a support test (a proposal outside the support is
// rejected without calling the likelihood), the log-density on the support (normalized: the
// log-evidence is log ∫ p(θ) L(θ) dθ, so an unnormalized prior shifts it), and a sampler.
// θ is a contiguous array of dimension() doubles. Implementations are immutable after
// construction and every method is const and thread-safe: the sampler calls them concurrently
// from its OpenMP threads.

#include <Eigen/Core>
#include <string>

#include "smc/rng.hpp"

namespace kessel::smc {

class Prior {
 public:
  virtual ~Prior() = default;

  virtual int dimension() const = 0;
  // True iff p(θ) > 0.
  virtual bool in_support(const double* theta) const = 0;
  // log p(θ); only called where in_support(θ) holds.
  virtual double log_density(const double* theta) const = 0;
  // Writes one draw θ ~ p into theta[0..dimension()).
  virtual void sample(Rng& rng, double* theta) const = 0;
};

// Product of independent uniforms: θ_k ~ U[lower_k, upper_k] (a box, closed on both sides).
// log p = -Σ log(upper_k - lower_k) inside the box.
class UniformBoxPrior final : public Prior {
 public:
  // Aborts (programmer error) unless valid_bounds() holds; validate user input with it first.
  UniformBoxPrior(Eigen::VectorXd lower, Eigen::VectorXd upper);

  // True iff lower and upper have the same non-zero size, are finite and lower_k < upper_k.
  // Otherwise writes which entry breaks which rule to *why (if non-null).
  static bool valid_bounds(const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
                           std::string* why);

  int dimension() const override { return static_cast<int>(lower_.size()); }
  bool in_support(const double* theta) const override;
  double log_density(const double* theta) const override;
  void sample(Rng& rng, double* theta) const override;

  const Eigen::VectorXd& lower() const { return lower_; }
  const Eigen::VectorXd& upper() const { return upper_; }

 private:
  Eigen::VectorXd lower_;
  Eigen::VectorXd upper_;
  double log_density_;  // -Σ log(upper_k - lower_k)
};

}  // namespace kessel::smc
