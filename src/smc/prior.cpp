#include "smc/prior.hpp"

#include <algorithm>
#include <boost/math/quadrature/gauss.hpp>
#include <boost/math/special_functions/erf.hpp>
#include <boost/random/uniform_01.hpp>
#include <cmath>
#include <limits>
#include <sstream>
#include <utility>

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

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kSqrt2 = 1.41421356237309504880;
constexpr double kHalfLog2Pi = 0.91893853320467274178;  // ½ log 2π

// Errors become IEEE values (erfc_inv(0) = +∞) instead of exceptions: sample() runs inside the
// sampler's OpenMP regions, and the arguments below keep every result finite anyway.
using QuietPolicy = boost::math::policies::policy<
    boost::math::policies::domain_error<boost::math::policies::ignore_error>,
    boost::math::policies::pole_error<boost::math::policies::ignore_error>,
    boost::math::policies::overflow_error<boost::math::policies::ignore_error>,
    boost::math::policies::underflow_error<boost::math::policies::ignore_error>,
    boost::math::policies::denorm_error<boost::math::policies::ignore_error>,
    boost::math::policies::evaluation_error<boost::math::policies::ignore_error>>;

double normal_pdf(double x) { return std::exp(-0.5 * x * x - kHalfLog2Pi); }
// Φ(x) and 1 - Φ(x) through erfc, each accurate (relative) where it is small.
double normal_cdf(double x) { return 0.5 * std::erfc(-x / kSqrt2); }
double normal_sf(double x) { return 0.5 * std::erfc(x / kSqrt2); }

// Z = Φ(b) - Φ(a) for a < b, to a few ulps wherever the support lies.
double standard_mass(double a, double b) {
  // a ≤ 0 ≤ b: the two halves have opposite signs, so nothing cancels.
  if (a <= 0.0 && b >= 0.0) return 0.5 * (std::erf(b / kSqrt2) - std::erf(a / kSqrt2));
  // One side of the mean: subtract the tail areas away from the mean (1 - Φ would cancel to 0
  // far in the upper tail).
  const double near = a > 0.0 ? a : -b;  // the bound nearer the mean, as a distance
  const double w = b - a;
  if (near * w + 0.5 * w * w >= 1.0) {
    return a > 0.0 ? normal_sf(a) - normal_sf(b) : normal_cdf(b) - normal_cdf(a);
  }
  // The density falls by less than a factor e across [a, b]: the tail areas nearly cancel (by
  // 1/(near·w), e.g. 10⁸ on [8, 8 + 1e-9], where the difference loses 7 digits), while φ is
  // smooth enough there for 20-point Gauss–Legendre to integrate it to rounding.
  return boost::math::quadrature::gauss<double, 20>::integrate(normal_pdf, a, b);
}

constexpr double kMinMass = 1e-300;

const char* type_name(Marginal::Type type) {
  switch (type) {
    case Marginal::Type::kUniform:
      return "uniform";
    case Marginal::Type::kNormal:
      return "normal";
    case Marginal::Type::kTruncatedNormal:
      return "truncated_normal";
  }
  return "unknown";
}

}  // namespace

Marginal Marginal::uniform(double lower, double upper) {
  Marginal m;
  m.type = Type::kUniform;
  m.lower = lower;
  m.upper = upper;
  return m;
}

Marginal Marginal::normal(double mean, double sd) {
  Marginal m;
  m.type = Type::kNormal;
  m.mean = mean;
  m.sd = sd;
  return m;
}

Marginal Marginal::truncated_normal(double mean, double sd, double lower, double upper) {
  Marginal m;
  m.type = Type::kTruncatedNormal;
  m.mean = mean;
  m.sd = sd;
  m.lower = lower;
  m.upper = upper;
  return m;
}

bool Marginal::valid(std::string* why) const {
  std::ostringstream rule;
  const bool uniform_type = type == Type::kUniform;
  const bool normal_type = type == Type::kNormal || type == Type::kTruncatedNormal;
  const bool bounded = uniform_type || type == Type::kTruncatedNormal;
  if (!uniform_type && !normal_type) {
    rule << "the type must be uniform, normal or truncated_normal";
  } else if (normal_type && !std::isfinite(mean)) {
    rule << "mean must be finite";
  } else if (normal_type && !(std::isfinite(sd) && sd > 0.0)) {
    rule << "sd must be finite and > 0";
  } else if (bounded && (std::isnan(lower) || std::isnan(upper))) {
    rule << "the bounds must not be NaN";
  } else if (uniform_type && !(std::isfinite(lower) && std::isfinite(upper))) {
    rule << "a uniform's bounds must be finite";
  } else if (bounded && !(lower < upper)) {
    rule << "the bounds must satisfy lower < upper";
  } else if (type == Type::kTruncatedNormal && !std::isfinite(lower) && !std::isfinite(upper)) {
    rule << "a truncated normal needs at least one finite bound (else use normal)";
  } else if (type == Type::kTruncatedNormal) {
    const double z = standard_mass((lower - mean) / sd, (upper - mean) / sd);
    if (!(z > kMinMass)) {
      rule << "the support holds mass Phi(b) - Phi(a) = " << z
           << " after standardizing; it must exceed " << kMinMass;
    }
  }
  const std::string text = rule.str();
  if (text.empty()) return true;
  if (why != nullptr) {
    std::ostringstream msg;
    msg << type_name(type) << "(";
    if (normal_type) msg << "mean = " << mean << ", sd = " << sd << (bounded ? ", " : "");
    if (bounded) msg << "[" << lower << ", " << upper << "]";
    msg << "): " << text;
    *why = msg.str();
  }
  return false;
}

