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
#include <limits>
#include <string>
#include <vector>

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

// One marginal of an IndependentPrior: θ_k's own prior, one of
//   kUniform          U[lower, upper], both bounds finite;
//                     log p = -log(upper - lower).
//   kNormal           N(mean, sd²) on the whole line (lower and upper are ignored);
//                     log p = -log sd - ½ log 2π - z²/2, z = (θ - mean)/sd.
//   kTruncatedNormal  N(mean, sd²) restricted to [lower, upper], at most one side infinite
//                     (e.g. [0, +∞) for a positive quantity);
//                     log p = -log sd - ½ log 2π - z²/2 - log Z, Z = Φ(b) - Φ(a),
//                     a = (lower - mean)/sd, b = (upper - mean)/sd.
// Fields a type does not use are ignored. Supports are closed. A plain value, built with the
// factories below and checked with valid() before it reaches IndependentPrior.
struct Marginal {
  enum class Type { kUniform, kNormal, kTruncatedNormal };

  Type type = Type::kUniform;
  double lower = -std::numeric_limits<double>::infinity();  // uniform, truncated: the support
  double upper = std::numeric_limits<double>::infinity();
  double mean = 0.0;  // normal, truncated normal (before truncation)
  double sd = 1.0;

  static Marginal uniform(double lower, double upper);
  static Marginal normal(double mean, double sd);
  static Marginal truncated_normal(double mean, double sd, double lower, double upper);

  // True iff the numbers make a proper density: mean and sd finite, sd > 0 (normals); no NaN
  // bound and lower < upper (uniform, truncated); both bounds finite (uniform), at least one
  // finite (truncated: with none it is a normal); and for a truncated normal a support that
  // holds Z = Φ(b) - Φ(a) > 1e-300 (below that log Z and the sampler lose all accuracy).
  // Otherwise writes the marginal and the rule it breaks to *why (if non-null).
  bool valid(std::string* why) const;

  // The closed support [support_lower(), support_upper()]: ±∞ for a normal.
  double support_lower() const;
  double support_upper() const;
};

// Product of independent one-dimensional marginals: p(θ) = Π_k p_k(θ_k), normalized.
//
// log_density(θ) = c_U + Σ_{k not uniform} (c_k - z_k²/2), summed in k order, where
// c_U = -Σ_{k uniform} log(upper_k - lower_k) is computed exactly as UniformBoxPrior does and
// c_k = -log sd_k - ½ log 2π (- log Z_k if truncated) is precomputed. So an all-uniform
// IndependentPrior is bit-identical to the UniformBoxPrior of the same bounds: same log_density,
// same in_support, and sample() consumes the Rng the same way and writes the same θ.
//
// sample() draws one boost::random::uniform_01 variate u per component, in k order, and maps it
// through the marginal's inverse CDF: lower + (upper - lower) u for a uniform, and
// θ = mean + sd Φ⁻¹(Φ(a) + u (Φ(b) - Φ(a))) for a (truncated) normal (a = -∞, b = +∞ for a
// normal), evaluated in whichever tail keeps it accurate, so a truncation far in the tail
// (e.g. [8, 9] standard deviations) samples correctly. Draws always lie in the support.
//
// in_support(θ) is true iff every θ_k is finite and in its closed support (NaN and ±∞ are
// outside: the density there is 0). Immutable; every method is const and thread-safe.
class IndependentPrior final : public Prior {
 public:
  // Aborts (programmer error) unless valid_marginals() holds; validate user input with it first.
  explicit IndependentPrior(std::vector<Marginal> marginals);

  // True iff marginals is non-empty and every marginal is valid(). Otherwise writes which entry
  // breaks which rule to *why (if non-null).
  static bool valid_marginals(const std::vector<Marginal>& marginals, std::string* why);

  int dimension() const override { return static_cast<int>(marginals_.size()); }
  bool in_support(const double* theta) const override;
  double log_density(const double* theta) const override;
  void sample(Rng& rng, double* theta) const override;

  const std::vector<Marginal>& marginals() const { return marginals_; }

 private:
  // Per-marginal constants, precomputed so that the methods only read.
  struct Component {
    Marginal::Type type;
    double lower, upper;  // the support, an infinite side replaced by ∓DBL_MAX (excludes ±∞)
    double mean, sd;      // normals only
    double log_norm;      // c_k = -log sd - ½ log 2π - log Z (normals only)
    // Inverse-CDF sampling on the standardized support [a, b], each term accurate in its tail.
    double cdf_lower;  // Φ(a)
    double sf_upper;   // 1 - Φ(b)
    double mass;       // Z = Φ(b) - Φ(a)
  };

  std::vector<Marginal> marginals_;
  std::vector<Component> components_;
  double uniform_log_density_;  // c_U = -Σ_{k uniform} log(upper_k - lower_k)
};

}  // namespace kessel::smc
