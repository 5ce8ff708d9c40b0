#include "app/calibration_problem.hpp"

#include "app/cli.hpp"

#include <algorithm>
#include <filesystem>
#include <map>
#include <optional>

#include "io/csv_output.hpp"
#include "io/json_reader.hpp"
#include "io/measurements.hpp"
#include "lpn/registry.hpp"
#include "smc/resampling.hpp"

namespace kessel::app {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

using Reader = io::JsonReader;

std::string at(const std::string& path, std::size_t k) {
  return path + "[" + std::to_string(k) + "]";
}

// ---- priors ----

smc::Marginal read_marginal(const Reader& r, const json& p, const std::string& path) {
  if (!p.is_object())
    r.fail(path,
           "must be an object {\"type\": \"uniform\" | \"normal\" | \"truncated_normal\", ...}");
  const std::string type = r.string(p, path, "type");
  smc::Marginal m;
  if (type == "uniform") {
    r.only_keys(p, path, {"type", "lower", "upper"});
    m = smc::Marginal::uniform(r.number(p, path, "lower"), r.number(p, path, "upper"));
  } else if (type == "normal") {
    r.only_keys(p, path, {"type", "mean", "sd"});
    m = smc::Marginal::normal(r.number(p, path, "mean"), r.number(p, path, "sd"));
  } else if (type == "truncated_normal") {
    r.only_keys(p, path, {"type", "mean", "sd", "lower", "upper"});
    const double lower = p.contains("lower") ? r.number(p, path, "lower") : -INFINITY;
    const double upper = p.contains("upper") ? r.number(p, path, "upper") : INFINITY;
    if (!p.contains("lower") && !p.contains("upper"))
      r.fail(path, "a truncated_normal needs lower, upper or both (else use \"normal\")");
    m = smc::Marginal::truncated_normal(r.number(p, path, "mean"), r.number(p, path, "sd"), lower,
                                        upper);
  } else {
    r.fail(path + ".type",
           "must be \"uniform\", \"normal\" or \"truncated_normal\", got \"" + type + "\"");
  }
  std::string why;
  if (!m.valid(&why)) r.fail(path, why);
  return m;
}

json marginal_json(const smc::Marginal& m) {
  using T = smc::Marginal::Type;
  switch (m.type) {
    case T::kUniform:
      return {{"type", "uniform"}, {"lower", m.lower}, {"upper", m.upper}};
    case T::kNormal:
      return {{"type", "normal"}, {"mean", m.mean}, {"sd", m.sd}};
    case T::kTruncatedNormal: {
      json j = {{"type", "truncated_normal"}, {"mean", m.mean}, {"sd", m.sd}};
      if (std::isfinite(m.lower)) j["lower"] = m.lower;
      if (std::isfinite(m.upper)) j["upper"] = m.upper;
      return j;
    }
  }
  return {};
}

// ---- parameters ----

// The model's blocks and their parameter-vector entries, by name.
struct ModelIndex {
  const io::LoadedModel& loaded;
  std::map<std::string, int> parameter;  // "block.name" -> entry
  explicit ModelIndex(const io::LoadedModel& l) : loaded(l) {
    const auto& names = l.model->parameter_names();
    for (std::size_t i = 0; i < names.size(); ++i) parameter[names[i]] = static_cast<int>(i);
  }
  const lpn::BlockDescription* block(const std::string& name, int* element) const {
    *element = loaded.model->element_index(name);
    for (const auto& b : loaded.network.blocks)
      if (b.name == name) return &b;
    return nullptr;
  }
  // The block's parameter names, for messages.
  std::string names_of(const std::string& block) const {
    std::string out;
    for (const auto& [full, i] : parameter)
      if (full.rfind(block + ".", 0) == 0)
        out += (out.empty() ? "" : ", ") + full.substr(block.size() + 1);
    return out;
  }
};

// The entry of `name` in `block`, checked: it exists and is not a time series.
int parameter_entry(const Reader& r, const ModelIndex& index, const std::string& block, int element,
                    const std::string& name, const std::string& path) {
  const auto it = index.parameter.find(block + "." + name);
  if (it == index.parameter.end())
    r.fail(path + ".name", "'" + block + "' has no parameter '" + name +
                               "' (its parameters: " + index.names_of(block) + ")");
  const lpn::Element& e = index.loaded.model->element(element);
  if (!e.parameter_function(it->second - e.first_parameter()).is_constant())
    r.fail(path + ".name", block + "." + name + " is a time series in " + index.loaded.file +
                               " and cannot be calibrated");
  return it->second;
}

std::optional<lpn::ParameterSpec> spec_of(const lpn::BlockDescription& block, const std::string& name) {
  const lpn::ElementSpec* spec = lpn::find_element_spec(block.type);
  const std::string base = name.substr(0, name.find('['));
  if (spec == nullptr) return std::nullopt;
  for (const auto& p : lpn::block_parameter_specs(*spec, block.activation))
    if (p.name == base) return p;
  return std::nullopt;
}

// The prior and transform can only give values the element accepts.
void check_range(const Reader& r, const CalibrationParameter& p, const lpn::BlockDescription& block,
                 double file_value, const std::string& path) {
  const Transform* t = find_transform(p.transform);
  const bool total = p.element_parameter == "Rp+Rd";
  const std::optional<lpn::ParameterSpec> spec = total ? std::nullopt : spec_of(block, p.element_parameter);
  const bool nonnegative = total || (spec && spec->nonnegative);
  const bool positive = total || (spec && spec->positive);
  if (total && !(file_value > 0.0))
    r.fail(path + ".name", block.name + ".Rp+Rd is " + io::format_number(file_value) +
                               " in the model file: it has no ratio Rd/Rp to keep");
  if (!t->positive() && (nonnegative || positive) &&
      (positive ? !(p.prior.support_lower() > 0.0) : p.prior.support_lower() < 0.0))
    r.fail(path + ".prior",
           "the identity transform of " + block.name + "." + p.element_parameter + " (which must be " +
               (positive ? "> 0" : ">= 0") + ") needs a prior with lower " + (positive ? "> 0" : ">= 0") +
               "; use \"log\" for a positive parameter");
  if (p.transform == "log_scale" && !(std::fabs(file_value) > 0.0))
    r.fail(path + ".transform", "log_scale cannot move " + block.name + "." + p.element_parameter +
                                    ", whose value in the model file is 0");
}

// One list entry's blocks, checked against the model; its ParameterTarget.
ParameterTarget resolve_target(const Reader& r, const ModelIndex& index, CalibrationParameter& p,
                               const std::string& path) {
  ParameterTarget t;
  t.transform = find_transform(p.transform);
  t.total_resistance = p.element_parameter == "Rp+Rd";
  const auto& file = index.loaded.model->default_parameters();
  for (std::size_t b = 0; b < p.blocks.size(); ++b) {
    int element = -1;
    const lpn::BlockDescription* block = index.block(p.blocks[b], &element);
    const std::string bpath = path == "parameters"   ? path
                              : p.blocks.size() == 1 ? path + ".block"
                                                     : at(path + ".blocks", b);
    if (block == nullptr || element < 0)
      r.fail(bpath, "no boundary condition, vessel, junction, valve or chamber named '" + p.blocks[b] + "' in " +
                        index.loaded.file);
    if (t.total_resistance) {
      if (block->type != "RCR")
        r.fail(path + ".name", "Rp+Rd needs an RCR block; '" + p.blocks[b] + "' is " + block->type);
      t.indices.push_back(parameter_entry(r, index, p.blocks[b], element, "Rp", path));
      t.C.push_back(parameter_entry(r, index, p.blocks[b], element, "C", path));
      t.Rd.push_back(parameter_entry(r, index, p.blocks[b], element, "Rd", path));
      check_range(r, p, *block,
                  file[static_cast<std::size_t>(t.indices.back())] +
                      file[static_cast<std::size_t>(t.Rd.back())],
                  path);
    } else {
      t.indices.push_back(
          parameter_entry(r, index, p.blocks[b], element, p.element_parameter, path));
      check_range(r, p, *block, file[static_cast<std::size_t>(t.indices.back())], path);
    }
  }
  return t;
}

std::string joined(const std::vector<std::string>& v, const char* sep) {
  std::string out;
  for (const auto& s : v) out += (out.empty() ? "" : sep) + s;
  return out;
}

CalibrationParameter read_list_entry(const Reader& r, const json& e, const std::string& path) {
  r.only_keys(e, path, kParameterKeys);
  CalibrationParameter p;
  if (e.contains("block") == e.contains("blocks"))
    r.fail(path, "give either \"block\" or \"blocks\"");
  if (e.contains("block")) {
    p.blocks.push_back(r.string(e, path, "block"));
  } else {
    const json& bs = e.at("blocks");
    if (!bs.is_array() || bs.empty())
      r.fail(path + ".blocks", "must be a non-empty array of block names");
    for (std::size_t k = 0; k < bs.size(); ++k) {
      p.blocks.push_back(r.string(bs[k], at(path + ".blocks", k)));
      if (std::count(p.blocks.begin(), p.blocks.end(), p.blocks.back()) > 1)
        r.fail(at(path + ".blocks", k), "'" + p.blocks.back() + "' is listed twice");
    }
  }
  p.element_parameter = r.string(e, path, "name");
  p.transform = r.string(e, path, "transform");
  if (find_transform(p.transform) == nullptr)
    r.fail(path + ".transform",
           std::string("must be ") + transform_names() + ", got \"" + p.transform + "\"");
  if (!e.contains("prior")) r.fail(path, "missing required field 'prior'");
  p.prior = read_marginal(r, e.at("prior"), path + ".prior");
  p.name = joined(p.blocks, "+") + "." + p.element_parameter;
  return p;
}

// Two θ that move the same model value are refused, naming both.
void check_disjoint(const Reader& r, const CalibrationProblem& problem) {
  std::map<int, std::size_t> owner;
  for (std::size_t k = 0; k < problem.targets.size(); ++k) {
    const ParameterTarget& t = problem.targets[k];
    std::vector<int> entries = t.indices;
    entries.insert(entries.end(), t.C.begin(), t.C.end());
    entries.insert(entries.end(), t.Rd.begin(), t.Rd.end());
    for (int i : entries) {
      const auto [it, fresh] = owner.emplace(i, k);
      if (!fresh)
        r.fail(at("parameters", k),
               problem.loaded.model->parameter_names()[static_cast<std::size_t>(i)] +
                   " is already calibrated by parameters[" + std::to_string(it->second) + "] (" +
                   problem.config.parameters[it->second].name + ")");
    }
  }
}

void read_list_parameters(const Reader& r, const json& list, CalibrationProblem& problem) {
  if (list.empty()) r.fail("parameters", "must be a non-empty array");
  const ModelIndex index(problem.loaded);
  problem.config.kind = "list";
  for (std::size_t k = 0; k < list.size(); ++k) {
    CalibrationParameter p = read_list_entry(r, list[k], at("parameters", k));
    problem.targets.push_back(resolve_target(r, index, p, at("parameters", k)));
    problem.config.parameters.push_back(std::move(p));
  }
  check_disjoint(r, problem);
}

// The object form's boxes: one for all groups, or a list with one per group.
void read_object_prior(const Reader& r, const json& prior, std::vector<CalibrationParameter>& ps) {
  auto box = [&](const json& b, const std::string& path, CalibrationParameter& p) {
    r.only_keys(b, path, {"type", "lower", "upper"});
    if (b.contains("type") && r.string(b.at("type"), path + ".type") != "uniform")
      r.fail(path + ".type",
             "only \"uniform\" priors are supported in this form (use the list form of "
             "\"parameters\")");
    if (b.contains("lower")) p.prior.lower = r.number(b.at("lower"), path + ".lower");
    if (b.contains("upper")) p.prior.upper = r.number(b.at("upper"), path + ".upper");
    if (!(p.prior.lower < p.prior.upper)) r.fail(path, "lower must be < upper");
  };
  if (!prior.is_array()) {
    for (auto& p : ps) box(prior, "parameters.prior", p);
    return;
  }
  if (prior.size() != ps.size())
    r.fail("parameters.prior", "needs one box per group (" + std::to_string(ps.size()) + "), got " +
                                   std::to_string(prior.size()));
  for (std::size_t k = 0; k < ps.size(); ++k) box(prior[k], at("parameters.prior", k), ps[k]);
}

// The object form's groups of RCR outlets (default: one per outlet, in file order).
std::vector<std::vector<std::string>> read_groups(const Reader& r, const json& params,
                                                  const std::vector<lpn::WindkesselOutlet>& outlets,
                                                  bool log_scale, const std::string& model) {
  std::vector<std::vector<std::string>> groups;
  if (!params.contains("groups")) {
    for (const auto& o : outlets) groups.push_back({o.name});
    return groups;
  }
  const json& gs = params.at("groups");
  if (!gs.is_array() || gs.empty()) r.fail("parameters.groups", "must be a non-empty array");
  std::set<std::string> used;
  for (std::size_t k = 0; k < gs.size(); ++k) {
    const std::string gpath = at("parameters.groups", k);
    if (!gs[k].is_array() || gs[k].empty()) r.fail(gpath, "must be a non-empty array of RCR names");
    std::vector<std::string> g;
    for (std::size_t m = 0; m < gs[k].size(); ++m) {
      const std::string name = r.string(gs[k][m], at(gpath, m));
      if (std::none_of(outlets.begin(), outlets.end(),
                       [&](const auto& o) { return o.name == name; }))
        r.fail(at(gpath, m), "'" + name + "' is not an RCR outlet of " + model);
      if (!used.insert(name).second)
        r.fail(at(gpath, m), "'" + name + "' is in more than one group");
      g.push_back(name);
    }
    if (g.size() > 1 && !log_scale)
      r.fail(gpath, "a group of several outlets needs \"kind\": \"log_scale\"");
    groups.push_back(g);
  }
  return groups;
}

// The paper's object form, expanded to "Rp+Rd" parameters (section 3.2.1).
void read_object_parameters(const Reader& r, const json& params, CalibrationProblem& problem) {
  r.only_keys(params, "parameters", kParameterObjectKeys);
  auto& cfg = problem.config;
  if (params.contains("kind")) cfg.kind = r.string(params.at("kind"), "parameters.kind");
  if (cfg.kind != "log_total_resistance" && cfg.kind != "log_scale")
    r.fail("parameters.kind", "must be \"log_total_resistance\" or \"log_scale\"");
  const bool log_scale = cfg.kind == "log_scale";
  const lpn::ForwardModel forward(*problem.loaded.model, problem.loaded.settings);
  if (forward.windkessels().empty()) r.fail("model", "the model has no RCR outlet to calibrate");
  const ModelIndex index(problem.loaded);
  for (const auto& g : read_groups(r, params, forward.windkessels(), log_scale, cfg.model_path)) {
    CalibrationParameter p;
    p.name = joined(g, "+");
    p.blocks = g;
    p.element_parameter = "Rp+Rd";
    p.transform = log_scale ? "log_scale" : "log";
    p.prior = log_scale ? smc::Marginal::uniform(-1.0, 1.0)   // svSuperEstimator's range
                        : smc::Marginal::uniform(7.0, 13.0);  // ... for ln(Rp + Rd)
    cfg.parameters.push_back(p);
  }
  if (params.contains("prior")) read_object_prior(r, params.at("prior"), cfg.parameters);
  for (std::size_t k = 0; k < cfg.parameters.size(); ++k)
    problem.targets.push_back(resolve_target(r, index, cfg.parameters[k], "parameters"));
}

// ---- observations ----

// Where a quantity's field is: "observations.quantities[k].times[j]", or a data file's
// "line N, column time" (time_lines: the line of each waveform sample).
struct QuantityPlace {
  std::string path;
  std::vector<int> time_lines;  // empty for a config entry
  std::string field(const char* name) const {
    return time_lines.empty() ? path + "." + name
                              : path + ", column " + (std::string(name) == "times" ? "time" : name);
  }
  std::string time(std::size_t k) const {
    return time_lines.empty() ? at(path + ".times", k)
                              : "line " + std::to_string(time_lines[k]) + ", column time";
  }
};

// The statistics of a quantity over the last cycle (a "waveform" is one value per time).
std::optional<lpn::Statistic> scalar_statistic(const std::string& stat) {
  static const std::map<std::string, lpn::Statistic> kStats = {
      {"min", lpn::Statistic::kMin},
      {"max", lpn::Statistic::kMax},
      {"amplitude", lpn::Statistic::kAmplitude},
      {"mean", lpn::Statistic::kMean}};
  const auto it = kStats.find(stat);
  if (it == kStats.end()) return std::nullopt;
  return it->second;
}
const char* const kStatChoices = "must be \"min\", \"max\", \"amplitude\", \"mean\" or \"waveform\"";

// A quantity's variable and statistic, checked against the model; its flat observables.
void add_quantity(const Reader& r, CalibrationProblem& problem, ObservationSpec q,
                  const QuantityPlace& place, std::set<std::string>& seen) {
  const std::string& path = place.path;
  const lpn::Model& model = *problem.loaded.model;
  auto& cfg = problem.config;
  const int v = model.variable_index(q.variable);
  if (v < 0)
    r.fail(place.field("variable"), "no variable '" + q.variable +
                                        "' in the model (the names of kessel simulate's "
                                        "variable-based output: pressure:, flow:, Vc:, ...)");
  q.first = static_cast<int>(cfg.observables.size());
  if (q.stat == "waveform") {
    const double T = problem.loaded.settings.cardiac_period;
    for (std::size_t k = 0; k < q.times.size(); ++k) {
      if (q.times[k] < 0.0 || q.times[k] > T)
        r.fail(place.time(k), "must lie in the cardiac cycle [0, " + io::format_number(T) + "] s");
      if (k > 0 && !(q.times[k] > q.times[k - 1]))
        r.fail(place.time(k), "times must be strictly increasing");
      cfg.observables.push_back({v, lpn::Statistic::kAt, q.times[k]});
      cfg.observable_names.push_back("waveform:" + q.variable + "@" +
                                     io::format_number(q.times[k]));
    }
  } else {
    const auto s = scalar_statistic(q.stat);
    if (!s) r.fail(place.field("stat"), kStatChoices);
    cfg.observables.push_back({v, *s, 0.0});
    cfg.observable_names.push_back(q.stat + ":" + q.variable);
  }
  for (std::size_t k = static_cast<std::size_t>(q.first); k < cfg.observables.size(); ++k)
    if (!seen.insert(cfg.observable_names[k]).second)
      r.fail(path, cfg.observable_names[k] + " is observed twice");
  cfg.quantities.push_back(std::move(q));
}

const char* const kSigmaRule = "σ must be >= 1e-100";

// A quantity's σ: one number, or (waveform) one per time.
void read_sigma(const Reader& r, const json& s, const std::string& path, std::size_t n,
                std::vector<double>& out) {
  std::vector<double> sigma =
      s.is_array() ? r.numbers(s, path) : std::vector<double>(n, r.number(s, path));
  if (sigma.size() != n)
    r.fail(path,
           "needs one σ per time (" + std::to_string(n) + "), got " + std::to_string(sigma.size()));
  for (std::size_t k = 0; k < n; ++k)
    if (!(sigma[k] >= kMinSigma)) r.fail(s.is_array() ? at(path, k) : path, kSigmaRule);
  out.insert(out.end(), sigma.begin(), sigma.end());
}

// One entry of observations.quantities; its given values (NaN where none) go to values.
void read_quantity(const Reader& r, const json& e, const std::string& path,
                   CalibrationProblem& problem, std::vector<double>& values,
                   std::set<std::string>& seen) {
  r.only_keys(e, path, kQuantityKeys);
  ObservationSpec q;
  q.variable = r.string(e, path, "variable");
  q.stat = e.contains("stat") ? r.string(e, path, "stat") : "mean";
  const bool waveform = q.stat == "waveform";
  if (waveform)
    q.times = r.numbers(r.member(e, path, "times"), path + ".times");
  else if (e.contains("times"))
    r.fail(path + ".times", "only a \"waveform\" has times");
  if (e.contains(waveform ? "value" : "values"))
    r.fail(path + (waveform ? ".value" : ".values"),
           waveform ? "a waveform has \"values\" (one per time)" : "a statistic has one \"value\"");
  const std::size_t n = waveform ? q.times.size() : 1;
  if (e.contains(waveform ? "values" : "value")) {
    const std::vector<double> v = waveform ? r.numbers(e.at("values"), path + ".values")
                                           : std::vector<double>{r.number(e, path, "value")};
    if (v.size() != n)
      r.fail(path + ".values", "needs one value per time (" + std::to_string(n) + "), got " +
                                   std::to_string(v.size()));
    values.insert(values.end(), v.begin(), v.end());
  } else {
    values.insert(values.end(), n, NAN);
  }
  q.sigma_given = e.contains("sigma");
  if (q.sigma_given)
    read_sigma(r, e.at("sigma"), path + ".sigma", n, problem.config.sigma);
  else
    problem.config.sigma.insert(problem.config.sigma.end(), n, NAN);
  add_quantity(r, problem, std::move(q), {path, {}}, seen);
}

// observations.data: rows grouped into quantities (a variable's waveform rows make one, in order).
void read_data_file(const std::string& path, CalibrationProblem& problem,
                    std::vector<double>& values, std::set<std::string>& seen) {
  const std::vector<io::MeasurementRow> rows = io::read_measurements(path);
  const Reader data(path);
  std::vector<std::pair<ObservationSpec, std::vector<const io::MeasurementRow*>>> groups;
  std::map<std::string, std::size_t> waveform_of;  // variable -> its group
  for (const auto& row : rows) {
    const std::string where = "line " + std::to_string(row.line);
    const bool waveform = row.stat == "waveform";
    if (!waveform && !scalar_statistic(row.stat)) data.fail(where + ", column stat", kStatChoices);
    if (waveform == std::isnan(row.time))
      data.fail(where + ", column time",
                waveform ? "a waveform row needs its time" : "only waveform rows have a time");
    if (!(row.sigma >= kMinSigma)) data.fail(where + ", column sigma", kSigmaRule);
    const auto [it, fresh] =
        waveform_of.emplace(waveform ? row.variable : std::string(), groups.size());
    if (!waveform || fresh) groups.push_back({{row.variable, row.stat, {}, true, 0}, {}});
    auto& group = groups[waveform ? it->second : groups.size() - 1];
    if (waveform) group.first.times.push_back(row.time);
    group.second.push_back(&row);
  }
  for (auto& [q, members] : groups) {
    QuantityPlace place{"line " + std::to_string(members.front()->line), {}};
    for (const auto* row : members) {
      values.push_back(row->value);
      problem.config.sigma.push_back(row->sigma);
      place.time_lines.push_back(row->line);
    }
    add_quantity(data, problem, std::move(q), place, seen);
  }
}

// Default: min and max inlet pressure, mean flow into every outlet (RCR outlets in the object
// form).
void default_quantities(const Reader& r, CalibrationProblem& problem, std::vector<double>& values,
                        std::set<std::string>& seen) {
  const lpn::Model& model = *problem.loaded.model;
  int inlet = -1;
  for (int node = 0; node < static_cast<int>(model.node_names().size()) && inlet < 0; ++node) {
    const int up = model.node_upstream(node);
    if (up >= 0 && model.category(up) == lpn::Category::kBoundaryCondition) inlet = node;
  }
  if (inlet < 0) r.fail("observations", "the model has no inlet boundary condition");
  const std::string p_in = model.pressure_name(inlet);
  std::vector<std::string> flows;
  const bool rcr_only = problem.config.kind != "list";
  for (int i = 0; i < model.num_elements(); ++i) {
    const lpn::Element& e = model.element(i);
    if (model.category(i) != lpn::Category::kBoundaryCondition || e.inlet_nodes().empty()) continue;
    if (rcr_only && problem.loaded.network.blocks[static_cast<std::size_t>(i)].type != "RCR")
      continue;
    flows.push_back(model.flow_name(e.inlet_nodes()[0]));
  }
  std::vector<ObservationSpec> qs = {{p_in, "min", {}, false, 0}, {p_in, "max", {}, false, 0}};
  for (const auto& f : flows) qs.push_back({f, "mean", {}, false, 0});
  for (auto& q : qs) {
    add_quantity(r, problem, std::move(q), {"observations", {}}, seen);
    values.push_back(NAN);
    problem.config.sigma.push_back(NAN);
  }
}

// The observed values: per quantity, observations.values (flat), or from_model.
void read_values(const Reader& r, const json& obs, CalibrationProblem& problem,
                 std::vector<double>& given) {
  auto& cfg = problem.config;
  const std::size_t m = cfg.observables.size();
  const bool any_given =
      std::any_of(given.begin(), given.end(), [](double v) { return !std::isnan(v); });
  if (cfg.from_model) {
    if (obs.contains("values") || any_given)
      r.fail(obs.contains("values") ? "observations.values" : "observations",
             "give either observed values or from_model, not both");
    cfg.values.assign(m, 0.0);
    return;
  }
  if (obs.contains("values")) {
    if (any_given) r.fail("observations.values", "the quantities carry their own values");
    const json& vs = obs.at("values");
    if (!vs.is_array() || vs.size() != m)
      r.fail("observations.values", "needs " + std::to_string(m) +
                                        " values (one per observed value), got " +
                                        std::to_string(vs.is_array() ? vs.size() : 0));
    for (std::size_t k = 0; k < m; ++k)
      cfg.values.push_back(r.number(vs[k], at("observations.values", k)));
    return;
  }
  for (std::size_t k = 0; k < cfg.quantities.size(); ++k)
    if (std::isnan(given[static_cast<std::size_t>(cfg.quantities[k].first)]))
      r.fail(obs.contains("quantities")
                 ? at("observations.quantities", k) +
                       (cfg.quantities[k].stat == "waveform" ? ".values" : ".value")
                 : "observations.values",
             "missing observed value: give the quantities' values (with sigma), "
             "observations.values or from_model");
  cfg.values = given;
}

void read_observations(const Reader& r, const json& obs, CalibrationProblem& problem) {
  r.only_keys(obs, "observations", kObservationKeys);
  auto& cfg = problem.config;
  if (obs.contains("from_model")) {
    const json& fm = obs.at("from_model");
    if (fm.is_string()) {
      cfg.data_model_written = fm.get<std::string>();
      cfg.data_model_path = resolve_path(cfg.file, cfg.data_model_written);
      io::check_named_file(cfg.data_model_path, cfg.file, "observations.from_model");
      cfg.from_model = true;
    } else if (fm.is_boolean()) {
      cfg.from_model = fm.get<bool>();
    } else {
      r.fail("observations.from_model", "must be true, false or the path of a model file");
    }
  }
  if (obs.contains("snr")) cfg.snr = r.number(obs.at("snr"), "observations.snr");
  if (!(cfg.snr > 0.0 && cfg.snr <= 1e24))  // σ = |y|/√SNR ≥ 1e-12·|y|, above the solve's own error
    r.fail("observations.snr", "must be > 0 and at most 1e24");
  std::vector<double> given;
  std::set<std::string> seen;
  if (obs.contains("quantities") && obs.contains("data"))
    r.fail("observations.data", "give either quantities or a data file, not both");
  if (obs.contains("quantities")) {
    const json& qs = obs.at("quantities");
    if (!qs.is_array() || qs.empty())
      r.fail("observations.quantities", "must be a non-empty array");
    for (std::size_t k = 0; k < qs.size(); ++k)
      read_quantity(r, qs[k], at("observations.quantities", k), problem, given, seen);
  } else if (obs.contains("data")) {
    cfg.data_file_written = r.string(obs.at("data"), "observations.data");
    const std::string data = resolve_path(cfg.file, cfg.data_file_written);
    io::check_named_file(data, cfg.file, "observations.data");
    read_data_file(data, problem, given, seen);
  } else {
    default_quantities(r, problem, given, seen);
  }
  read_values(r, obs, problem, given);
}

// ---- smc ----

// smc.mcmc_steps, when fixed: moves per particle per stage (the adaptive rule stops far below).
constexpr int kMaxMcmcSteps = 10000;

// A coarse-grid step factor (smc.coarse_grid): "auto" or true, false/0 (off) or k ≥ 2, the
// coarse grid keeping ≥ 10 steps. Auto: k = min(16, steps per cycle / 50), off below 2.
int read_grid_factor(const Reader& r, const json& sm, const std::string& key, int steps) {
  constexpr int kAutoFactor = 16, kAutoMinSteps = 50, kMinSteps = 10;
  int k = std::min(kAutoFactor, steps / kAutoMinSteps);
  if (sm.contains(key)) {
    const json& v = sm.at(key);
    const std::string path = "smc." + key;
    if (v.is_boolean()) {
      if (!v.get<bool>()) k = 0;
    } else if (!(v.is_string() && v.get<std::string>() == "auto")) {
      if (!v.is_number_integer() || v.get<long>() < 0 || v.get<long>() == 1)
        r.fail(path, "must be \"auto\" (or true), false (or 0) or a step factor k >= 2");
      k = static_cast<int>(std::min<long>(v.get<long>(), steps + 1));
      if (k > 0 && steps / k < kMinSteps)
        r.fail(path, "k = " + std::to_string(k) + " leaves " + std::to_string(steps / k) +
                         " time steps per cardiac cycle (the model has " + std::to_string(steps) +
                         "); at least " + std::to_string(kMinSteps) + " are needed");
    }
  }
  return k >= 2 ? k : 0;
}

// smc.coarse_grid or its aliases (kCoarseGridAliases); those given must agree.
int read_coarse_grid(const Reader& r, const json& sm, int steps) {
  std::string first;
  int k = read_grid_factor(r, sm, "coarse_grid", steps);  // "auto" when absent
  if (sm.contains("coarse_grid")) first = "coarse_grid";
  for (const std::string& alias : kCoarseGridAliases) {
    if (!sm.contains(alias)) continue;
    const int v = read_grid_factor(r, sm, alias, steps);
    if (!first.empty() && v != k)
      r.fail("smc." + alias, "k = " + std::to_string(v) + " differs from smc." + first + "'s k = " +
                                 std::to_string(k) + " (they name one option, smc.coarse_grid)");
    if (first.empty()) first = alias;
    k = v;
  }
  return k;
}

// A seed: an integer in [0, 2^64), as a JSON integer or an integral number up to 2^53.
std::uint64_t read_seed(const Reader& r, const json& v) {
  if (v.is_number_unsigned()) return v.get<std::uint64_t>();
  if (v.is_number_integer() && v.get<std::int64_t>() >= 0)
    return static_cast<std::uint64_t>(v.get<std::int64_t>());
  const double x = v.is_number() ? v.get<double>() : -1.0;
  if (!(x >= 0.0 && x <= 9007199254740992.0 && std::floor(x) == x))
    r.fail("smc.seed", "must be a non-negative integer");
  return static_cast<std::uint64_t>(x);
}

// smc.runs (K) and the particles per run: smc.particles_per_run, or smc.particles / K (the total).
void read_runs(const Reader& r, const json& sm, CalibrationConfig& cfg) {
  constexpr int kMaxRuns = 64;
  cfg.runs = sm.contains("runs") ? r.integer(sm.at("runs"), "smc.runs", 1) : 4;
  if (cfg.runs > kMaxRuns) r.fail("smc.runs", "must be at most " + std::to_string(kMaxRuns));
  if (sm.contains("particles_per_run")) {
    if (sm.contains("particles"))
      r.fail("smc.particles_per_run", "give smc.particles (the total) or smc.particles_per_run, not both");
    cfg.smc.particles = r.integer(sm.at("particles_per_run"), "smc.particles_per_run", 1);
    if (static_cast<double>(cfg.smc.particles) * cfg.runs > 1e9)
      r.fail("smc.particles_per_run", "times smc.runs must be at most 1e9 particles");
    return;
  }
  const int total = sm.contains("particles") ? r.integer(sm.at("particles"), "smc.particles", 1) : 10000;
  if (total / cfg.runs < 2)
    r.fail("smc.particles", std::to_string(total) + " particles leave fewer than 2 to each of the " +
                                std::to_string(cfg.runs) + " runs (smc.runs)");
  cfg.smc.particles = total / cfg.runs;
}

void read_sampler_options(const Reader& r, const json& sm, smc::SmcOptions& o) {
  if (sm.contains("ess_target")) o.ess_target = r.number(sm.at("ess_target"), "smc.ess_target");
  // SmcOptions::validate checks it too, for callers of the library; here the message names the key.
  if (!(o.ess_target > 0.0 && o.ess_target < 1.0)) r.fail("smc.ess_target", "must lie in (0, 1)");
  if (sm.contains("resampling") &&
      !smc::parse_resampling_scheme(r.string(sm.at("resampling"), "smc.resampling"), &o.resampling))
    r.fail("smc.resampling", "must be systematic, stratified, multinomial or residual");
  if (sm.contains("kernel") &&
      !smc::parse_kernel_type(r.string(sm.at("kernel"), "smc.kernel"), &o.kernel))
    r.fail("smc.kernel", "unknown kernel '" + sm.at("kernel").dump() + "'");
  if (sm.contains("mcmc_steps")) {
    const json& m = sm.at("mcmc_steps");
    if (m.is_string() && m.get<std::string>() == "adaptive")
      o.mcmc_steps = 0;
    else
      o.mcmc_steps = r.integer(m, "smc.mcmc_steps", 1);
    if (o.mcmc_steps > kMaxMcmcSteps)
      r.fail("smc.mcmc_steps", "must be at most " + std::to_string(kMaxMcmcSteps) + " moves per stage");
  }
  if (sm.contains("waste_free")) {
    o.waste_free = r.integer(sm.at("waste_free"), "smc.waste_free", 0);
    if (o.waste_free == 1) r.fail("smc.waste_free", "must be 0 (standard stages) or a chain length of at least 2");
    if (o.waste_free > o.particles / 2)
      r.fail("smc.waste_free", "must be at most half of a run's particles, " + std::to_string(o.particles / 2) +
                                   " (" + std::to_string(o.particles) + " particles per run)");
    if (o.waste_free > 0 && o.mcmc_steps > 0)
      r.fail("smc.mcmc_steps", "must be \"adaptive\" with waste-free stages (smc.waste_free = " +
                                   std::to_string(o.waste_free) + " makes P - 1 moves per stage)");
  }
  if (sm.contains("seed")) o.seed = read_seed(r, sm.at("seed"));
}

void read_smc(const Reader& r, const json& sm, CalibrationProblem& problem, int threads) {
  r.only_keys(sm, "smc", kSmcKeys);
  auto& cfg = problem.config;
  auto& o = cfg.smc;
  read_runs(r, sm, cfg);
  read_sampler_options(r, sm, o);
  const int steps = problem.loaded.settings.number_of_time_pts_per_cardiac_cycle - 1;
  cfg.coarse_grid = read_coarse_grid(r, sm, steps);
  cfg.surrogate_tempering = r.boolean(sm, "smc", "surrogate_tempering", cfg.coarse_grid > 0);
  if (cfg.surrogate_tempering && cfg.coarse_grid == 0)
    r.fail("smc.surrogate_tempering", "needs the surrogate of smc.coarse_grid, which is off");
  o.surrogate_tempering = cfg.surrogate_tempering;
  o.threads = threads > 0 ? threads : 0;
  if (sm.contains("threads") && threads <= 0) {
    o.threads = r.integer(sm.at("threads"), "smc.threads", 0);
    if (o.threads > kMaxThreads) r.fail("smc.threads", "must be at most " + std::to_string(kMaxThreads));
  }
  std::string why;
  if (!o.validate(&why)) r.fail("smc", why);
}

json parameters_json(const CalibrationConfig& cfg) {
  if (cfg.kind != "list") {
    json groups = json::array(), prior = json::array();
    for (const auto& p : cfg.parameters) {
      groups.push_back(p.blocks);
      prior.push_back({{"type", "uniform"}, {"lower", p.prior.lower}, {"upper", p.prior.upper}});
    }
    return {{"kind", cfg.kind}, {"groups", groups}, {"prior", prior}};
  }
  json list = json::array();
  for (const auto& p : cfg.parameters) {
    json e = {{"name", p.element_parameter},
              {"transform", p.transform},
              {"prior", marginal_json(p.prior)}};
    if (p.blocks.size() == 1)
      e["block"] = p.blocks[0];
    else
      e["blocks"] = p.blocks;
    list.push_back(e);
  }
  return list;
}

}  // namespace

