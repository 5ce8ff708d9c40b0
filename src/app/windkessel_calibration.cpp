#include "app/windkessel_calibration.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numbers>
#include <set>

#include "io/input_error.hpp"
#include "io/json_fields.hpp"
#include "lpn/elements/rcr_bc.hpp"
#include "smc/resampling.hpp"

namespace kessel::app {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

class ConfigReader {
 public:
  explicit ConfigReader(std::string file) : file_(std::move(file)) {}
  [[noreturn]] void fail(const std::string& path, const std::string& problem) const {
    throw io::InputError(file_, path, problem);
  }
  void only_keys(const json& obj, const std::string& path, const std::set<std::string>& keys) const {
    io::require_known_keys(obj, file_, path, keys);
  }
  double number(const json& v, const std::string& path) const {
    if (!v.is_number() || !std::isfinite(v.get<double>())) fail(path, "must be a finite number");
    return v.get<double>();
  }
  std::string string(const json& v, const std::string& path) const {
    if (!v.is_string()) fail(path, "must be a string");
    return v.get<std::string>();
  }
  const std::string& file() const { return file_; }

 private:
  std::string file_;
};

std::string resolve_path(const std::string& config_file, const std::string& p) {
  const fs::path path(p);
  if (path.is_absolute()) return p;
  return (fs::path(config_file).parent_path() / path).lexically_normal().string();
}

void read_prior(const ConfigReader& r, const json& prior, const std::string& path,
                std::vector<ParameterGroup>& groups) {
  auto box = [&](const json& b, const std::string& bpath, ParameterGroup& g) {
    r.only_keys(b, bpath, {"type", "lower", "upper"});
    if (b.contains("type") && r.string(b.at("type"), bpath + ".type") != "uniform")
      r.fail(bpath + ".type", "only \"uniform\" priors are supported");
    if (b.contains("lower")) g.lower = r.number(b.at("lower"), bpath + ".lower");
    if (b.contains("upper")) g.upper = r.number(b.at("upper"), bpath + ".upper");
    if (!(g.lower < g.upper)) r.fail(bpath, "lower must be < upper");
  };
  if (prior.is_array()) {
    if (prior.size() != groups.size())
      r.fail(path, "needs one box per group (" + std::to_string(groups.size()) + "), got " +
                       std::to_string(prior.size()));
    for (std::size_t k = 0; k < groups.size(); ++k)
      box(prior[k], path + "[" + std::to_string(k) + "]", groups[k]);
  } else {
    for (auto& g : groups) box(prior, path, g);
  }
}

}  // namespace

