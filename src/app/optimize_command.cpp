#include "app/optimize_command.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <limits>
#include <optional>
#include <set>

#include "app/cli.hpp"
#include "app/help.hpp"
#include "app/lpn_least_squares.hpp"
#include "io/memory_limit.hpp"
#include "io/csv_output.hpp"
#include "io/input_error.hpp"
#include "io/svzerod_model.hpp"
#include "lpn/check.hpp"
#include "lpn/registry.hpp"
#include "optim/periodic_spline.hpp"

namespace kessel::app {

using nlohmann::json;

namespace {

constexpr const char* kOptimizeUsage = "usage: kessel optimize INPUT.json OUTPUT.json";

const std::set<std::string> kParameterNames = {"R_poiseuille", "C", "L", "stenosis_coefficient"};

std::string fmt(double v) { return io::format_number(v); }

// Everything calibration_parameters selects, with svZeroDCalibrator's defaults.
struct Config {
  optim::LmOptions lm;
  bool calibrate_stenosis = true;
  bool capacitance_zero = false;
  std::set<std::string> calibrate;  // empty: all
  bool row_scaling = false;
  // Bounded below by 0: the names given, else (nullopt) every parameter the registry requires
  // to be >= 0 (R_poiseuille, C, L), so that the written model is one kessel reads back.
  std::optional<std::set<std::string>> nonnegative;
  int number_of_samples = 100;
  bool closed_layout = true;
  bool resampling_keys = false;  // number_of_samples or sample_layout given
};

// Bounds of the optimizer's counts: Levenberg–Marquardt iterations (each one Jacobian of the
// whole trajectory), and resampled points per trajectory (the Jacobian's rows grow with them).
constexpr int kMaxIterations = 1000000;
constexpr int kMaxSamples = 1000000;

class Input {
 public:
  explicit Input(std::string file) : file_(std::move(file)) {}
  [[noreturn]] void fail(const std::string& path, const std::string& problem) const {
    throw io::InputError(file_, path, problem);
  }
  double number(const json& v, const std::string& path, double min) const {
    if (!v.is_number()) fail(path, "must be a number");
    const double x = v.get<double>();
    if (!std::isfinite(x)) fail(path, "must be finite");
    if (x < min) fail(path, "must be >= " + fmt(min) + " (got " + fmt(x) + ")");
    return x;
  }
  int integer(const json& v, const std::string& path, int min, int max) const {
    const double x = number(v, path, min);
    if (std::floor(x) != x) fail(path, "must be an integer");
    if (x > max) fail(path, "must be at most " + std::to_string(max) + " (got " + fmt(x) + ")");
    return static_cast<int>(x);
  }
  bool boolean(const json& v, const std::string& path) const {
    if (!v.is_boolean()) fail(path, "must be true or false");
    return v.get<bool>();
  }
  std::string choice(const json& v, const std::string& path,
                     const std::set<std::string>& allowed) const {
    std::string list;
    for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
    if (!v.is_string() || !allowed.count(v.get<std::string>()))
      fail(path, "must be one of " + list);
    return v.get<std::string>();
  }
  std::set<std::string> names(const json& v, const std::string& path) const {
    if (!v.is_array()) fail(path, "must be an array of parameter names");
    std::set<std::string> out;
    for (std::size_t k = 0; k < v.size(); ++k)
      out.insert(choice(v[k], path + "[" + std::to_string(k) + "]", kParameterNames));
    return out;
  }
  const std::string& file() const { return file_; }