std::string resolve_path(const std::string& config_file, const std::string& p) {
  const fs::path path(p);
  if (path.is_absolute()) return p;
  return (fs::path(config_file).parent_path() / path).lexically_normal().string();
}

CalibrationProblem read_calibration_problem(const json& cfg, const std::string& file, int threads,
                                            const json* model) {
  const Reader r(file);
  CalibrationProblem problem;
  auto& c = problem.config;
  c.file = file;
  c.source = cfg;
  c.threads_requested = threads;
  r.only_keys(cfg, "", kCalibrateKeys);
  c.model_written = r.string(cfg, "", "model");
  c.model_path = resolve_path(file, c.model_written);
  if (model == nullptr) io::check_named_file(c.model_path, file, "model");
  problem.loaded = model != nullptr ? io::load_model(*model, c.model_path) : io::load_model_file(c.model_path);
  const json params = cfg.contains("parameters") ? cfg.at("parameters") : json::object();
  if (params.is_array())
    read_list_parameters(r, params, problem);
  else
    read_object_parameters(r, params, problem);
  read_observations(r, cfg.contains("observations") ? cfg.at("observations") : json::object(),
                    problem);
  read_smc(r, cfg.contains("smc") ? cfg.at("smc") : json::object(), problem, threads);
  if (cfg.contains("output")) c.output = r.string(cfg.at("output"), "output");
  c.output_written = c.output;
  c.output = resolve_path(file, c.output);
  try {
    (void)io::output_file(c.output);
  } catch (const io::InputError& e) {
    r.fail("output", c.output + ": " + e.problem());
  }
  return problem;
}

