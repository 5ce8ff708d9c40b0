#include "smc/weights.hpp"

#include <cmath>
#include <limits>

namespace kessel::smc {

namespace {
constexpr double kMinusInf = -std::numeric_limits<double>::infinity();
}

double log_sum_exp(const Eigen::Ref<const Eigen::VectorXd>& x) {
  double m = kMinusInf;
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    if (x[i] > m) m = x[i];  // NaN never compares greater
  }
  if (m == kMinusInf) return kMinusInf;
  if (std::isinf(m)) return m;  // +∞
  double s = 0.0;
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    if (x[i] > kMinusInf) s += std::exp(x[i] - m);
  }
  return m + std::log(s);
}

double normalize_log_weights(const Eigen::Ref<const Eigen::VectorXd>& log_w,
                             Eigen::Ref<Eigen::VectorXd> W) {
  const Eigen::Index n = log_w.size();
  double m = kMinusInf;
  bool equal = true;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (log_w[i] > m) m = log_w[i];
    equal = equal && log_w[i] == log_w[0];
  }
  if (!(m > kMinusInf) || std::isinf(m)) {
    W.setZero();
    return m > kMinusInf ? m : kMinusInf;
  }
  if (equal) {  // e.g. after resampling: no exp needed
    W.setConstant(1.0 / static_cast<double>(n));
    return m + std::log(static_cast<double>(n));
  }
  double s = 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    W[i] = log_w[i] > kMinusInf ? std::exp(log_w[i] - m) : 0.0;
    s += W[i];
  }
  W /= s;
  return m + std::log(s);
}

double effective_sample_size(const Eigen::Ref<const Eigen::VectorXd>& W) {
  double s1 = 0.0;
  double s2 = 0.0;
  for (Eigen::Index i = 0; i < W.size(); ++i) {
    s1 += W[i];
    s2 += W[i] * W[i];
  }
  return s2 > 0.0 ? s1 * s1 / s2 : 0.0;
}

double effective_sample_size_log(const Eigen::Ref<const Eigen::VectorXd>& log_w) {
  Eigen::VectorXd W(log_w.size());
  normalize_log_weights(log_w, W);
  return effective_sample_size(W);
}

}  // namespace kessel::smc