 private:
  std::string file_;
};

Config read_config(const Input& in, const json& cp, const std::string& base) {
  Config c;
  if (!cp.is_object()) in.fail(base, "must be an object");
  for (const auto& [key, v] : cp.items()) {
    const std::string path = base + "." + key;
    if (!key.empty() && key[0] == '_') continue;
    if (!kCalibrationParameterKeys.count(key)) in.fail(path, "unknown calibration parameter");
    if (key == "tolerance_gradient")
      c.lm.gradient_tolerance = in.number(v, path, 0.0);
    else if (key == "tolerance_increment")
      c.lm.increment_tolerance = in.number(v, path, 0.0);
    else if (key == "maximum_iterations")
      c.lm.max_iterations = in.integer(v, path, 1, kMaxIterations);
    else if (key == "initial_damping_factor") {
      c.lm.initial_damping = in.number(v, path, 0.0);
      if (!(c.lm.initial_damping < c.lm.max_damping))  // as LmOptions::validate, naming the key
        in.fail(path, "must be < " + fmt(c.lm.max_damping) + " (got " + fmt(c.lm.initial_damping) + ")");
    }
    else if (key == "calibrate_stenosis_coefficient")
      c.calibrate_stenosis = in.boolean(v, path);
    else if (key == "set_capacitance_to_zero")
      c.capacitance_zero = in.boolean(v, path);
    else if (key == "calibrate") {
      c.calibrate = in.names(v, path);
      if (c.calibrate.empty()) in.fail(path, "an empty list fits nothing (leave 'calibrate' out to fit every parameter)");
    }
    else if (key == "step_control")
      c.lm.step_control = in.choice(v, path, {"gradient_ratio", "accept_reject"}) == "accept_reject"
                              ? optim::StepControl::kAcceptReject
                              : optim::StepControl::kGradientRatio;
    else if (key == "column_scaling")
      c.lm.scale_columns = in.boolean(v, path);
    else if (key == "row_scaling")
      c.row_scaling = in.boolean(v, path);
    else if (key == "nonnegative")
      c.nonnegative = in.names(v, path);
    else if (key == "number_of_samples") {
      c.number_of_samples = in.integer(v, path, 3, kMaxSamples);
      c.resampling_keys = true;
    } else if (key == "sample_layout") {
      c.closed_layout = in.choice(v, path, {"closed", "open"}) == "closed";
      c.resampling_keys = true;
    } else {
      in.fail(path, "unknown calibration parameter");
    }
  }
  // The peer's Eigen::LLT behaviour only in the peer's configuration; any robust extra also
  // holds parameters without information (zero columns) instead.
  c.lm.cholesky = c.lm.step_control == optim::StepControl::kGradientRatio && !c.lm.scale_columns
                      ? optim::CholeskyMode::kEigenLlt
                      : optim::CholeskyMode::kFixZeroColumns;
  std::string why;
  if (!c.lm.validate(&why)) in.fail(base, why);
  return c;
}

std::size_t list_size(const json& j, const char* by_id, const char* by_name) {
  if (j.contains(by_id) && j.at(by_id).is_array()) return j.at(by_id).size();
  if (j.contains(by_name) && j.at(by_name).is_array()) return j.at(by_name).size();
  return 0;
}

// The model the fit works on: junctions with ≥ 2 outlets as BloodVesselJunction (from zero
// unless they already are one), missing vessel values from zero, as svZeroDCalibrator builds
// it. Paths and indices stay those of the input.
json fit_document(const Input& in, const json& input) {
  json fit = json::object();
  for (const char* key :
       {"vessels", "junctions", "boundary_conditions", "simulation_parameters", "chambers",
        "valves", "closed_loop_blocks", "external_solver_coupling_blocks"})
    if (input.contains(key)) fit[key] = input.at(key);
  // The loader needs simulation settings; the fit does not use them.
  if (!fit.contains("simulation_parameters"))
    fit["simulation_parameters"] = {{"number_of_cardiac_cycles", 1},
                                    {"number_of_time_pts_per_cardiac_cycle", 2}};
  // A vessel type with an R_poiseuille (BloodVessel, the default, and BloodVesselCRL) may leave
  // it out of the input: the fit finds it.
  if (fit.contains("vessels") && fit["vessels"].is_array())
    for (json& v : fit["vessels"]) {
      if (!v.is_object() || !v.contains("zero_d_element_values") ||
          !v["zero_d_element_values"].is_object() || v["zero_d_element_values"].contains("R_poiseuille"))
        continue;
      const json type = v.value("zero_d_element_type", json("BloodVessel"));
      const lpn::ElementSpec* spec = type.is_string() ? lpn::find_element_spec(type.get<std::string>()) : nullptr;
      bool has_R = false;
      for (const auto& ps : spec != nullptr ? spec->parameters : std::vector<lpn::ParameterSpec>{})
        has_R = has_R || ps.name == "R_poiseuille";
      if (has_R) v["zero_d_element_values"]["R_poiseuille"] = 0.0;
    }
  if (!fit.contains("junctions") || !fit["junctions"].is_array()) return fit;
  json& junctions = fit["junctions"];
  for (std::size_t i = 0; i < junctions.size(); ++i) {
    json& j = junctions[i];
    if (!j.is_object() || !j.contains("junction_type") || !j["junction_type"].is_string()) continue;
    const std::string type = j["junction_type"].get<std::string>();
    if (type != "NORMAL_JUNCTION" && type != "BloodVesselJunction") continue;
    const std::size_t n_in = list_size(j, "inlet_vessels", "inlet_blocks");
    const std::size_t n_out = list_size(j, "outlet_vessels", "outlet_blocks");
    if (n_out < 2) continue;
    const std::string path = "junctions[" + std::to_string(i) + "]";
    if (n_in != 1)
      in.fail(path, "junction '" + j.value("junction_name", std::string("?")) + "' has " +
                        std::to_string(n_in) + " inlets and " + std::to_string(n_out) +
                        " outlets: it cannot be optimized (a BloodVesselJunction has exactly "
                        "one inlet)");
    if (type == "NORMAL_JUNCTION" || !j.contains("junction_values")) {
      const json zeros(std::vector<double>(n_out, 0.0));
      j["junction_values"] = {
          {"R_poiseuille", zeros}, {"L", zeros}, {"stenosis_coefficient", zeros}};
    }
    j["junction_type"] = "BloodVesselJunction";
  }
  return fit;
}

// Where element i of the loaded model sits in the input.
struct BlockPlace {
  bool vessel = false;
  int index = 0;  // in vessels[] or junctions[]
  std::string path() const {
    return std::string(vessel ? "vessels[" : "junctions[") + std::to_string(index) + "]";
  }
};

// Whether the registry requires parameter `base` of an element type to be >= 0.
bool physical(const lpn::ElementSpec& spec, const std::string& base) {
  for (const auto& p : spec.parameters)
    if (p.name == base) return p.nonnegative;
  return false;
}

std::string base_name(const std::string& flattened) {
  return flattened.substr(0, flattened.find('['));
}

// One series y.<name> (or dy.<name>): present, an array of n finite numbers.
void read_series(const Input& in, const json& obj, const char* key, const std::string& name,
                 const std::string& user, int& n_obs, std::string& first_path, double* out,
                 std::size_t stride) {
  const std::string path = std::string(key) + "." + name;
  auto it = obj.find(name);
  if (it == obj.end())
    in.fail(key, "missing samples for variable '" + name + "' (needed by block '" + user + "')");
  if (!it->is_array() || it->empty()) in.fail(path, "must be a non-empty array of numbers");
  const int n = static_cast<int>(it->size());
  if (n_obs < 0) {
    n_obs = n;
    first_path = path;
  } else if (n != n_obs) {
    in.fail(path, "has " + std::to_string(n) + " samples but " + first_path + " has " +
                      std::to_string(n_obs) + " (every series needs the same length)");
  }
  if (out == nullptr) return;
  for (int k = 0; k < n; ++k) {
    const json& v = (*it)[static_cast<std::size_t>(k)];
    if (!v.is_number()) in.fail(path + "[" + std::to_string(k) + "]", "must be a number");
    const double x = v.get<double>();
    if (!std::isfinite(x)) in.fail(path + "[" + std::to_string(k) + "]", "must be finite");
    out[static_cast<std::size_t>(k) * stride] = x;
  }
}

// A series under a name that is no variable of the model (a typo, another model's output) is
// refused, not ignored.
void refuse_unknown_series(const Input& in, const json& obj, const char* key, const lpn::Model& model) {
  const std::vector<std::string>& names = model.variable_names();
  for (const auto& item : obj.items())
    if (model.variable_index(item.key()) < 0)
      in.fail(std::string(key) + "." + item.key(), "no variable of the model has this name (they read like " +
                                                       (names.empty() ? std::string("flow:A:B") : names.front()) + ")");
}

json summary_json(const OptimizeOutcome& o, const Config& c, std::size_t n_free,
                  const std::set<std::string>& bounded) {
  const auto& s = o.summary;
  json history = json::array();
  for (const auto& it : s.history)
    history.push_back({{"iteration", it.iteration},
                       {"cost", it.cost},
                       {"lambda", it.lambda},
                       {"gradient_norm", it.gradient_norm},
                       {"step_norm", it.step_norm},
                       {"rejected_before", it.rejected},
                       {"held_on_bounds", it.held}});
  json nonneg = json::array();
  for (const auto& n : c.nonnegative ? *c.nonnegative : bounded) nonneg.push_back(n);
  return {
      {"solver", std::string("kessel ") + KESSEL_VERSION + " optimize (Levenberg-Marquardt)"},
      {"termination", optim::to_string(s.termination)},
      {"message", s.message},
      {"report", s.brief_report()},
      {"iterations", s.iterations},
      {"rejected_steps", s.rejected_steps},
      {"residual_evaluations", s.residual_evaluations},
      {"jacobian_evaluations", s.jacobian_evaluations},
      {"initial_cost", s.initial_cost},
      {"final_cost", s.final_cost},
      {"cost_definition",
       c.row_scaling ? "sum of squared row-scaled residuals" : "sum of squared residuals"},
      {"final_gradient_norm", s.gradient_norm},
      {"final_step_norm", s.step_norm},
      {"final_damping", s.lambda},
      {"eigen_llt_pivot_failures", s.eigen_llt_pivot_failures},
      {"fitted_parameters", n_free},
      {"residuals", s.residuals},
      {"samples", o.samples},
      {"derivatives", o.resampled ? "periodic cubic spline of y" : "dy as given"},
      {"options",
       {{"tolerance_gradient", c.lm.gradient_tolerance},
        {"tolerance_increment", c.lm.increment_tolerance},
        {"maximum_iterations", c.lm.max_iterations},
        {"initial_damping_factor", c.lm.initial_damping},
        {"calibrate_stenosis_coefficient", c.calibrate_stenosis},
        {"set_capacitance_to_zero", c.capacitance_zero},
        {"step_control", c.lm.step_control == optim::StepControl::kAcceptReject ? "accept_reject"
                                                                                : "gradient_ratio"},
        {"column_scaling", c.lm.scale_columns},
        {"row_scaling", c.row_scaling},
        {"nonnegative", nonneg},
        {"linear_solver", c.lm.cholesky == optim::CholeskyMode::kEigenLlt
                              ? "Eigen LLT semantics (svZeroDCalibrator)"
                              : "Cholesky, zero columns held"}}},
      {"warnings", o.warnings},
      {"history", history}};
}

}  // namespace

void validate_calibration_parameters(const json& parameters, const std::string& file,
                                     const std::string& path) {
  (void)read_config(Input(file), parameters, path);
}

namespace {

// Everything optimize_document builds from the input before the optimizer runs.
struct Prepared {
  Config config;
  io::LoadedModel loaded;
  std::vector<int> elements;        // the fitted elements, in model order
  std::vector<BlockPlace> places;   // where each element sits in the input
  std::vector<double> parameters;   // the model's parameters, held ones at their values
  std::vector<FreeParameter> free;  // the fitted ones
  std::vector<double> lower;        // their lower bounds
  std::set<std::string> bounded_names;
  bool any_bound = false;
  Trajectories data;
  OptimizeOutcome outcome;          // warnings, samples, resampled
};

// The elements whose equations are fitted: each has a parameter Jacobian and constant values.
void find_elements(const Input& in, const json& input, Prepared& p) {
  const io::LoadedModel& loaded = p.loaded;
  const lpn::Model& model = *loaded.model;
  std::vector<int>& elements = p.elements;
  std::vector<BlockPlace>& places = p.places;
  const std::size_t n_vessels = input.contains("vessels") ? input.at("vessels").size() : 0;
  const std::size_t n_bcs = input.at("boundary_conditions").size();
  places.resize(model.num_elements());
  for (int i = 0; i < model.num_elements(); ++i) {
    if (model.category(i) == lpn::Category::kBoundaryCondition) continue;
    BlockPlace& place = places[i];
    place.vessel = model.category(i) == lpn::Category::kVessel;
    place.index = place.vessel ? i : i - static_cast<int>(n_vessels + n_bcs);
    const lpn::Element& el = model.element(i);
    const std::string type_key = place.vessel ? ".zero_d_element_type" : ".junction_type";
    bool constant = !el.time_dependent();
    for (int k = 0; k < el.num_parameters(); ++k)
      constant = constant && el.parameter_function(k).is_constant();
    const bool has_jacobian = lpn::has_parameter_jacobian(el);
    KESSEL_CHECK(place.vessel
                     ? input.at("vessels").at(place.index).value("vessel_name", "") == el.name()
                     : input.at("junctions").at(place.index).value("junction_name", "") ==
                           el.name());
    if (!has_jacobian)
      in.fail(place.path() + type_key, "block '" + el.name() + "' of type " + el.type() +
                                           " cannot be optimized (it has no parameter Jacobian)");
    if (!constant)
      in.fail(place.path(), "block '" + el.name() +
                                "' has time-dependent parameters and cannot "
                                "be optimized");
    elements.push_back(i);
  }
}

// The free parameters, the held values and the bounds.
void find_free(Prepared& p) {
  const Config& config = p.config;
  const io::LoadedModel& loaded = p.loaded;
  const lpn::Model& model = *loaded.model;
  std::vector<double>& parameters = p.parameters;
  std::set<std::string>& bounded_names = p.bounded_names;
  parameters = model.default_parameters();
  for (int i : p.elements) {
    const lpn::Element& el = model.element(i);
    const lpn::ElementSpec& spec = *lpn::find_element_spec(el.type());
    const auto names = lpn::flattened_parameter_names(spec, loaded.network.blocks[i]);
    for (int k = 0; k < el.num_parameters(); ++k) {
      const std::string base = base_name(names[k]);
      double& value = parameters[el.first_parameter() + k];
      if (base == "stenosis_coefficient" && !config.calibrate_stenosis) {
        value = 0.0;
        continue;
      }
      if (base == "C" && config.capacitance_zero) {
        value = 0.0;
        continue;
      }
      if (!config.calibrate.empty() && !config.calibrate.count(base)) continue;
      p.free.push_back({i, k});
      const bool bounded = config.nonnegative ? config.nonnegative->count(base) > 0
                                              : physical(spec, base);
      if (bounded) bounded_names.insert(base);
      p.any_bound = p.any_bound || bounded;
      p.lower.push_back(bounded ? 0.0 : -std::numeric_limits<double>::infinity());
    }
  }
}

// ẏ from a periodic cubic spline through y over the cardiac period, y and ẏ resampled at
// number_of_samples instants j·T/m (raw_y: n_obs samples of every variable, user[v] < 0: unused).
void resample_with_spline(const Input& in, const Config& config, double period, int n_obs,
                          const std::string& first_path, const std::vector<int>& user,
                          const std::vector<double>& raw_y, Trajectories& data) {
  const int n_vars = data.n_vars;
  const int knots = config.closed_layout ? n_obs - 1 : n_obs;
  if (knots < 3)
    in.fail(first_path, "needs at least " + std::to_string(config.closed_layout ? 4 : 3) +
                            " samples to fit a periodic spline (no 'dy' given)");
  std::vector<double> t(knots), at(config.number_of_samples);
  for (int k = 0; k < knots; ++k) t[k] = period * k / knots;
  for (int j = 0; j < config.number_of_samples; ++j)
    at[j] = period * j / config.number_of_samples;
  const optim::PeriodicSpline spline(t, period);
  data.n_obs = config.number_of_samples;
  data.y.assign(static_cast<std::size_t>(data.n_obs) * n_vars, 0.0);
  data.ydot.assign(data.y.size(), 0.0);
  std::vector<double> series(knots), value(data.n_obs), slope(data.n_obs);
  for (int v = 0; v < n_vars; ++v) {
    if (user[v] < 0) continue;
    for (int k = 0; k < knots; ++k) series[k] = raw_y[static_cast<std::size_t>(k) * n_vars + v];
    spline.resample(series.data(), at, value.data(), slope.data());
    for (int j = 0; j < data.n_obs; ++j) {
      data.y[static_cast<std::size_t>(j) * n_vars + v] = value[j];
      data.ydot[static_cast<std::size_t>(j) * n_vars + v] = slope[j];
    }
  }
}

// The fit's memory for m observations, before anything of that size is allocated: y and ẏ of
// every variable, and per fitted equation its residual (3 copies in the optimizer) and Jacobian
// row (values twice, column indices). Refused at `path` above 3/4 of what the process may use.
void check_memory(const Input& in, const Prepared& p, int m, const std::string& path) {
  const lpn::Model& model = *p.loaded.model;
  std::vector<int> free_of(model.num_elements(), 0);
  for (const FreeParameter& f : p.free) ++free_of[f.element];
  double equations = 0.0, entries = 0.0;
  for (int i : p.elements) {
    equations += model.element(i).num_equations();
    entries += static_cast<double>(model.element(i).num_equations()) * free_of[i];
  }
  const double bytes = static_cast<double>(m) * (16.0 * model.num_variables() + 28.0 * equations + 20.0 * entries);
  io::require_memory(bytes, in.file(), path,
                     "fitting " + std::to_string(m) + " samples of " + std::to_string(model.num_variables()) + " variables");
}

// The samples of every variable the fitted equations use, and ẏ (given, or from a spline).
void read_trajectories(const Input& in, const json& ys, const json* dys, Prepared& p) {
  const Config& config = p.config;
  const io::LoadedModel& loaded = p.loaded;
  const lpn::Model& model = *loaded.model;
  const std::string& file = in.file();
  Trajectories& data = p.data;
  OptimizeOutcome& outcome = p.outcome;
  const int n_vars = model.num_variables();
  std::vector<int> user(n_vars, -1);
  for (int i : p.elements)
    for (int v : model.element(i).variables())
      if (user[v] < 0) user[v] = i;
  refuse_unknown_series(in, ys, "y", model);
  if (dys) refuse_unknown_series(in, *dys, "dy", model);
  int n_obs = -1;
  std::string first_path;
  for (int v = 0; v < n_vars; ++v)
    if (user[v] >= 0)
      read_series(in, ys, "y", model.variable_names()[v], model.element(user[v]).name(), n_obs,
                  first_path, nullptr, 0);
  if (n_obs < 0) in.fail("", "the model has no vessel or junction to optimize");
  if (dys)
    check_memory(in, p, n_obs, first_path);
  else
    check_memory(in, p, std::max(n_obs, config.number_of_samples), "calibration_parameters.number_of_samples");
  data.n_vars = n_vars;
  const double period = loaded.settings.cardiac_period;
  std::vector<double> raw_y(static_cast<std::size_t>(n_obs) * n_vars, 0.0);
  std::vector<double> raw_dy(dys ? raw_y.size() : 0, 0.0);
  for (int v = 0; v < n_vars; ++v) {
    if (user[v] < 0) continue;
    const std::string& name = model.variable_names()[v];
    const std::string& block = model.element(user[v]).name();
    read_series(in, ys, "y", name, block, n_obs, first_path, raw_y.data() + v, n_vars);
    if (dys) read_series(in, *dys, "dy", name, block, n_obs, first_path, raw_dy.data() + v, n_vars);
  }
  if (dys) {
    if (config.resampling_keys)
      outcome.warnings.push_back(file +
                                 ": calibration_parameters: number_of_samples and "
                                 "sample_layout apply only without 'dy'; the given samples are "
                                 "used as they are");
    data.n_obs = n_obs;
    data.y = std::move(raw_y);
    data.ydot = std::move(raw_dy);
  } else {
    resample_with_spline(in, config, period, n_obs, first_path, user, raw_y, data);
    outcome.resampled = true;
  }
  outcome.samples = data.n_obs;
}

Prepared prepare(const json& input, const std::string& file) {
  const Input in(file);
  if (!input.is_object()) in.fail("", "the top level must be a JSON object");
  Prepared p;
  if (input.contains("calibration_parameters"))
    p.config = read_config(in, input.at("calibration_parameters"), "calibration_parameters");
  if (!input.contains("y")) in.fail("", "missing required field 'y' (samples of every variable)");
  const json& ys = input.at("y");
  if (!ys.is_object()) in.fail("y", "must be an object (variable name -> samples)");
  const json* dys = nullptr;
  if (input.contains("dy")) {
    dys = &input.at("dy");
    if (!dys->is_object()) in.fail("dy", "must be an object (variable name -> samples)");
  }
  // Valves, chambers and the closed-loop heart have no parameter Jacobian (and the fit's junction
  // form cannot take them, nor the coupling blocks that sit between vessels and conditions).
  for (const char* key :
       {"valves", "chambers", "closed_loop_blocks", "external_solver_coupling_blocks"})
    if (input.contains(key) && input.at(key).is_array() && !input.at(key).empty())
      in.fail(std::string(key) + "[0]", std::string("a model with ") + key +
                                            " cannot be optimized (their blocks have no parameter "
                                            "Jacobian); calibrate it with kessel calibrate");
  p.loaded = io::load_model(fit_document(in, input), file,
                            {.merge_connections = false});  // every equation fitted
  p.outcome.warnings = p.loaded.warnings;
  find_elements(in, input, p);
  find_free(p);
  read_trajectories(in, ys, dys, p);
  return p;
}

// The optimized model: the input with every fitted block's values replaced by `fitted`.
json optimized_model(const json& input, const Prepared& p, const std::vector<double>& fitted,
                     std::vector<std::string>& warnings) {
  const io::LoadedModel& loaded = p.loaded;
  const lpn::Model& model = *loaded.model;
  // The input without y, dy, calibration_parameters, with every fitted
  // block's values replaced (C and L written as max(·, 0), as svZeroDCalibrator does).
  json out = json::object();
  for (const auto& [key, v] : input.items())
    if (key != "y" && key != "dy" && key != "calibration_parameters" &&
        key != kOptimizationSummaryKey)
      out[key] = v;
  int clamped = 0, negative_R = 0;
  for (int i : p.elements) {
    const lpn::Element& el = model.element(i);
    if (el.num_parameters() == 0) continue;
    const lpn::ElementSpec& spec = *lpn::find_element_spec(el.type());
    json values = json::object();
    int k = el.first_parameter();
    for (const auto& sp : spec.parameters) {
      const bool list = sp.multiplicity != lpn::Multiplicity::kScalar;
      const int count = list ? static_cast<int>(loaded.network.blocks[i].outlet_nodes.size()) : 1;
      json vs = json::array();
      for (int q = 0; q < count; ++q, ++k) {
        double value = fitted[k];
        if ((sp.name == "C" || sp.name == "L") && value < 0.0) {
          value = 0.0;
          ++clamped;
        }
        if (sp.name == "R_poiseuille" && value < 0.0) ++negative_R;
        vs.push_back(value);
      }
      values[sp.name] = list ? vs : vs[0];
    }
    const BlockPlace& place = p.places[i];
    json& block =
        out[place.vessel ? "vessels" : "junctions"][static_cast<std::size_t>(place.index)];
    if (place.vessel) {
      block["zero_d_element_values"] = values;
    } else {
      block["junction_type"] = el.type();
      block["junction_values"] = values;
    }
  }
  if (clamped > 0)
    warnings.push_back(std::to_string(clamped) +
                       " negative C or L values written as 0 (svZeroDCalibrator's rule; "
                       "leave calibration_parameters.nonnegative at its default, or name "
                       "them in it, to fit with the bound instead)");
  if (negative_R > 0)
    warnings.push_back(std::to_string(negative_R) +
                       " fitted R_poiseuille values are negative; kessel simulate refuses "
                       "negative resistances (leave calibration_parameters.nonnegative at "
                       "its default, or name R_poiseuille in it)");
  return out;
}

}  // namespace

OptimizeOutcome optimize_document(const json& input, const std::string& file,
                                  const optim::IterationCallback& progress) {
  Prepared p = prepare(input, file);
  OptimizeOutcome outcome = std::move(p.outcome);
  const LpnLeastSquares problem(*p.loaded.model, p.elements, p.free, p.parameters, std::move(p.data),
                                p.config.row_scaling, p.loaded.settings.cardiac_period);
  optim::LmOptions options = p.config.lm;
  if (p.any_bound) options.lower_bounds = p.lower;
  std::vector<double> x = problem.initial_x();
  outcome.summary = optim::minimize(problem, options, x.data(), progress);
  if (!outcome.summary.usable()) return outcome;
  json out = optimized_model(input, p, problem.model_parameters(x.data()), outcome.warnings);
  out[kOptimizationSummaryKey] = summary_json(outcome, p.config, p.free.size(), p.bounded_names);
  outcome.output = std::move(out);
  return outcome;
}

void check_optimization_input(const json& input, const std::string& file) {
  Prepared p = prepare(input, file);
  (void)LpnLeastSquares(*p.loaded.model, p.elements, p.free, p.parameters, std::move(p.data),
                        p.config.row_scaling, p.loaded.settings.cardiac_period);
}

std::string optimize_help() {
  return std::string(kOptimizeUsage) +
         "\n\n"
         "Levenberg-Marquardt fit of every vessel and junction parameter of a 0D model to\n"
         "trajectories (paper section 2.4), svZeroDCalibrator-compatible; OUTPUT.json is the\n"
         "optimized model, the fit's summary under \"" + kOptimizationSummaryKey + "\".\n\n"
         "INPUT.json: an svZeroDSolver model (vessels, junctions, boundary_conditions,\n"
         "simulation_parameters) plus\n"
         "  y               variable name -> samples over one cardiac cycle\n"
         "  dy              (optional) their time derivatives; else from a periodic spline of y\n" +
         key_line("calibration_parameters", kCalibrationParameterKeys) +
         kExitCodesHelp + "reference: src/optim/README.md\n";
}

int optimize_command(int argc, char** argv) {
  if (argc != 4) {
    std::cerr << kOptimizeUsage << "\n";
    return kExitBadInput;
  }
  const json input = io::read_json_file(argv[2]);
  io::check_writable(argv[3]);
  const auto progress = [](const optim::LmIteration& it) {
    std::printf("Iteration %d | lambda: %.1e | norm inc: %.1e | norm grad: %.1e | cost: %.3e\n",
                it.iteration, it.lambda, it.step_norm, it.gradient_norm, it.cost);
  };
  const OptimizeOutcome outcome = optimize_document(input, argv[2], progress);
  constexpr std::size_t kShown = 3;
  for (std::size_t i = 0; i < outcome.warnings.size() && i < kShown; ++i)
    std::cerr << "kessel: warning: " << outcome.warnings[i] << "\n";
  if (outcome.warnings.size() > kShown)
    std::cerr << "kessel: warning: ... and " << outcome.warnings.size() - kShown
              << " more like these\n";
  std::cout << outcome.summary.brief_report() << "\n";
  std::cout.flush();
  if (!outcome.summary.usable()) {
    std::cerr << "kessel: " << argv[2] << ": optimization failed: " << outcome.summary.message
              << " (nothing written)\n";
    return kExitNumerical;
  }
  if (outcome.summary.termination == optim::Termination::kMaxIterations)
    std::cerr << "kessel: warning: " << argv[2] << ": " << outcome.summary.message << "\n";
  io::write_file_atomically(argv[3], outcome.output.dump(4) + "\n");
  return kExitOk;
}

}  // namespace kessel::app