WindkesselCalibration::WindkesselCalibration(const json& cfg, const std::string& file,
                                             int threads) {
  ConfigReader r(file);
  config_.file = file;
  r.only_keys(cfg, "", {"model", "parameters", "observations", "smc", "output"});
  if (!cfg.contains("model")) r.fail("model", "missing required key 'model'");
  config_.model_written = r.string(cfg.at("model"), "model");
  config_.model_path = resolve_path(file, config_.model_written);
  loaded_ = io::load_model_file(config_.model_path);
  forward_ = std::make_unique<lpn::ForwardModel>(*loaded_.model, loaded_.settings);
  const auto& outlets = forward_->windkessels();
  if (outlets.empty()) r.fail("model", "the model has no RCR outlet to calibrate");

  // Parameters: groups of RCR outlets and their prior boxes.
  const json params = cfg.value("parameters", json::object());
  r.only_keys(params, "parameters", {"kind", "groups", "prior"});
  if (params.contains("kind")) config_.kind = r.string(params.at("kind"), "parameters.kind");
  if (config_.kind != "log_total_resistance" && config_.kind != "log_scale")
    r.fail("parameters.kind", "must be \"log_total_resistance\" or \"log_scale\"");
  const bool log_scale = config_.kind == "log_scale";
  if (params.contains("groups")) {
    const json& gs = params.at("groups");
    if (!gs.is_array() || gs.empty()) r.fail("parameters.groups", "must be a non-empty array");
    std::set<int> used;
    for (std::size_t k = 0; k < gs.size(); ++k) {
      const std::string gpath = "parameters.groups[" + std::to_string(k) + "]";
      if (!gs[k].is_array() || gs[k].empty()) r.fail(gpath, "must be a non-empty array of RCR names");
      ParameterGroup g;
      for (std::size_t m = 0; m < gs[k].size(); ++m) {
        const std::string mpath = gpath + "[" + std::to_string(m) + "]";
        const std::string name = r.string(gs[k][m], mpath);
        int found = -1;
        for (std::size_t o = 0; o < outlets.size(); ++o)
          if (outlets[o].name == name) found = static_cast<int>(o);
        if (found < 0) r.fail(mpath, "'" + name + "' is not an RCR outlet of " + config_.model_path);
        if (!used.insert(found).second) r.fail(mpath, "'" + name + "' is in more than one group");
        g.outlets.push_back(found);
        g.name += (g.name.empty() ? "" : "+") + name;
      }
      if (g.outlets.size() > 1 && !log_scale)
        r.fail(gpath, "a group of several outlets needs \"kind\": \"log_scale\"");
      config_.groups.push_back(g);
    }
  } else {
    for (std::size_t o = 0; o < outlets.size(); ++o)
      config_.groups.push_back({outlets[o].name, {static_cast<int>(o)}, 0.0, 0.0});
  }
  for (auto& g : config_.groups) {
    g.lower = log_scale ? -1.0 : 7.0;  // svSuperEstimator's range for ln(Rp + Rd)
    g.upper = log_scale ? 1.0 : 13.0;
  }
  if (params.contains("prior")) read_prior(r, params.at("prior"), "parameters.prior", config_.groups);

  // Observations: by default min/max inlet pressure and mean flow into every RCR outlet.
  const json obs = cfg.value("observations", json::object());
  r.only_keys(obs, "observations", {"quantities", "values", "from_model", "snr"});
  const lpn::Model& model = *loaded_.model;
  if (obs.contains("quantities")) {
    const json& qs = obs.at("quantities");
    if (!qs.is_array() || qs.empty()) r.fail("observations.quantities", "must be a non-empty array");
    for (std::size_t k = 0; k < qs.size(); ++k) {
      const std::string qpath = "observations.quantities[" + std::to_string(k) + "]";
      r.only_keys(qs[k], qpath, {"variable", "stat"});
      if (!qs[k].contains("variable")) r.fail(qpath, "missing required key 'variable'");
      ObservableSpec q{r.string(qs[k].at("variable"), qpath + ".variable"),
                       qs[k].contains("stat") ? r.string(qs[k].at("stat"), qpath + ".stat") : "mean",
                       {}};
      q.observable.variable = model.variable_index(q.variable);
      if (q.observable.variable < 0 ||
          (q.variable.rfind("pressure:", 0) != 0 && q.variable.rfind("flow:", 0) != 0))
        r.fail(qpath + ".variable", "no pressure or flow variable '" + q.variable + "' in the model");
      if (q.stat == "min") q.observable.statistic = lpn::Statistic::kMin;
      else if (q.stat == "max") q.observable.statistic = lpn::Statistic::kMax;
      else if (q.stat == "mean") q.observable.statistic = lpn::Statistic::kMean;
      else r.fail(qpath + ".stat", "must be \"min\", \"max\" or \"mean\"");
      config_.quantities.push_back(q);
    }
  } else {
    int inlet = -1;
    for (int node = 0; node < static_cast<int>(model.node_names().size()) && inlet < 0; ++node) {
      const int up = model.node_upstream(node);
      if (up >= 0 && model.category(up) == lpn::Category::kBoundaryCondition) inlet = node;
    }
    if (inlet < 0) r.fail("observations", "the model has no inlet boundary condition");
    const std::string p_in = model.variable_names()[model.node_pressure(inlet)];
    config_.quantities.push_back({p_in, "min", {model.node_pressure(inlet), lpn::Statistic::kMin}});
    config_.quantities.push_back({p_in, "max", {model.node_pressure(inlet), lpn::Statistic::kMax}});
    for (const auto& o : outlets) {
      const int node = model.element(o.element).inlet_nodes()[0];
      config_.quantities.push_back({model.variable_names()[model.node_flow(node)], "mean",
                                    {model.node_flow(node), lpn::Statistic::kMean}});
    }
  }
  for (const auto& q : config_.quantities) observables_.push_back(q.observable);
  if (obs.contains("from_model")) {
    const json& fm = obs.at("from_model");
    if (fm.is_string()) {
      config_.data_model_written = fm.get<std::string>();
      config_.data_model_path = resolve_path(file, config_.data_model_written);
      config_.from_model = true;
    } else if (fm.is_boolean()) {
      config_.from_model = fm.get<bool>();
    } else {
      r.fail("observations.from_model", "must be true, false or the path of a model file");
    }
  }
  if (obs.contains("snr")) config_.snr = r.number(obs.at("snr"), "observations.snr");
  if (!(config_.snr > 0.0)) r.fail("observations.snr", "must be > 0");

  // SMC settings.
  const json sm = cfg.value("smc", json::object());
  r.only_keys(sm, "smc", kSmcKeys);
  auto& o = config_.smc;
  if (sm.contains("particles")) o.particles = static_cast<int>(r.number(sm.at("particles"), "smc.particles"));
  if (sm.contains("ess_target")) o.ess_target = r.number(sm.at("ess_target"), "smc.ess_target");
  if (sm.contains("resampling") &&
      !smc::parse_resampling_scheme(r.string(sm.at("resampling"), "smc.resampling"), &o.resampling))
    r.fail("smc.resampling", "must be systematic, stratified, multinomial or residual");
  if (sm.contains("kernel") && !smc::parse_kernel_type(r.string(sm.at("kernel"), "smc.kernel"), &o.kernel))
    r.fail("smc.kernel", "unknown kernel '" + sm.at("kernel").dump() + "'");
  if (sm.contains("mcmc_steps")) {
    const json& m = sm.at("mcmc_steps");
    if (m.is_string() && m.get<std::string>() == "adaptive") o.mcmc_steps = 0;
    else o.mcmc_steps = static_cast<int>(r.number(m, "smc.mcmc_steps"));
  }
  if (sm.contains("warm_start")) {
    if (!sm.at("warm_start").is_boolean()) r.fail("smc.warm_start", "must be true or false");
    config_.warm_start = sm.at("warm_start").get<bool>();
  }
  read_coarse_grids(sm);
  config_.surrogate_tempering = config_.delayed_acceptance > 0;
  if (sm.contains("surrogate_tempering")) {
    if (!sm.at("surrogate_tempering").is_boolean()) r.fail("smc.surrogate_tempering", "must be true or false");
    config_.surrogate_tempering = sm.at("surrogate_tempering").get<bool>();
    if (config_.surrogate_tempering && config_.delayed_acceptance == 0)
      r.fail("smc.surrogate_tempering", "needs the surrogate of smc.delayed_acceptance, which is off");
  }
  o.surrogate_tempering = config_.surrogate_tempering;
  if (sm.contains("seed")) o.seed = static_cast<std::uint64_t>(r.number(sm.at("seed"), "smc.seed"));
  o.threads = threads > 0 ? threads : 0;
  if (sm.contains("threads") && threads <= 0) o.threads = static_cast<int>(r.number(sm.at("threads"), "smc.threads"));
  std::string why;
  if (!o.validate(&why)) r.fail("smc", why);
  if (cfg.contains("output")) config_.output = r.string(cfg.at("output"), "output");
  config_.output_written = config_.output;
  config_.output = resolve_path(file, config_.output);

  // Warm starts while a cloud's payloads stay small (≤ kMaxPayload doubles per particle).
  constexpr std::size_t kMaxPayload = 4096;
  const std::size_t lpn_payload = lpn::payload_size(model);
  if (config_.warm_start && lpn_payload > 0 && lpn_payload <= kMaxPayload)
    lpn_payload_ = static_cast<int>(lpn_payload);

  // Per-thread scratch, then the data (synthetic ones from the file's own values).
  const int n_threads = smc::resolve_threads(o.threads);
  scratch_.resize(static_cast<std::size_t>(n_threads));
  for (auto& s : scratch_) {
    s.ws = std::make_unique<lpn::Workspace>(model);
    s.params = forward_->defaults();
    s.out.assign(observables_.size(), 0.0);
  }
  if (config_.from_model) {
    if (obs.contains("values")) r.fail("observations.values", "give either values or from_model, not both");
    config_.values.assign(observables_.size(), 0.0);
    if (config_.data_model_path.empty()) {
      truth_ = file_theta();
      if (!observe(truth_.data(), 0, config_.values.data()))
        r.fail("model", "the model fails to simulate at its own Windkessel values");
    } else {
      synthesize_from();
    }
  } else {
    if (!obs.contains("values")) r.fail("observations.values", "give the observed values or set from_model");
    const json& vs = obs.at("values");
    if (!vs.is_array() || vs.size() != observables_.size())
      r.fail("observations.values", "needs " + std::to_string(observables_.size()) +
                                        " values (one per quantity), got " +
                                        std::to_string(vs.is_array() ? vs.size() : 0));
    for (std::size_t k = 0; k < vs.size(); ++k)
      config_.values.push_back(r.number(vs[k], "observations.values[" + std::to_string(k) + "]"));
  }
  for (double y : config_.values) {
    const double s = std::fabs(y) / std::sqrt(config_.snr);
    if (!(s > 0.0)) r.fail("observations.values", "an observed value of 0 has no noise scale (σ = |y|/√SNR)");
    sigma_.push_back(s);
    log_normalizer_ -= std::log(s * std::sqrt(2.0 * std::numbers::pi));
  }

  // The resolved config, stored in the output for reproducibility.
  json groups = json::array(), prior = json::array(), quantities = json::array();
  for (const auto& g : config_.groups) {
    json names = json::array();
    for (int k : g.outlets) names.push_back(outlets[static_cast<std::size_t>(k)].name);
    groups.push_back(names);
    prior.push_back({{"type", "uniform"}, {"lower", g.lower}, {"upper", g.upper}});
  }
  for (const auto& q : config_.quantities) quantities.push_back({{"variable", q.variable}, {"stat", q.stat}});
  json from_model = config_.from_model;
  if (!config_.data_model_written.empty()) from_model = config_.data_model_written;
  config_.resolved = {
      {"model", config_.model_written},
      {"parameters", {{"kind", config_.kind}, {"groups", groups}, {"prior", prior}}},
      {"observations", {{"quantities", quantities}, {"values", config_.values},
                        {"from_model", from_model}, {"snr", config_.snr}}},
      {"smc", {{"particles", o.particles}, {"ess_target", o.ess_target},
               {"resampling", std::string(smc::to_string(o.resampling))},
               {"kernel", std::string(smc::to_string(o.kernel))},
               {"mcmc_steps", o.mcmc_steps == 0 ? json("adaptive") : json(o.mcmc_steps)},
               {"seed", o.seed}, {"warm_start", config_.warm_start},
               {"delayed_acceptance", config_.delayed_acceptance},
               {"two_grid", config_.two_grid},
               {"surrogate_tempering", config_.surrogate_tempering}}},
      {"output", config_.output_written}};
}

