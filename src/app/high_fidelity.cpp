#include "app/high_fidelity.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "app/signals.hpp"
#include "io/csv_output.hpp"
#include "io/input_error.hpp"
#include "io/svzerod_model.hpp"
#include "io/json_fields.hpp"
#include "lpn/simulation.hpp"
#include "lpn/workspace.hpp"

namespace kessel::app {

using nlohmann::json;

namespace {

// Cycles from the steady pre-run to the periodic state: the slowest Windkessel mode shrinks by
// ≈ 0.6 per cycle on the VMR models, so 40 cycles usually leave < 1e-8; doubled until the last
// cycle repeats itself to kPeriodicDefect of every variable's range.
constexpr int kPeriodicCycles = 40;
constexpr int kMaxPeriodicCycles = 640;
constexpr double kPeriodicDefect = 1e-7;

bool is_rcr(const json& bc) { return io::string_field(bc, "bc_type") == "RCR"; }

bool is_observable(const std::string& name) {
  return name.rfind("flow:", 0) == 0 || name.rfind("pressure:", 0) == 0;
}

struct Caps {
  std::vector<std::string> pressures;  // inlet and outlet node pressures
  std::vector<std::string> flows;      // outlet node flows
};

// The caps of the network: the nodes where a boundary condition joins a vessel or junction.
Caps cap_variables(const lpn::Model& model) {
  Caps caps;
  for (int node = 0; node < static_cast<int>(model.node_names().size()); ++node) {
    const int up = model.node_upstream(node), down = model.node_downstream(node);
    const bool inlet = up >= 0 && model.category(up) == lpn::Category::kBoundaryCondition;
    const bool outlet = down >= 0 && model.category(down) == lpn::Category::kBoundaryCondition;
    if (inlet || outlet) caps.pressures.push_back(model.pressure_name(node));
    if (outlet) caps.flows.push_back(model.flow_name(node));
  }
  return caps;
}

// Linear interpolation of a closed cycle of samples (first = t 0, last = t T) at s ∈ [0, 1].
double at_phase(const std::vector<double>& v, double s) {
  const double x = s * static_cast<double>(v.size() - 1);
  const auto k = std::min(static_cast<std::size_t>(x), v.size() - 2);
  const double f = x - static_cast<double>(k);
  return (1.0 - f) * v[k] + f * v[k + 1];
}

}  // namespace

std::string rcrt_dat(const json& model_doc, double cardiac_period) {
  std::ostringstream out;
  out.precision(17);
  out << 2 << "\n";
  for (const auto& bc : model_doc.at("boundary_conditions")) {
    if (!is_rcr(bc)) continue;
    const json& v = bc.at("bc_values");
    const double Pd = v.value("Pd", 0.0);
    out << 2 << "\n" << v.at("Rp").get<double>() << "\n" << v.at("C").get<double>() << "\n"
        << v.at("Rd").get<double>() << "\n" << 0.0 << " " << Pd << "\n"
        << cardiac_period << " " << Pd << "\n";
  }
  return out.str();
}

json windkessel_table(const json& model_doc) {
  json table = json::array();
  for (const auto& bc : model_doc.at("boundary_conditions")) {
    if (!is_rcr(bc)) continue;
    const json& v = bc.at("bc_values");
    table.push_back({{"name", bc.at("bc_name")}, {"Rp", v.at("Rp")}, {"C", v.at("C")},
                     {"Rd", v.at("Rd")}, {"Pd", v.value("Pd", 0.0)}});
  }
  return table;
}

namespace {

// The largest change of any flow or pressure over the recorded cycle relative to its range
// (zero for an exactly periodic last cycle: first and last sample are the same instant mod T).
double periodicity_defect(const lpn::Model& model, const io::StateRecorder& states) {
  double worst = 0.0;
  const int last = states.size() - 1;
  for (int v = 0; v < model.num_variables(); ++v) {
    if (!is_observable(model.variable_names()[v])) continue;
    double lo = states.y(0)[v], hi = lo;
    for (int k = 1; k <= last; ++k) {
      lo = std::min(lo, states.y(k)[v]);
      hi = std::max(hi, states.y(k)[v]);
    }
    const double scale = std::max(hi - lo, 1e-12 * std::max(std::fabs(hi), 1.0));
    worst = std::max(worst, std::fabs(states.y(last)[v] - states.y(0)[v]) / scale);
  }
  return worst;
}

// Records the states and ends the run at the next cycle when a stop was asked for.
class StoppableRecorder final : public lpn::StateObserver {
 public:
  explicit StoppableRecorder(io::StateRecorder& states) : states_(states) {}
  void record(double t, const double* y, const double* ydot) override { states_.record(t, y, ydot); }
  bool keep_going() override { return stop_requested() == 0; }

