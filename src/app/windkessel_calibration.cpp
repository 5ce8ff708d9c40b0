#include "app/windkessel_calibration.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>

#include "io/input_error.hpp"
#include "io/memory_limit.hpp"

namespace kessel::app {

using nlohmann::json;

WindkesselCalibration::WindkesselCalibration(const json& cfg, const std::string& file, int threads)
    : WindkesselCalibration(read_calibration_problem(cfg, file, threads)) {}

WindkesselCalibration::WindkesselCalibration(CalibrationProblem problem)
    : config_(std::move(problem.config)), loaded_(std::move(problem.loaded)) {
  map_ = std::make_unique<ParameterMap>(*loaded_.model, std::move(problem.targets));
  set_coarse_grids();
  check_memory();
  if (config_.from_model) synthesize();
  set_noise();
  resolved_ = resolved_config(config_);
}

// The SMC runs' memory, before anything is allocated, in doubles per particle of each run: its
// cloud entries (θ, weights, likelihoods, payload, eve), about 6 copies of θ, 4 of the payload
// and 4 of the surrogate's handoff in flight (proposals, resampling, the batches), and 80 for the
// rest (stage records, the posterior's arrays and file image, the allocator's slack). Above the
// peak RSS of every run benchmarks/smc_memory measures.
double WindkesselCalibration::memory_estimate() const {
  const double d = static_cast<double>(config_.parameters.size()), p = payload_size();
  const double particles = static_cast<double>(config_.runs) * config_.smc.particles;
  return 8.0 * particles * (6.0 * d + 4.0 * p + 4.0 * handoff_size_ + 80.0);
}

void WindkesselCalibration::check_memory() const {
  const double particles = static_cast<double>(config_.runs) * config_.smc.particles;
  const double d = static_cast<double>(config_.parameters.size()), bytes = memory_estimate();
  const bool per_run = config_.source.contains("smc") && config_.source.at("smc").contains("particles_per_run");
  char what[80];
  std::snprintf(what, sizeof what, "%.0f particles of %.0f parameter(s)", particles, d);
  io::require_memory(bytes, config_.file, per_run ? "smc.particles_per_run" : "smc.particles", what);
}

// Synthetic data: the observables at the model file's own values, or those of a data model.
void WindkesselCalibration::synthesize() {
  if (!config_.data_model_path.empty()) return synthesize_from();
  truth_ = map_->file_theta();
  for (std::size_t k = 0; k < truth_.size(); ++k)
    if (!std::isfinite(truth_[k]))
      throw io::InputError(config_.file, "parameters", config_.parameters[k].name + ": the file's value has no θ under the " +
                                                           config_.parameters[k].transform + " transform (a value <= 0?)");
  const auto workspace = make_workspace();
  if (!observe(truth_.data(), *workspace, config_.values.data()))
    throw io::InputError(config_.file, "model", "the model fails to simulate at its own parameter values");
}

// σ_i as given, else |y_i|/√SNR (for a waveform sample, max |y| over its waveform: a flow passes
// through 0); the likelihood's normalizing constant.
void WindkesselCalibration::set_noise() {
  sigma_ = config_.sigma;
  for (std::size_t q = 0; q < config_.quantities.size(); ++q) {
    const ObservationSpec& spec = config_.quantities[q];
    const auto first = static_cast<std::size_t>(spec.first), end = first + static_cast<std::size_t>(spec.size());
    double scale = 0.0;
    for (std::size_t k = first; k < end; ++k) scale = std::max(scale, std::fabs(config_.values[k]));
    for (std::size_t k = first; k < end; ++k) {
      if (!std::isnan(sigma_[k])) continue;
      sigma_[k] = (spec.stat == "waveform" ? scale : std::fabs(config_.values[k])) / std::sqrt(config_.snr);
      if (!(sigma_[k] >= kMinSigma))
        throw io::InputError(config_.file, "observations.quantities[" + std::to_string(q) + "]",
                             config_.observable_names[k] + ": an observed value of " +
                                 io::format_number(config_.values[k]) +
                                 " has no usable noise scale (σ = |y|/√SNR below 1e-100); give its sigma");
    }
  }
  for (double s : sigma_) log_normalizer_ -= std::log(s * std::sqrt(2.0 * std::numbers::pi));
}

// A batch's columns in chunks, one chunk per OpenMP iteration with its thread's scratch: about
// four chunks per thread of a multiple of the lanes (lpn/lanes.hpp), at most 32 columns. A result
// does not depend on the chunks (each column's is its own alone), only the time does. A chunk
// that throws is evaluated column by column, as the default evaluate_batch does.
template <class Scratch, class F>
void in_chunks(const smc::LogLikelihood& self, const Eigen::Ref<const Eigen::MatrixXd>& theta,
               Eigen::Ref<Eigen::VectorXd> loglik, const smc::BatchContext& ctx, F&& evaluate) {
  smc::WorkspacePool own(ctx.workspaces != nullptr ? 0 : ctx.threads);
  smc::WorkspacePool& pool = ctx.workspaces != nullptr ? *ctx.workspaces : own;
  const Eigen::Index n = theta.cols();
  const Eigen::Index per = std::clamp<Eigen::Index>(n / (4 * ctx.threads) / 4 * 4, 4, 32);
  const auto chunks = static_cast<int>((n + per - 1) / per);
#pragma omp parallel for schedule(dynamic, 1) num_threads(ctx.threads)
  for (int c = 0; c < chunks; ++c) {
    smc::Workspace* w = pool.get(self, omp_get_thread_num());
    const Eigen::Index j0 = c * per, j1 = std::min(n, j0 + per);
    try {
      evaluate(j0, j1, static_cast<Scratch&>(*w));
    } catch (...) {
      for (Eigen::Index j = j0; j < j1; ++j)
        loglik[j] = smc::evaluate_column(self, theta, j, w, ctx.payloads);
    }
  }
}

// The surrogate ℓ̃ of delayed acceptance: the calibration's own likelihood on the coarse grid.
class WindkesselCalibration::Coarse final : public smc::LogLikelihood {
 public:
  explicit Coarse(const WindkesselCalibration& full) : full_(full) {}
  double evaluate(const double* theta, int d, smc::Workspace* workspace) const override {
    return evaluate_with_payload(theta, d, workspace, nullptr, nullptr);
  }
  std::unique_ptr<smc::Workspace> make_workspace() const override { return full_.make_workspace(); }
  // The coarse solve leaves its transfer in payload (the handoff to the full solve of this θ).
  double evaluate_with_payload(const double* theta, int /*d*/, smc::Workspace* workspace, double* payload,
                               const double* /*handoff*/) const override {
    std::unique_ptr<smc::Workspace> local;
    Scratch& s = full_.scratch(workspace, local);
    // ℓ̃ is the same function of θ where nothing is handed on (e.g. the refill on resume): the
    // transfer then goes to scratch.
    double* transfer = payload;
    if (transfer == nullptr) {
      s.transfer.resize(static_cast<std::size_t>(handoff_size()));
      transfer = s.transfer.data();
    }
    if (!full_.observe_coarse(theta, s, s.out.data(), transfer)) return -INFINITY;
    return full_.log_likelihood_of(s.out.data());
  }
  int handoff_size() const override { return full_.handoff_size_; }