// The surrogate ℓ̃ of delayed acceptance: the calibration's own likelihood on the coarse grid.
class WindkesselCalibration::Coarse final : public smc::LogLikelihood {
 public:
  explicit Coarse(const WindkesselCalibration& full) : full_(full) {}
  double evaluate(const double* theta, int d, int thread_id) const override {
    return evaluate_warm(theta, d, thread_id, nullptr, nullptr);
  }
  // With a handoff, the coarse solve at the full solve's tolerance leaves its transfer in payload.
  double evaluate_warm(const double* theta, int /*d*/, int thread_id, const double* /*parent*/,
                       double* payload) const override {
    std::vector<double>& out = full_.scratch_[static_cast<std::size_t>(thread_id)].out;
    // With a handoff ℓ̃ is always the full-tolerance coarse solve (one function of θ, also where
    // nothing is handed on, e.g. the refill on resume); the transfer then goes to scratch.
    double* transfer = payload;
    if (handoff_size() > 0 && transfer == nullptr) {
      std::vector<double>& scratch = full_.scratch_[static_cast<std::size_t>(thread_id)].transfer;
      scratch.resize(static_cast<std::size_t>(handoff_size()));
      transfer = scratch.data();
    }
    if (!full_.observe_coarse(theta, thread_id, out.data(), handoff_size() > 0 ? transfer : nullptr))
      return -INFINITY;
    return full_.log_likelihood_of(out.data());
  }
  int handoff_size() const override { return full_.handoff_size_; }

