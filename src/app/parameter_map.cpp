#include "app/parameter_map.hpp"

#include <algorithm>
#include <cmath>

#include "lpn/check.hpp"

namespace kessel::app {

namespace {

class Identity final : public Transform {
 public:
  double value(double theta, double /*file*/) const override { return theta; }
  double theta(double value, double /*file*/) const override { return value; }
  bool positive() const override { return false; }
};

class Log final : public Transform {
 public:
  double value(double theta, double /*file*/) const override { return std::exp(theta); }
  double theta(double value, double /*file*/) const override { return std::log(value); }
  bool positive() const override { return true; }
};

class LogScale final : public Transform {
 public:
  double value(double theta, double file) const override { return file * std::exp(theta); }
  double theta(double value, double file) const override { return std::log(value / file); }
  double scale(double theta, double /*file*/) const override { return std::exp(theta); }
  bool positive() const override { return true; }
};

// Rp + Rd of the RCR whose Rp and Rd entries are at rp and rd in a parameter vector.
double total(const std::vector<double>& p, int rp, int rd) {
  return p[static_cast<std::size_t>(rp)] + p[static_cast<std::size_t>(rd)];
}

}  // namespace

const Transform* find_transform(const std::string& name) {
  static const Identity identity;
  static const Log log;
  static const LogScale log_scale;
  if (name == "identity") return &identity;
  if (name == "log") return &log;
  if (name == "log_scale") return &log_scale;
  return nullptr;
}

const char* transform_names() { return "\"identity\", \"log\" or \"log_scale\""; }

ParameterMap::ParameterMap(const lpn::Model& model, std::vector<ParameterTarget> targets)
    : model_(model), targets_(std::move(targets)) {
  for (const auto& t : targets_)
    KESSEL_CHECK(t.transform != nullptr && !t.indices.empty() &&
                 (!t.total_resistance ||
                  (t.C.size() == t.indices.size() && t.Rd.size() == t.indices.size())));
}

// Section 3.2.1 for "Rp+Rd": Rp and Rd scaled alike, C = τ/Rd with τ = Rd·C at the file's values.
void ParameterMap::apply(const double* theta, std::vector<double>& params) const {
  const auto& file = model_.default_parameters();
  for (std::size_t k = 0; k < targets_.size(); ++k) {
    const ParameterTarget& t = targets_[k];
    for (std::size_t b = 0; b < t.indices.size(); ++b) {
      const auto i = static_cast<std::size_t>(t.indices[b]);
      if (!t.total_resistance) {
        params[i] = t.transform->value(theta[k], file[i]);
        continue;
      }
      const auto c = static_cast<std::size_t>(t.C[b]), rd = static_cast<std::size_t>(t.Rd[b]);
      const double Rp0 = file[i], Rd0 = file[rd], tau = Rd0 * file[c];
      const double scale = t.transform->scale(theta[k], Rp0 + Rd0);
      const double Rd = Rd0 * scale;
      params[i] = Rp0 * scale;
      params[c] = Rd > 0.0 ? tau / Rd : file[c];
      params[rd] = Rd;
    }
  }
}

std::vector<double> ParameterMap::file_theta() const {
  std::vector<double> theta;
  const bool found = theta_in(model_, theta, nullptr);
  KESSEL_CHECK(found);
  return theta;
}

bool ParameterMap::theta_in(const lpn::Model& other, std::vector<double>& theta,
                            std::string* missing) const {
  const auto& names = model_.parameter_names();
  const auto& file = model_.default_parameters();
  const auto& other_names = other.parameter_names();
  const auto value_in_other = [&](int i, double* v) {
    const auto it =
        std::find(other_names.begin(), other_names.end(), names[static_cast<std::size_t>(i)]);
    if (it == other_names.end()) {
      if (missing != nullptr) *missing = names[static_cast<std::size_t>(i)];
      return false;
    }
    *v = other.default_parameters()[static_cast<std::size_t>(it - other_names.begin())];
    return true;
  };
  theta.clear();
  for (const ParameterTarget& t : targets_) {
    const int i = t.indices[0];
    double v = 0.0;
    if (!value_in_other(i, &v)) return false;
    double f = file[static_cast<std::size_t>(i)];
    if (t.total_resistance) {
      double rd = 0.0;
      if (!value_in_other(t.Rd[0], &rd)) return false;
      v += rd;
      f = total(file, i, t.Rd[0]);
    }
    theta.push_back(t.transform->theta(v, f));
  }
  return true;
}

std::vector<int> ParameterMap::written() const {
  std::vector<int> out;
  for (const auto& t : targets_) {
    out.insert(out.end(), t.indices.begin(), t.indices.end());
    out.insert(out.end(), t.C.begin(), t.C.end());
    out.insert(out.end(), t.Rd.begin(), t.Rd.end());
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace kessel::app