 private:
  const WindkesselCalibration& full_;
};

// smc.coarse_grid = k: the surrogate ℓ̃ on every k-th step, and the full solve starting from the
// periodic state on every k-th step (lpn/periodic.hpp, step 4), the surrogate's when it has one.
void WindkesselCalibration::set_coarse_grids() {
  periodic_.two_grid = config_.coarse_grid;
  if (config_.coarse_grid == 0) return;
  // The surrogate's solve hands its periodic state to the full solve of the same θ.
  handoff_size_ = static_cast<int>(lpn::transfer_size(*loaded_.model));
  coarse_ = std::make_unique<Coarse>(*this);
}

double WindkesselCalibration::surrogate_cost() const {
  return config_.coarse_grid > 0 ? 1.0 / config_.coarse_grid : 1.0;
}

// Synthetic data from another model file (e.g. a higher-fidelity surrogate): its observables at
// its own values; the truth is its values in this parameterization.
void WindkesselCalibration::synthesize_from() {
  const std::string path = "observations.from_model";
  const auto fail = [&](const std::string& why) { throw io::InputError(config_.file, path, why); };
  const io::LoadedModel source = io::load_model_file(config_.data_model_path);
  const double T = loaded_.settings.cardiac_period;
  const bool phases = std::any_of(observables_.begin(), observables_.end(),
                                  [](const lpn::Observable& o) { return o.statistic == lpn::Statistic::kAt; });
  if (phases && std::fabs(source.settings.cardiac_period - T) > 1e-12 * T)
    fail(config_.data_model_path + " has cardiac period " + io::format_number(source.settings.cardiac_period) +
         " s, the model " + io::format_number(T) + " s: waveform times would mean other phases");
  std::vector<lpn::Observable> observables = observables_;
  for (const auto& q : config_.quantities) {  // by the configured name: a merged node has two
    const int v = source.model->variable_index(q.variable);
    if (v < 0) fail("no variable '" + q.variable + "' in " + config_.data_model_path);
    for (int k = q.first; k < q.first + q.size(); ++k)
      observables[static_cast<std::size_t>(k)].variable = v;
  }
  lpn::Workspace ws(*source.model);
  const auto summary =
      lpn::simulate_periodic(*source.model, source.settings, source.model->default_parameters().data(),
                             periodic_, observables, ws, config_.values.data());
  if (summary.simulation.status != lpn::SolveStatus::kOk)
    fail(config_.data_model_path + " fails to simulate: " + summary.simulation.message());
  std::string missing;
  if (!map_->theta_in(*source.model, truth_, &missing))
    fail(config_.data_model_path + " has no parameter " + missing);
}

std::vector<std::string> WindkesselCalibration::parameter_names() const {
  std::vector<std::string> names;
  for (const auto& p : config_.parameters) names.push_back(p.name);
  return names;
}

std::vector<double> WindkesselCalibration::file_theta() const { return map_->file_theta(); }

void WindkesselCalibration::apply(const double* theta, std::vector<double>& params) const {
  map_->apply(theta, params);
}

std::unique_ptr<smc::Workspace> WindkesselCalibration::make_workspace() const {
  auto s = std::make_unique<Scratch>();
  s->ws = std::make_unique<lpn::Workspace>(*loaded_.model);
  s->params = loaded_.model->default_parameters();
  s->out.assign(observables_.size(), 0.0);
  return s;
}

WindkesselCalibration::Scratch& WindkesselCalibration::scratch(smc::Workspace* workspace,
                                                               std::unique_ptr<smc::Workspace>& local) const {
  if (workspace == nullptr) workspace = (local = make_workspace()).get();
  return static_cast<Scratch&>(*workspace);
}

bool WindkesselCalibration::observe(const double* theta, smc::Workspace& workspace, double* out,
                                    lpn::PeriodicSummary* summary) const {
  Scratch& s = static_cast<Scratch&>(workspace);
  apply(theta, s.params);
  const auto result = lpn::simulate_periodic(*loaded_.model, loaded_.settings, s.params.data(),
                                             periodic_, observables_, *s.ws, out);
  if (summary != nullptr) *summary = result;
  return result.simulation.status == lpn::SolveStatus::kOk;
}

bool WindkesselCalibration::observe_coarse(const double* theta, smc::Workspace& workspace, double* out,
                                           double* transfer) const {
  Scratch& s = static_cast<Scratch&>(workspace);
  apply(theta, s.params);
  return lpn::simulate_periodic_coarse(*loaded_.model, loaded_.settings, config_.coarse_grid,
                                       s.params.data(), periodic_, observables_, *s.ws, out,
                                       transfer)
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

int WindkesselCalibration::payload_size() const { return 1 + static_cast<int>(observables_.size()); }

const double* WindkesselCalibration::stored_observables(const double* payload) const {
  return payload != nullptr && payload[0] == 1.0 ? payload + 1 : nullptr;
}

void WindkesselCalibration::store_observables(bool ok, const double* out, double* payload) const {
  if (payload == nullptr) return;
  payload[0] = ok ? 1.0 : 0.0;
  for (std::size_t k = 0; k < observables_.size(); ++k) payload[1 + k] = ok ? out[k] : 0.0;
}

double WindkesselCalibration::evaluate(const double* theta, int d, smc::Workspace* workspace) const {
  return evaluate_with_payload(theta, d, workspace, nullptr, nullptr);
}

double WindkesselCalibration::evaluate_with_payload(const double* theta, int /*d*/, smc::Workspace* workspace,
                                                    double* payload, const double* handoff) const {
  std::unique_ptr<smc::Workspace> local;
  Scratch& s = scratch(workspace, local);
  lpn::PeriodicSummary result;
  if (handoff == nullptr || handoff_size_ == 0) {
    observe(theta, s, s.out.data(), &result);
  } else {
    apply(theta, s.params);
    result = lpn::simulate_periodic_from(*loaded_.model, loaded_.settings, s.params.data(), periodic_,
                                         observables_, *s.ws, s.out.data(), handoff);
  }
  return conclude(result, s.out.data(), payload);
}

double WindkesselCalibration::conclude(const lpn::PeriodicSummary& result, const double* out,
                                       double* payload) const {
  if (result.transfer_failed) ++transfer_fallbacks_;
  const bool ok = result.simulation.status == lpn::SolveStatus::kOk;
  store_observables(ok, out, payload);
  if (!ok) return -INFINITY;
  return log_likelihood_of(out);
}

void WindkesselCalibration::evaluate_batch(const Eigen::Ref<const Eigen::MatrixXd>& theta,
                                           Eigen::Ref<Eigen::VectorXd> loglik,
                                           const smc::BatchContext& ctx) const {
  const smc::BatchPayloads& p = ctx.payloads;
  if (p.handoff == nullptr || handoff_size_ == 0)
    return LogLikelihood::evaluate_batch(theta, loglik, ctx);
  in_chunks<Scratch>(*this, theta, loglik, ctx, [&](Eigen::Index j0, Eigen::Index j1, Scratch& s) {
    Chunk c = chunk(theta, j0, j1, s);
    for (std::size_t i = 0; i < c.size; ++i)
      c.transfer_in[i] = p.handoff->col(j0 + static_cast<Eigen::Index>(i)).data();
    lane_steps_ +=
        lpn::simulate_periodic_from_many(*loaded_.model, loaded_.settings, c.size, c.params.data(),
                                         periodic_, observables_, c.ws.data(), c.out.data(),
                                         c.transfer_in.data(), c.results.data())
            .in_lanes;
    for (std::size_t i = 0; i < c.size; ++i) {
      const auto j = j0 + static_cast<Eigen::Index>(i);
      loglik[j] =
          conclude(c.results[i], c.out[i], p.out != nullptr ? p.out->col(j).data() : nullptr);
    }
  });
}

WindkesselCalibration::Chunk WindkesselCalibration::chunk(
    const Eigen::Ref<const Eigen::MatrixXd>& theta, Eigen::Index j0, Eigen::Index j1,
    Scratch& s) const {
  Chunk c;
  c.size = static_cast<std::size_t>(j1 - j0);
  for (auto* v : {&s.chunk_params, &s.chunk_out})
    v->reserve(c.size);  // the pushes below cannot throw
  s.chunk_ws.reserve(c.size);
  while (s.chunk_ws.size() < c.size) {
    auto ws = std::make_unique<lpn::Workspace>(*loaded_.model);
    std::vector<double> params = loaded_.model->default_parameters(), out(observables_.size(), 0.0);
    s.chunk_ws.push_back(std::move(ws));
    s.chunk_params.push_back(std::move(params));
    s.chunk_out.push_back(std::move(out));
  }
  for (std::size_t i = 0; i < c.size; ++i) {
    apply(theta.col(j0 + static_cast<Eigen::Index>(i)).data(), s.chunk_params[i]);
    c.params.push_back(s.chunk_params[i].data());
    c.out.push_back(s.chunk_out[i].data());
    c.ws.push_back(s.chunk_ws[i].get());
  }
  c.transfer_in.assign(c.size, nullptr);
  c.results.resize(c.size);
  return c;
}

// The entries model_json() writes: those θ moves; in the object form Rp, C and Rd of every RCR.
std::vector<int> WindkesselCalibration::written_entries() const {
  if (config_.kind == "list") return map_->written();
  std::vector<int> entries;
  const lpn::ForwardModel forward(*loaded_.model, loaded_.settings);
  for (const auto& o : forward.windkessels())
    entries.insert(entries.end(), {o.Rp, o.C, o.Rd});
  return entries;
}

// Each written value where the file keeps it: a per-outlet value ("name[k]") rewrites its block's
// whole list, so that values not calibrated keep theirs.
json WindkesselCalibration::model_json(const double* theta) const {
  const lpn::Model& model = *loaded_.model;
  std::vector<double> params = model.default_parameters();
  apply(theta, params);
  json doc = loaded_.json;
  const std::vector<int> entries = written_entries();
  for (int e = 0; e < model.num_elements(); ++e) {
    const lpn::Element& element = model.element(e);
    const int first = element.first_parameter(), end = first + element.num_parameters();
    std::map<std::string, json> values;  // base name -> number or list
    for (int i : entries) {
      if (i < first || i >= end) continue;
      const std::string local = model.parameter_names()[static_cast<std::size_t>(i)].substr(element.name().size() + 1);
      const std::string base = local.substr(0, local.find('['));
      if (base == local) {
        values[base] = params[static_cast<std::size_t>(i)];
        continue;
      }
      json list = json::array();
      for (int j = first; j < end; ++j)
        if (model.parameter_names()[static_cast<std::size_t>(j)].rfind(element.name() + "." + base + "[", 0) == 0)
          list.push_back(params[static_cast<std::size_t>(j)]);
      values[base] = list;
    }
    for (const auto& [name, value] : values) io::set_block_value(doc, element.name(), name, value, loaded_.file);
  }
  return doc;
}

// The observations as used replace the config's (a data file or a data model is not read again).
std::string WindkesselCalibration::description() const {
  json config = config_.source;
  json observations = resolved_.at("observations");
  observations.erase("data");
  observations["from_model"] = false;
  config["observations"] = observations;
  return json{{"config", config}, {"file", config_.file}, {"model", loaded_.json},
              {"threads", config_.threads_requested}}.dump();
}

dist::LocalCopy calibration_copy(const std::string& description) {
  const json d = json::parse(description);
  const json& model = d.at("model");
  auto copy = std::make_unique<WindkesselCalibration>(
      read_calibration_problem(d.at("config"), d.at("file").get<std::string>(), d.at("threads").get<int>(), &model));
  const int threads = smc::resolve_threads(copy->config().smc.threads);
  return {std::move(copy), threads};
}

}  // namespace kessel::app
