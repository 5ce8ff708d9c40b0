#pragma once
// The map θ ↦ the model's parameter vector of a calibration (paper section 3.2.1, generalized):
// each θ_k moves one named element parameter of one or several blocks (tied: one θ for all),
// through a transform known by name:
//   identity   value = θ
//   log        value = e^θ
//   log_scale  value = file value · e^θ
// The element parameter "Rp+Rd" of an RCR is the paper's total resistance: the transform gives
// Rp + Rd, and the ratio Rd/Rp and the time constant τ = Rd·C stay at the file's values (the
// default problem, θ = ln(Rp + Rd) per outlet). Immutable and thread-safe after construction.
#include <string>
#include <vector>

#include "lpn/model.hpp"

namespace kessel::app {

// One transform: the parameter value from θ and back, given the file's value.
class Transform {
 public:
  virtual ~Transform() = default;
  virtual double value(double theta, double file) const = 0;
  virtual double theta(double value, double file) const = 0;
  // value / file (the factor a total resistance scales Rp and Rd by).
  virtual double scale(double theta, double file) const { return value(theta, file) / file; }
  // True when every θ gives a value > 0.
  virtual bool positive() const = 0;
};

// "identity", "log" or "log_scale"; nullptr for any other name.
const Transform* find_transform(const std::string& name);
// The names find_transform knows, for messages.
const char* transform_names();

// One calibrated θ_k as the config states it (already checked against the model).
struct ParameterTarget {
  std::vector<int> indices;       // the parameter-vector entry moved in each block (Rp for "Rp+Rd")
  bool total_resistance = false;  // "Rp+Rd": indices are Rp; C and Rd follow (header)
  std::vector<int> C, Rd;         // total_resistance only: the blocks' C and Rd entries
  const Transform* transform = nullptr;
};

class ParameterMap {
 public:
  ParameterMap(const lpn::Model& model, std::vector<ParameterTarget> targets);

  int dimension() const { return static_cast<int>(targets_.size()); }
  // Writes θ's values into params (a copy of the model's defaults, or a vector holding them).
  void apply(const double* theta, std::vector<double>& params) const;
  // θ at the model file's values.
  std::vector<double> file_theta() const;
  // θ at the values of another model (e.g. the one that made synthetic data), its parameters
  // found by name; the first block of each tied group decides. False (and the name that is
  // missing in *missing) if it lacks one.
  bool theta_in(const lpn::Model& other, std::vector<double>& theta, std::string* missing) const;
  // Every parameter-vector entry that apply() writes, ascending.
  std::vector<int> written() const;

 private:
  const lpn::Model& model_;
  std::vector<ParameterTarget> targets_;
};

}  // namespace kessel::app