smc::IndependentPrior make_prior(const CalibrationConfig& cfg) {
  std::vector<smc::Marginal> marginals;
  for (const auto& p : cfg.parameters) marginals.push_back(p.prior);
  return smc::IndependentPrior(marginals);
}

json resolved_config(const CalibrationConfig& cfg) {
  json quantities = json::array();
  for (const auto& q : cfg.quantities) {
    json e = {{"variable", q.variable}, {"stat", q.stat}};
    if (q.stat == "waveform") e["times"] = q.times;
    if (q.sigma_given) {
      const auto first = cfg.sigma.begin() + q.first;
      e["sigma"] = std::vector<double>(first, first + q.size());
    }
    quantities.push_back(e);
  }
  json from_model = cfg.from_model;
  if (!cfg.data_model_written.empty()) from_model = cfg.data_model_written;
  json observations = {{"quantities", quantities},
                       {"values", cfg.values},
                       {"from_model", from_model},
                       {"snr", cfg.snr}};
  if (!cfg.data_file_written.empty()) observations["data"] = cfg.data_file_written;
  const auto& o = cfg.smc;
  return {{"model", cfg.model_written},
          {"parameters", parameters_json(cfg)},
          {"observations", observations},
          {"smc",
           {{"particles", o.particles * cfg.runs},
            {"runs", cfg.runs},
            {"ess_target", o.ess_target},
            {"resampling", std::string(smc::to_string(o.resampling))},
            {"kernel", std::string(smc::to_string(o.kernel))},
            {"mcmc_steps", o.mcmc_steps == 0 ? json("adaptive") : json(o.mcmc_steps)},
            {"waste_free", o.waste_free},
            {"seed", o.seed},
            {"coarse_grid", cfg.coarse_grid},
            {"surrogate_tempering", cfg.surrogate_tempering}}},
          {"output", cfg.output_written}};
}

}  // namespace kessel::app