double Marginal::support_lower() const { return type == Type::kNormal ? -kInf : lower; }
double Marginal::support_upper() const { return type == Type::kNormal ? kInf : upper; }

bool IndependentPrior::valid_marginals(const std::vector<Marginal>& marginals, std::string* why) {
  if (marginals.empty()) {
    if (why != nullptr) *why = "IndependentPrior: there must be at least one marginal";
    return false;
  }
  for (std::size_t k = 0; k < marginals.size(); ++k) {
    std::string rule;
    if (!marginals[k].valid(&rule)) {
      if (why != nullptr) *why = "IndependentPrior: marginals[" + std::to_string(k) + "] = " + rule;
      return false;
    }
  }
  return true;
}

IndependentPrior::IndependentPrior(std::vector<Marginal> marginals)
    : marginals_(std::move(marginals)) {
  std::string why;
  KESSEL_SMC_CHECK(valid_marginals(marginals_, &why), why.c_str());
  // c_U is UniformBoxPrior's Eigen expression over the uniform components in k order, on
  // (aligned) VectorXd like its members since the vectorized sum's order depends on alignment:
  // an all-uniform prior then gives the identical double.
  std::vector<double> uniform_lower, uniform_upper;
  components_.reserve(marginals_.size());
  for (const Marginal& m : marginals_) {
    Component c{};
    c.type = m.type;
    c.lower = std::max(m.support_lower(), -std::numeric_limits<double>::max());
    c.upper = std::min(m.support_upper(), std::numeric_limits<double>::max());
    if (m.type == Marginal::Type::kUniform) {
      uniform_lower.push_back(m.lower);
      uniform_upper.push_back(m.upper);
    } else {
      c.mean = m.mean;
      c.sd = m.sd;
      const double a = (m.support_lower() - m.mean) / m.sd;
      const double b = (m.support_upper() - m.mean) / m.sd;
      c.cdf_lower = normal_cdf(a);
      c.sf_upper = normal_sf(b);
      c.mass = standard_mass(a, b);
      c.log_norm = -std::log(m.sd) - kHalfLog2Pi;
      if (m.type == Marginal::Type::kTruncatedNormal) c.log_norm -= std::log(c.mass);
    }
    components_.push_back(c);
  }
  const Eigen::Index n_uniform = static_cast<Eigen::Index>(uniform_lower.size());
  const Eigen::VectorXd lower = Eigen::Map<const Eigen::VectorXd>(uniform_lower.data(), n_uniform);
  const Eigen::VectorXd upper = Eigen::Map<const Eigen::VectorXd>(uniform_upper.data(), n_uniform);
  uniform_log_density_ = -(upper - lower).array().log().sum();
}

bool IndependentPrior::in_support(const double* theta) const {
  bool inside = true;
  // Branch-free over k; a NaN coordinate is outside, and so is ±∞ (bounds are at most DBL_MAX).
  for (std::size_t k = 0; k < components_.size(); ++k) {
    inside &= theta[k] >= components_[k].lower;
    inside &= theta[k] <= components_[k].upper;
  }
  return inside;
}

double IndependentPrior::log_density(const double* theta) const {
  double lp = uniform_log_density_;
  for (std::size_t k = 0; k < components_.size(); ++k) {
    const Component& c = components_[k];
    if (c.type == Marginal::Type::kUniform) continue;
    const double z = (theta[k] - c.mean) / c.sd;
    lp += c.log_norm - 0.5 * z * z;
  }
  return lp;
}

void IndependentPrior::sample(Rng& rng, double* theta) const {
  boost::random::uniform_01<double> unit;
  for (std::size_t k = 0; k < components_.size(); ++k) {
    const Component& c = components_[k];
    if (c.type == Marginal::Type::kUniform) {
      theta[k] = c.lower + (c.upper - c.lower) * unit(rng);
      continue;
    }
    // uniform_01 over this 64-bit engine returns multiples of 2⁻⁶⁴; u = 0 stands for [0, 2⁻⁶⁴)
    // and takes its midpoint, so that an infinite lower side never yields -∞.
    const double u = std::max(unit(rng), 0x1p-65);
    // x = Φ⁻¹(p), p = Φ(a) + u Z. Φ⁻¹(p) = -√2 erfc⁻¹(2p) is accurate only where p is small, so
    // above ½ the upper tail is inverted by symmetry, x = √2 erfc⁻¹(2q) with q = 1 - p formed as
    // (1 - Φ(b)) + (1 - u) Z: a support far in the upper tail, where Φ(a) rounds to 1 and p
    // carries no information, samples from accurate small numbers.
    const double p = c.cdf_lower + u * c.mass;
    const double x = p <= 0.5
                         ? -kSqrt2 * boost::math::erfc_inv(2.0 * p, QuietPolicy())
                         : kSqrt2 * boost::math::erfc_inv(2.0 * (c.sf_upper + (1.0 - u) * c.mass),
                                                          QuietPolicy());
    // Rounding in Φ, Φ⁻¹ or mean + sd x can step just past a bound; the support is closed.
    theta[k] = std::clamp(c.mean + c.sd * x, c.lower, c.upper);
  }
}

}  // namespace kessel::smc