 private:
  const WindkesselCalibration& full_;
};

// A coarse-grid step factor (smc.delayed_acceptance, smc.two_grid): "auto" or true, false/0 (off)
// or k ≥ 2, the coarse grid keeping ≥ 10 steps. Auto: k = min(16, steps per cycle / 50), off below 2.
int WindkesselCalibration::read_grid_factor(const json& sm, const std::string& key) const {
  const ConfigReader r(config_.file);
  const int steps = loaded_.settings.number_of_time_pts_per_cardiac_cycle - 1;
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

// smc.delayed_acceptance: the surrogate ℓ̃ on every k-th step; smc.two_grid: the full solve starts
// from the periodic state on every k-th step (lpn/periodic.hpp, step 5).
void WindkesselCalibration::read_coarse_grids(const json& sm) {
  config_.two_grid = read_grid_factor(sm, "two_grid");
  periodic_.two_grid = config_.two_grid;
  const int k = read_grid_factor(sm, "delayed_acceptance");
  const int steps = loaded_.settings.number_of_time_pts_per_cardiac_cycle - 1;
  config_.delayed_acceptance = k >= 2 ? k : 0;
  if (config_.delayed_acceptance == 0) return;
  coarse_settings_ = loaded_.settings;
  coarse_settings_.number_of_time_pts_per_cardiac_cycle = steps / config_.delayed_acceptance + 1;
  // The coarse grid's own error is ~1e-3 on the observables: a tighter periodic state buys nothing.
  coarse_periodic_ = periodic_;
  coarse_periodic_.tolerance = 1e-3;
  coarse_periodic_.two_grid = 0;
  // The same coarse grid for both: the surrogate's solve (then at the full tolerance) hands its
  // periodic state to the full solve of the same θ. Not with warm starts (their own payloads).
  if (config_.two_grid == config_.delayed_acceptance && !config_.warm_start)
    handoff_size_ = static_cast<int>(lpn::transfer_size(*loaded_.model));
  coarse_ = std::make_unique<Coarse>(*this);
}

double WindkesselCalibration::surrogate_cost() const {
  return config_.delayed_acceptance > 0 ? 1.0 / config_.delayed_acceptance : 1.0;
}

// Synthetic data from another model file (e.g. a higher-fidelity surrogate): its observables at
// its own values; the truth is its Windkessel values in this parameterization.
void WindkesselCalibration::synthesize_from() {
  const ConfigReader r(config_.file);
  const std::string path = "observations.from_model";
  const io::LoadedModel source = io::load_model_file(config_.data_model_path);
  std::vector<lpn::Observable> observables;
  for (const auto& q : config_.quantities) {
    const int v = source.model->variable_index(q.variable);
    if (v < 0) r.fail(path, "no variable '" + q.variable + "' in " + config_.data_model_path);
    observables.push_back({v, q.observable.statistic});
  }
  lpn::Workspace ws(*source.model);
  const auto summary =
      lpn::simulate_periodic(*source.model, source.settings, source.model->default_parameters().data(),
                             periodic_, observables, ws, config_.values.data());
  if (summary.simulation.status != lpn::SolveStatus::kOk)
    r.fail(path, config_.data_model_path + " fails to simulate: " + summary.simulation.message());
  const lpn::ForwardModel src(*source.model, source.settings);
  const auto& p = src.defaults();
  const auto& file = forward_->defaults();
  for (const auto& g : config_.groups) {
    const auto& o = forward_->windkessels()[static_cast<std::size_t>(g.outlets[0])];
    const lpn::WindkesselOutlet* s = nullptr;
    for (const auto& so : src.windkessels())
      if (so.name == o.name) s = &so;
    if (s == nullptr) r.fail(path, config_.data_model_path + " has no RCR outlet '" + o.name + "'");
    const double total = p[s->Rp] + p[s->Rd];
    truth_.push_back(config_.kind == "log_scale" ? std::log(total / (file[o.Rp] + file[o.Rd]))
                                                 : std::log(total));
  }
}

std::vector<std::string> WindkesselCalibration::parameter_names() const {
  std::vector<std::string> names;
  for (const auto& g : config_.groups) names.push_back(g.name);
  return names;
}

std::vector<double> WindkesselCalibration::file_theta() const {
  std::vector<double> theta;
  const auto& p = forward_->defaults();
  for (const auto& g : config_.groups) {
    const auto& o = forward_->windkessels()[static_cast<std::size_t>(g.outlets[0])];
    theta.push_back(config_.kind == "log_scale" ? 0.0 : std::log(p[o.Rp] + p[o.Rd]));
  }
  return theta;
}

// Section 3.2.1: Rd/Rp and τ = Rd·C held at the file's values.
void WindkesselCalibration::apply(const double* theta, std::vector<double>& params) const {
  const auto& file = forward_->defaults();
  for (std::size_t g = 0; g < config_.groups.size(); ++g) {
    for (int k : config_.groups[g].outlets) {
      const auto& o = forward_->windkessels()[static_cast<std::size_t>(k)];
      const double Rp0 = file[o.Rp], Rd0 = file[o.Rd], tau = Rd0 * file[o.C];
      const double scale = config_.kind == "log_scale" ? std::exp(theta[g])
                                                       : std::exp(theta[g]) / (Rp0 + Rd0);
      const double Rd = Rd0 * scale;
      forward_->set_windkessel(params, k, Rp0 * scale, Rd > 0.0 ? tau / Rd : file[o.C], Rd);
    }
  }
}

bool WindkesselCalibration::observe(const double* theta, int thread_id, double* out,
                                    const lpn::PeriodicStart& start,
                                    lpn::PeriodicSummary* summary) const {
  Scratch& s = scratch_[static_cast<std::size_t>(thread_id)];
  apply(theta, s.params);
  const auto result = lpn::simulate_periodic(*loaded_.model, loaded_.settings, s.params.data(),
                                             periodic_, observables_, *s.ws, out, start);
  if (summary != nullptr) *summary = result;
  return result.simulation.status == lpn::SolveStatus::kOk;
}

bool WindkesselCalibration::observe_coarse(const double* theta, int thread_id, double* out,
                                           double* transfer) const {
  Scratch& s = scratch_[static_cast<std::size_t>(thread_id)];
  apply(theta, s.params);
  if (transfer != nullptr)
    return lpn::simulate_periodic_coarse(*loaded_.model, loaded_.settings, config_.delayed_acceptance,
                                         s.params.data(), periodic_, observables_, *s.ws, out, transfer)
               .simulation.status == lpn::SolveStatus::kOk;
  return lpn::simulate_periodic(*loaded_.model, coarse_settings_, s.params.data(), coarse_periodic_,
                                observables_, *s.ws, out)
             .simulation.status == lpn::SolveStatus::kOk;
}

double WindkesselCalibration::log_likelihood_of(const double* out) const {
  double ll = log_normalizer_;
  for (std::size_t k = 0; k < config_.values.size(); ++k) {
    const double z = (config_.values[k] - out[k]) / sigma_[k];
    ll -= 0.5 * z * z;
  }
  return ll;
}

// Payload layout (header): observables part, then the warm-start part at warm_offset().
int WindkesselCalibration::payload_size() const {
  return warm_offset() + (lpn_payload_ > 0 ? 1 + dimension() + lpn_payload_ : 0);
}

int WindkesselCalibration::warm_offset() const { return 1 + static_cast<int>(observables_.size()); }

const double* WindkesselCalibration::stored_observables(const double* payload) const {
  return payload != nullptr && payload[0] == 1.0 ? payload + 1 : nullptr;
}

void WindkesselCalibration::store_observables(bool ok, const double* out, double* payload) const {
  if (payload == nullptr) return;
  payload[0] = ok ? 1.0 : 0.0;
  for (std::size_t k = 0; k < observables_.size(); ++k) payload[1 + k] = ok ? out[k] : 0.0;
}

double WindkesselCalibration::evaluate(const double* theta, int d, int thread_id) const {
  return evaluate_warm(theta, d, thread_id, nullptr, nullptr);
}

double WindkesselCalibration::evaluate_warm(const double* theta, int d, int thread_id,
                                            const double* parent, double* payload) const {
  Scratch& s = scratch_[static_cast<std::size_t>(thread_id)];
  const bool has_warm = lpn_payload_ > 0;
  const double* warm_parent = has_warm && parent != nullptr ? parent + warm_offset() : nullptr;
  double* warm = has_warm && payload != nullptr ? payload + warm_offset() : nullptr;
  bool near = warm_parent != nullptr && warm_parent[0] == 1.0;
  for (int k = 0; k < d && near; ++k) near = std::fabs(theta[k] - warm_parent[1 + k]) <= kWarmReach;
  const lpn::PeriodicStart start{near ? warm_parent + 1 + d : nullptr,
                                 warm != nullptr ? warm + 1 + d : nullptr};
  lpn::PeriodicSummary summary;
  const bool ok = observe(theta, thread_id, s.out.data(), start, &summary);
  if (near) {
    ++warm_evaluations_;
    if (summary.warm_failed) ++warm_fallbacks_;
  }
  if (summary.transfer_failed) ++transfer_fallbacks_;
  store_observables(ok, s.out.data(), payload);
  if (warm != nullptr) {
    warm[0] = ok ? 1.0 : 0.0;
    const double* ref = summary.warm ? warm_parent + 1 : theta;  // where G and M come from
    for (int k = 0; k < d; ++k) warm[1 + k] = ref[k];
    if (!ok) std::fill(warm, payload + payload_size(), 0.0);
  }
  if (!ok) return -INFINITY;
  return log_likelihood_of(s.out.data());
}

double WindkesselCalibration::evaluate_handoff(const double* theta, int d, int thread_id,
                                               const double* parent, double* payload,
                                               const double* handoff) const {
  if (handoff == nullptr || handoff_size_ == 0) return evaluate_warm(theta, d, thread_id, parent, payload);
  Scratch& s = scratch_[static_cast<std::size_t>(thread_id)];
  apply(theta, s.params);
  const auto result = lpn::simulate_periodic_from(*loaded_.model, loaded_.settings, s.params.data(),
                                                  periodic_, observables_, *s.ws, s.out.data(), handoff);
  if (result.transfer_failed) ++transfer_fallbacks_;
  const bool ok = result.simulation.status == lpn::SolveStatus::kOk;
  store_observables(ok, s.out.data(), payload);
  if (!ok) return -INFINITY;
  return log_likelihood_of(s.out.data());
}

json WindkesselCalibration::model_json(const double* theta) const {
  std::vector<double> params = forward_->defaults();
  apply(theta, params);
  json doc = loaded_.json;
  for (auto& bc : doc.at("boundary_conditions")) {
    if (bc.value("bc_type", "") != "RCR") continue;
    for (const auto& o : forward_->windkessels()) {
      if (o.name != bc.at("bc_name").get<std::string>()) continue;
      bc["bc_values"]["Rp"] = params[static_cast<std::size_t>(o.Rp)];
      bc["bc_values"]["C"] = params[static_cast<std::size_t>(o.C)];
      bc["bc_values"]["Rd"] = params[static_cast<std::size_t>(o.Rd)];
    }
  }
  return doc;
}

}  // namespace kessel::app
