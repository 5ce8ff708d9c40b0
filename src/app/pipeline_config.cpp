#include "app/pipeline_config.hpp"

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <set>

#include "app/command_template.hpp"
#include "app/optimize_command.hpp"
#include "app/windkessel_calibration.hpp"
#include "io/csv_output.hpp"
#include "io/input_error.hpp"
#include "io/json_fields.hpp"
#include "io/svzerod_model.hpp"

namespace kessel::app {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

// Absolute: the paths are handed on to configs in other folders.
std::string resolve(const std::string& config_file, const std::string& p) {
  const fs::path path(p);
  if (path.is_absolute()) return path.lexically_normal().string();
  return fs::absolute(fs::path(config_file).parent_path() / path).lexically_normal().string();
}

std::string join(const std::string& path, const std::string& key) {
  return path.empty() ? key : path + "." + key;
}

using io::require_known_keys;

std::string required_string(const json& obj, const std::string& key, const std::string& file,
                            const std::string& path) {
  if (!obj.contains(key)) throw io::InputError(file, join(path, key), "missing required setting '" + key + "'");
  if (!obj.at(key).is_string() || obj.at(key).get<std::string>().empty())
    throw io::InputError(file, join(path, key), "must be a non-empty string");
  return obj.at(key).get<std::string>();
}

// The surrogate receives the MAP's Windkessel values by outlet name: it must have every RCR
// outlet of the geometric model.
void require_same_outlets(const PipelineConfig& c) {
  const json surrogate = io::read_json_file(c.hf_model_path);
  for (const auto& bc : io::read_json_file(c.model_path).value("boundary_conditions", json::array())) {
    if (io::string_field(bc, "bc_type") != "RCR") continue;
    bool found = false;
    for (const auto& s : surrogate.value("boundary_conditions", json::array()))
      found = found || (io::string_field(s, "bc_type") == "RCR" && io::string_field(s, "bc_name") == io::string_field(bc, "bc_name"));
    if (!found)
      throw io::InputError(c.file, "high_fidelity.model", c.hf_model_path + " has no RCR outlet '" +
                                                              io::string_field(bc, "bc_name") + "' of the geometric model");
  }
}

// Command mode: the template (no placeholder in quotes) and the grace period before SIGKILL.
void read_command(PipelineConfig& c) {
  c.hf_command = required_string(c.high_fidelity, "command", c.file, "high_fidelity");
  check_command_template(c.hf_command, c.file, "high_fidelity.command");
  if (!c.high_fidelity.contains("kill_grace_seconds")) return;
  const json& g = c.high_fidelity.at("kill_grace_seconds");
  const double seconds = g.is_number() ? g.get<double>() : NAN;
  if (!std::isfinite(seconds) || seconds < 0 || seconds > kMaxKillGrace)
    throw io::InputError(c.file, "high_fidelity.kill_grace_seconds",
                         "must be a number of seconds from 0 to " + std::to_string(static_cast<int>(kMaxKillGrace)) +
                             ", got " + g.dump());
  c.hf_kill_grace = seconds;
}

void read_high_fidelity(const json& doc, PipelineConfig& c) {
  if (!doc.contains("high_fidelity"))
    throw io::InputError(c.file, "high_fidelity", "missing required stage setting (mode external, command or surrogate)");
  c.high_fidelity = doc.at("high_fidelity");
  require_known_keys(c.high_fidelity, c.file, "high_fidelity", kHighFidelityKeys);
  c.hf_mode = required_string(c.high_fidelity, "mode", c.file, "high_fidelity");
  if (c.hf_mode == "surrogate") {
    c.hf_model_path = resolve(c.file, required_string(c.high_fidelity, "model", c.file, "high_fidelity"));
    io::check_named_file(c.hf_model_path, c.file, "high_fidelity.model");
    (void)io::load_model_file(c.hf_model_path);  // refused now, not after the first SMC run
    require_same_outlets(c);
  } else if (c.hf_mode == "command") {
    read_command(c);
  } else if (c.hf_mode != "external") {
    throw io::InputError(c.file, "high_fidelity.mode", "must be \"external\", \"command\" or \"surrogate\"");
  }
  for (const std::string key : {"model", "command", "kill_grace_seconds"}) {
    const bool used = c.hf_mode == "surrogate" ? key == "model" : c.hf_mode == "command" && key != "model";
    if (c.high_fidelity.contains(key) && !used)
      throw io::InputError(c.file, "high_fidelity." + key, "not used with mode \"" + c.hf_mode + "\"");
  }
}

void read_optimization(const json& doc, PipelineConfig& c) {
  if (!doc.contains("optimization"))
    throw io::InputError(c.file, "optimization", "missing required stage setting (the calibrator's calibration_parameters; {} for its defaults)");
  c.optimization = doc.at("optimization");
  validate_calibration_parameters(c.optimization, c.file, "optimization");
  c.closed_layout = c.optimization.value("sample_layout", std::string("closed")) == "closed";
}

void read_smc(const json& doc, PipelineConfig& c) {
  const json base = doc.value("smc", json::object());
  require_known_keys(base, c.file, "smc", kSmcKeys);
  const char* names[2] = {"smc_geometric", "smc_optimized"};
  for (int k = 0; k < 2; ++k) {
    json merged = base;
    const json over = doc.value(names[k], json::object());
    require_known_keys(over, c.file, names[k], kSmcKeys);
    for (const auto& [key, v] : over.items()) merged[key] = v;
    if (k == 1 && !over.contains("seed")) {  // run 1's seed + 1: an independent run
      const json& s1 = c.smc[0].contains("seed") ? c.smc[0].at("seed") : json(1);
      if (s1.is_number_unsigned() || (s1.is_number_integer() && s1.get<std::int64_t>() >= 0))
        merged["seed"] = s1.get<std::uint64_t>() + 1;
    }
    c.smc[k] = merged;
  }
}

void read_observations(const json& doc, PipelineConfig& c) {
  c.parameters = doc.value("parameters", json::object());
  c.observations = doc.value("observations", json::object());
  if (c.observations.is_object() && c.observations.contains("data") && c.observations.at("data").is_string()) {
    c.data_file_path = resolve(c.file, c.observations.at("data").get<std::string>());
    io::check_named_file(c.data_file_path, c.file, "observations.data");
  }
  if (!c.observations.is_object() || !c.observations.contains("from_model")) return;
  const json& fm = c.observations.at("from_model");
  if (fm.is_string()) {
    c.data_model_path = resolve(c.file, fm.get<std::string>());
    io::check_named_file(c.data_model_path, c.file, "observations.from_model");
  } else if (fm.is_boolean() && fm.get<bool>()) {
    c.data_model_path = c.model_path;
  }
}

// The run config with the original files' paths, for checking before anything is written.
json checkable(const PipelineConfig& c, int run) {
  json r = run_config(c, run);
  r["model"] = c.model_path;
  if (!c.data_model_path.empty()) r["observations"]["from_model"] = c.data_model_path;
  r.erase("output");
  return r;
}

// Both runs' calibrate configs, checked as `kessel calibrate` would; a problem with a per-run
// override is reported under the override's key.
void check_run(const PipelineConfig& c, const json& doc, int run, int threads) {
  const char* override_key = run == 0 ? "smc_geometric" : "smc_optimized";
  try {
    (void)WindkesselCalibration(checkable(c, run), c.file, threads);
  } catch (const io::InputError& e) {
    const std::string& path = e.json_path();
    const json over = doc.value(override_key, json::object());
    if (path.rfind("smc.", 0) == 0 && over.contains(path.substr(4)))
      throw io::InputError(e.file(), override_key + path.substr(3), e.problem());
    if (path == "smc" && !over.empty()) throw io::InputError(e.file(), override_key, e.problem());
    throw;
  }
}

// Stage 3 refits every vessel and junction parameter at the MAP: stage 4 cannot calibrate them too.
// Stage 3 fits every vessel and junction: each needs a parameter Jacobian, known before the
// first SMC starts.
void refuse_unfittable_model(const PipelineConfig& c) {
  const io::LoadedModel model =
      io::load_model_file(c.model_path, {.merge_connections = false});  // as optimize loads it
  for (int i = 0; i < model.model->num_elements(); ++i) {
    const lpn::Element& e = model.model->element(i);
    if (model.model->category(i) != lpn::Category::kBoundaryCondition && !lpn::has_parameter_jacobian(e))
      throw io::InputError(c.file, "model",
                           "block '" + e.name() + "' of type " + e.type() +
                               " has no parameter Jacobian, so the optimization (stage 3) cannot fit "
                               "this model; calibrate it with kessel calibrate");
  }
}

// A calibrated parameter of a fitted block would be fitted twice.
void refuse_refitted_parameters(const PipelineConfig& c) {
  if (!c.parameters.is_array()) return;
  const io::LoadedModel model = io::load_model_file(c.model_path);
  for (std::size_t k = 0; k < c.parameters.size(); ++k) {
    const json& e = c.parameters[k];
    std::vector<std::string> blocks;
    if (e.contains("block")) blocks.push_back(e.at("block").get<std::string>());
    if (e.contains("blocks")) blocks = e.at("blocks").get<std::vector<std::string>>();
    for (const auto& name : blocks) {
      const int i = model.model->element_index(name);
      if (i >= 0 && model.model->category(i) != lpn::Category::kBoundaryCondition)
        throw io::InputError(c.file, "parameters[" + std::to_string(k) + "]",
                             "'" + name + "' is a vessel or junction, whose parameters the optimization (stage 3, "
                             "\"optimization\") fits; the SMC on the optimized model (stage 4) cannot also calibrate them");
    }
  }
}

}  // namespace

PipelineConfig read_pipeline_config(const std::string& file, int threads) {
  const json doc = io::read_json_file(file);
  PipelineConfig c;
  c.file = file;
  c.canonical = fs::weakly_canonical(fs::absolute(file)).string();
  require_known_keys(doc, file, "", kPipelineKeys);
  c.model_path = resolve(file, required_string(doc, "model", file, ""));
  io::check_named_file(c.model_path, file, "model");
  refuse_unfittable_model(c);
  read_observations(doc, c);
  read_smc(doc, c);
  read_high_fidelity(doc, c);
  read_optimization(doc, c);
  for (int run = 0; run < 2; ++run) check_run(c, doc, run, threads);
  refuse_refitted_parameters(c);
  return c;
}

json run_config(const PipelineConfig& c, int run) {
  json obs = c.observations;
  if (!c.data_model_path.empty()) obs["from_model"] = "data_model.json";
  if (!c.data_file_path.empty()) obs["data"] = c.data_file_path;
  json r = {{"model", "model.json"}, {"observations", obs}, {"smc", c.smc[run]}, {"output", "posterior.h5"}};
  if (!c.parameters.empty()) r["parameters"] = c.parameters;
  return r;
}

}  // namespace kessel::app