 private:
  io::StateRecorder& states_;
};

}  // namespace

json periodic_trajectories(const io::LoadedModel& loaded, const std::string& file) {
  const lpn::Model& model = *loaded.model;
  lpn::SimulationSettings s = loaded.settings;
  s.output_all_cycles = false;
  s.output_interval = 1;
  s.use_cycle_to_cycle_error = false;
  // Cycles from the steady pre-run until the last one repeats itself (slow Windkessels need more).
  io::StateRecorder states(model.num_variables());
  double defect = INFINITY;
  for (s.number_of_cardiac_cycles = kPeriodicCycles; defect > kPeriodicDefect; s.number_of_cardiac_cycles *= 2) {
    if (s.number_of_cardiac_cycles > kMaxPeriodicCycles)
      throw io::InputError(file, "", "no periodic state after " + std::to_string(kMaxPeriodicCycles) +
                                         " cardiac cycles (last-cycle defect " + io::format_number(defect) + ")");
    lpn::Workspace ws(model);
    states = io::StateRecorder(model.num_variables());
    StoppableRecorder recorder(states);
    const auto summary = lpn::simulate(model, s, model.default_parameters().data(), ws, recorder);
    if (summary.status == lpn::SolveStatus::kStopped) throw_if_stop_requested();
    if (summary.status != lpn::SolveStatus::kOk)
      throw io::InputError(file, "", "the model fails to simulate: " + summary.message());
    defect = periodicity_defect(model, states);
  }
  json y = json::object(), dy = json::object();
  for (const auto& [name, v] : model.named_variables()) {
    if (!is_observable(name)) continue;
    std::vector<double> a(static_cast<std::size_t>(states.size())), b(a.size());
    for (int k = 0; k < states.size(); ++k) {
      a[static_cast<std::size_t>(k)] = states.y(k)[v];
      b[static_cast<std::size_t>(k)] = states.ydot(k)[v];
    }
    y[name] = a;
    dy[name] = b;
  }
  return {{"y", y}, {"dy", dy}};
}

void validate_results(const json& results, const std::string& file) {
  auto fail = [&](const std::string& path, const std::string& problem) {
    throw io::InputError(file, path, problem);
  };
  if (!results.is_object()) fail("", "must be a JSON object with \"y\" (and optionally \"dy\")");
  if (!results.contains("y") || !results.at("y").is_object() || results.at("y").empty())
    fail("y", "missing: needs an object of variable name -> samples over one cardiac cycle");
  std::size_t n = 0;
  for (const char* key : {"y", "dy"}) {
    if (!results.contains(key)) continue;
    if (!results.at(key).is_object()) fail(key, "must be an object (variable name -> samples)");
    for (const auto& [name, samples] : results.at(key).items()) {
      const std::string path = std::string(key) + "." + name;
      if (!samples.is_array() || samples.size() < 2) fail(path, "must be an array of at least 2 samples");
      if (n == 0) n = samples.size();
      if (samples.size() != n)
        fail(path, "has " + std::to_string(samples.size()) + " samples, the others " + std::to_string(n));
      for (std::size_t k = 0; k < samples.size(); ++k)
        if (!samples[k].is_number() || !std::isfinite(samples[k].get<double>()))
          fail(path + "[" + std::to_string(k) + "]", "must be a finite number");
    }
  }
}

void require_cap_variables(const io::LoadedModel& loaded, const json& results, const std::string& file) {
  const Caps caps = cap_variables(*loaded.model);
  for (const auto* list : {&caps.pressures, &caps.flows})
    for (const std::string& name : *list) {
      if (!results.at("y").contains(name))
        throw io::InputError(file, "y", "missing samples for variable '" + name + "' (a cap of the error metrics)");
    }
}

ErrorMetrics error_metrics(const io::LoadedModel& loaded, const json& zero_d, const json& hf,
                           bool closed_layout, const std::string& results_file) {
  const lpn::Model& model = *loaded.model;
  const Caps caps = cap_variables(model);
  auto series = [&](const json& doc, const std::string& name, const std::string& file) {
    if (!doc.at("y").contains(name))
      throw io::InputError(file, "y." + name, "missing: the error metrics need every cap's pressure and flow");
    return doc.at("y").at(name).get<std::vector<double>>();
  };
  // max_t |x0D − x3D| at the high-fidelity instants.
  auto max_difference = [&](const std::vector<double>& z, const std::vector<double>& h) {
    double worst = 0.0;
    const double n = static_cast<double>(h.size());
    for (std::size_t j = 0; j < h.size(); ++j) {
      const double s = closed_layout ? static_cast<double>(j) / (n - 1.0) : static_cast<double>(j) / n;
      worst = std::max(worst, std::fabs(at_phase(z, s) - h[j]));
    }
    return worst;
  };
  ErrorMetrics e;
  for (const std::string& v : caps.pressures) {  // ε_P,max: normalized by the time mean of P3D
    const auto h = series(hf, v, results_file);
    const std::size_t n = closed_layout ? h.size() - 1 : h.size();  // t = T repeats t = 0
    double mean = 0.0;
    for (std::size_t j = 0; j < n; ++j) mean += h[j] / static_cast<double>(n);
    if (!(std::fabs(mean) > 0.0))
      throw io::InputError(results_file, "y." + v, "has a zero time mean: eps_P,max is undefined");
    e.pressure += max_difference(series(zero_d, v, "0D"), h) / std::fabs(mean);
  }
  for (const std::string& v : caps.flows) {  // ε_Q,max: normalized by the range of Q3D
    const auto h = series(hf, v, results_file);
    const auto [lo, hi] = std::minmax_element(h.begin(), h.end());
    const double range = *hi - *lo;  // a constant flow: normalize by its magnitude instead
    e.flow += max_difference(series(zero_d, v, "0D"), h) / (range > 0.0 ? range : std::max(std::fabs(*hi), 1e-300));
  }
  e.caps = static_cast<int>(caps.pressures.size());
  e.outlets = static_cast<int>(caps.flows.size());
  if (e.caps > 0) e.pressure /= e.caps;
  if (e.outlets > 0) e.flow /= e.outlets;
  return e;
}

}  // namespace kessel::app
