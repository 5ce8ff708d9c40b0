#include "app/pipeline_command.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>

#include "app/calibration_problem.hpp"
#include "app/calibration_run.hpp"
#include "app/cli.hpp"
#include "app/command_process.hpp"
#include "app/command_template.hpp"
#include "app/help.hpp"
#include "app/high_fidelity.hpp"
#include "app/optimize_command.hpp"
#include "app/pipeline_config.hpp"
#include "app/report_command.hpp"
#include "app/signals.hpp"
#include "app/workdir_lock.hpp"
#include "io/csv_output.hpp"
#include "io/hash.hpp"
#include "io/input_error.hpp"
#include "io/json_fields.hpp"
#include "io/svzerod_model.hpp"

namespace kessel::app {

using nlohmann::json;
namespace fs = std::filesystem;

namespace {

constexpr const char* kUsage = "usage: kessel pipeline CONFIG.json --workdir DIR [--threads N]";
constexpr const char* kManifest = "kessel-pipeline.json";
constexpr const char* kStageNames[4] = {"1-smc-geometric", "2-high-fidelity", "3-optimization",
                                        "4-smc-optimized"};

struct Context {
  PipelineConfig cfg;
  fs::path workdir;
  int threads = 0;
  fs::path stage(int k) const { return workdir / kStageNames[k]; }
};

// Writes bytes unless the file already holds exactly them (a skipped stage touches nothing).
void write_if_changed(const fs::path& path, const std::string& bytes) {
  std::error_code ec;
  if (fs::exists(path, ec) && io::read_file_bytes(path.string()) == bytes) return;
  io::write_file_atomically(path.string(), bytes);
}

std::string identity_of(std::initializer_list<std::string_view> parts) {
  std::uint64_t h = io::fnv1a(KESSEL_VERSION);
  for (auto p : parts) h = io::fnv1a(p, io::fnv1a(std::to_string(p.size()), h));
  return io::hex(h);
}

// True if the stage folder records a completed run with this identity and its outputs exist.
bool stage_done(const fs::path& dir, const std::string& identity, std::initializer_list<const char*> outputs) {
  std::error_code ec;
  const fs::path record = dir / "stage.json";
  if (!fs::exists(record, ec)) return false;
  try {
    const json r = io::read_json_file(record.string());
    if (r.at("identity").get<std::string>() != identity || r.at("status").get<std::string>() != "done") return false;
  } catch (const std::exception&) {  // unreadable or not kessel's: redo the stage
    return false;
  }
  for (const char* o : outputs)
    if (!fs::exists(dir / o, ec)) return false;
  return true;
}

// A stage about to work forgets that it was done: if it is killed half-way, its folder holds a
// mix of old and new outputs, which must not count as done for the old identity.
void begin_stage(const fs::path& dir) {
  std::error_code ec;
  fs::remove(dir / "stage.json", ec);
}

void mark_done(const fs::path& dir, const std::string& identity, json info) {
  info["identity"] = identity;
  info["status"] = "done";
  info["kessel_version"] = KESSEL_VERSION;
  io::write_file_atomically((dir / "stage.json").string(), info.dump(2) + "\n");
}

bool is_lock_file(const fs::path& entry) {
  const std::string name = entry.filename().string();
  return name == kLockFile || name == kLockHolderFile;
}

// Before the lock: a folder that exists must be a directory, and empty or kessel's (its manifest
// or lock file). A run creates the lock file before anything else and never removes it, so a
// concurrent first run is never taken for a foreign folder. Nothing is written here.
void check_foreign(const fs::path& workdir) {
  std::error_code ec;
  if (!fs::exists(workdir, ec)) return;
  if (!fs::is_directory(workdir, ec))
    throw io::InputError(workdir.string(), "", "--workdir exists and is not a directory");
  bool empty = true, kessels = false;
  for (const auto& entry : fs::directory_iterator(workdir, ec)) {
    empty = false;
    kessels = kessels || is_lock_file(entry.path()) || entry.path().filename() == kManifest;
  }
  if (ec) throw io::InputError(workdir.string(), "", "cannot list --workdir: " + ec.message());
  // The listing's order is the file system's: a lock file created after it began may be missed
  // while a later entry is seen. The lock file is never removed, so ask for it once more.
  kessels = kessels || fs::exists(workdir / kLockFile, ec);
  if (!kessels && !empty)
    throw io::InputError(workdir.string(), "", "--workdir is not empty and was not created by kessel pipeline; choose a new folder");
}

// Under the lock: the workdir belongs to the config that created it; refuse another config, or
// a folder with more than the lock files that kessel did not create. Nothing is written here.
void check_workdir(const Context& c) {
  std::error_code ec;
  const fs::path manifest = c.workdir / kManifest;
  if (!fs::exists(manifest, ec)) {
    for (const auto& entry : fs::directory_iterator(c.workdir, ec))
      if (!is_lock_file(entry.path()))
        throw io::InputError(c.workdir.string(), "", "--workdir is not empty and was not created by kessel pipeline; choose a new folder");
    return;
  }
  const json m = io::read_json_file(manifest.string());
  if (!m.is_object() || !m.contains("config") || !m.at("config").is_string())
    throw io::InputError(manifest.string(), "config", "not a kessel pipeline manifest; choose a new --workdir");
  const std::string owner = m.at("config").get<std::string>();
  if (owner != c.cfg.canonical)
    throw io::InputError(manifest.string(), "config", "this workdir belongs to another config (" + owner +
                                                          "); use another --workdir or that config");
}

void claim_workdir(const Context& c) {
  std::error_code ec;
  for (int k = 0; k < 4 && !ec; ++k) fs::create_directories(c.stage(k), ec);
  if (ec) throw io::InputError(c.workdir.string(), "", "cannot create the workdir: " + ec.message());
  write_if_changed(c.workdir / kManifest,
                   json{{"config", c.cfg.canonical}, {"created_by", std::string("kessel ") + KESSEL_VERSION}}.dump(2) + "\n");
}

// Stages 1 and 4: one SMC calibration in its folder. model_bytes: the model to calibrate.
int smc_stage(const Context& c, int run, const std::string& model_bytes, Log& console) {
  const fs::path dir = c.stage(run == 0 ? 0 : 3);
  const json config = run_config(c.cfg, run);
  const std::string config_text = config.dump(2) + "\n";
  const std::string data = c.cfg.data_model_path.empty() ? "" : io::read_file_bytes(c.cfg.data_model_path);
  const std::string measurements = c.cfg.data_file_path.empty() ? "" : io::read_file_bytes(c.cfg.data_file_path);
  // Run 2's file records the high-fidelity mode; run 1 does not depend on it.
  const std::string identity =
      identity_of({config_text, model_bytes, data + measurements, run == 1 ? c.cfg.hf_mode : ""});
  if (stage_done(dir, identity, {"posterior.h5", "posterior_map.json", "posterior_mean.json"})) {
    console.print("[%s] unchanged, skipped\n", kStageNames[run == 0 ? 0 : 3]);
    return kExitOk;
  }
  begin_stage(dir);
  write_if_changed(dir / "model.json", model_bytes);
  if (!data.empty()) write_if_changed(dir / "data_model.json", data);
  write_if_changed(dir / "calibrate.json", config_text);
  Log log((dir / "log.txt").string());
  log.print("[%s] SMC on the %s model\n", kStageNames[run == 0 ? 0 : 3], run == 0 ? "geometric" : "optimized");
  const WindkesselCalibration problem(config, (dir / "calibrate.json").string(), c.threads);
  CalibrationRunOptions options;
  options.checkpoint = (dir / "checkpoint.bin").string();
  options.identity = io::fnv1a(identity);
  options.attributes["pipeline_run"] = std::string(run == 0 ? "geometric 0D model (run 1)" : "optimized 0D model (run 2)");
  if (run == 1) options.attributes["high_fidelity_mode"] = c.cfg.hf_mode;
  const CalibrationRunResult r = run_calibration(problem, options, log);
  if (r.status == RunStatus::kStopped) {
    log.warn("kessel: %s: %s; rerun the same command to resume\n", dir.string().c_str(), r.message.c_str());
    return kExitResumable;
  }
  if (r.status != RunStatus::kDone) {
    log.warn("kessel: %s: %s\n", dir.string().c_str(), r.message.c_str());
    return kExitNumerical;
  }
  mark_done(dir, identity, {{"evaluations", r.evaluations}, {"resumed_from_stage", r.resumed_stage},
                            {"log_evidence", r.log_evidence}, {"log_evidence_se", r.log_evidence_se}});
  return kExitOk;
}

// The surrogate's results at the MAP's calibrated values: its own elements, and every boundary
// condition value that the MAP changed from the geometric model's (by block name and type).
json surrogate_results(const Context& c, const json& map_doc) {
  json doc = io::read_json_file(c.cfg.hf_model_path);
  const json geometric = io::read_json_file(c.cfg.model_path);
  for (const auto& mb : map_doc.at("boundary_conditions")) {
    const std::string name = io::string_field(mb, "bc_name");
    const json* g = nullptr;
    for (const auto& gb : geometric.at("boundary_conditions"))
      if (io::string_field(gb, "bc_name") == name) g = &gb;
    for (auto& bc : doc.at("boundary_conditions")) {
      if (g == nullptr || io::string_field(bc, "bc_name") != name || io::string_field(bc, "bc_type") != io::string_field(mb, "bc_type"))
        continue;
      for (const auto& [key, value] : mb.at("bc_values").items())
        if (!g->at("bc_values").contains(key) || g->at("bc_values").at(key) != value) bc["bc_values"][key] = value;
    }
  }
  const io::LoadedModel loaded = io::load_model(doc, c.cfg.hf_model_path);
  json results = periodic_trajectories(loaded, c.cfg.hf_model_path);
  results["_kessel_high_fidelity"] = {
      {"mode", "surrogate"},
      {"model", c.cfg.high_fidelity.at("model")},
      {"note", "SURROGATE: a higher-fidelity 0D model simulated in place of a 3D simulation"}};
  return results;
}

// Command mode trusts results.json only as a finished command left it: exit status 0, then
// checked (validate_results). command.json records the request it answered and a hash of its
// bytes; a results.json that does not match it (a killed or failed command's leftover, or a
// file put there by hand) is moved to results.discarded.json before the command runs.
constexpr const char* kAcceptedRecord = "command.json";

std::string results_digest(const fs::path& dir) {
  return io::hex(io::fnv1a(io::read_file_bytes((dir / "results.json").string())));
}

bool results_accepted(const fs::path& dir, const std::string& request) {
  try {
    const json r = io::read_json_file((dir / kAcceptedRecord).string());
    return r.at("request") == request && r.at("results_fnv1a") == results_digest(dir);
  } catch (const std::exception&) {  // no record, no results, or not kessel's record
    return false;
  }
}

void accept_results(const fs::path& dir, const std::string& request) {
  write_if_changed(dir / kAcceptedRecord,
                   json{{"request", request}, {"results_fnv1a", results_digest(dir)}}.dump(2) + "\n");
}

// Moves results.json to results.discarded.json (replacing an earlier one); true if there was one.
bool discard_results(const fs::path& dir) {
  std::error_code ec;
  if (!fs::exists(dir / "results.json", ec)) return false;
  fs::rename(dir / "results.json", dir / "results.discarded.json", ec);
  if (ec) throw io::InputError((dir / "results.json").string(), "", "cannot move aside results not to be used: " + ec.message());
  return true;
}

// The exit code and message for a command that did not finish with status 0.
int command_failed(const Context& c, const CommandOutcome& o, const std::string& cmd, const fs::path& dir, Log& log) {
  const std::string aside = discard_results(dir) ? "; the results.json it left was moved to results.discarded.json, unused" : "";
  const std::string command_log = (dir / "command.log").string();
  if (o.end == CommandOutcome::End::kStopped) {
    log.warn("kessel: stopped by signal %d while high_fidelity.command ran (its process group got SIGTERM, "
             "SIGKILL after %g s)%s; rerun the same command to run it again\n", o.value, c.cfg.hf_kill_grace, aside.c_str());
    return kExitResumable;
  }
  if (o.end == CommandOutcome::End::kExited)
    log.warn("kessel: %s: high_fidelity.command failed (status %d): %s; see %s%s\n", c.cfg.file.c_str(), o.value,
             cmd.c_str(), command_log.c_str(), aside.c_str());
  else
    log.warn("kessel: %s: high_fidelity.command: %s; see %s%s\n", c.cfg.file.c_str(), o.problem.c_str(),
             command_log.c_str(), aside.c_str());
  return kExitNumerical;
}

// Command mode: runs the user's command unless its accepted results answer this request.
int run_hf_command(const Context& c, const fs::path& dir, const std::string& request, Log& log) {
  std::error_code ec;
  const fs::path results = dir / "results.json";
  if (results_accepted(dir, request)) {
    log.print("[2-high-fidelity] %s answers this request: the command is not run again\n", results.string().c_str());
    return kExitOk;
  }
  if (discard_results(dir))
    log.warn("kessel: note: %s was not left by a finished high_fidelity.command for this request: moved to "
             "results.discarded.json, unused\n", results.string().c_str());
  const std::string cmd = expand_command(c.cfg.hf_command, dir);
  const fs::path command_log = dir / "command.log";
  log.print("[2-high-fidelity] running (output in %s): %s\n", command_log.string().c_str(), cmd.c_str());
  const CommandOutcome outcome = run_command(cmd, command_log.string(), c.cfg.hf_kill_grace);
  if (outcome.end != CommandOutcome::End::kExited || outcome.value != 0)
    return command_failed(c, outcome, cmd, dir, log);
  if (!fs::exists(results, ec)) {
    log.warn("kessel: %s: high_fidelity.command finished but left no %s\n", c.cfg.file.c_str(),
             results.string().c_str());
    return kExitNumerical;
  }
  return kExitOk;
}

// Results written for another request (an earlier MAP, or surrogate instead of 3D) are set
// aside under a new name, never overwritten or reused.
void retire_stale_results(const fs::path& dir, const std::string& request) {
  std::error_code ec;
  const fs::path req = dir / "request.json", results = dir / "results.json";
  std::string old = "unknown";
  try {
    old = io::read_json_file(req.string()).at("request").get<std::string>();
  } catch (const std::exception&) {  // missing or unreadable: the results answer nothing known
  }
  if (fs::exists(results, ec) && old != request) {
    fs::path aside = dir / ("results.stale-" + old + ".json");
    for (int k = 1; fs::exists(aside, ec); ++k) aside = dir / ("results.stale-" + old + "-" + std::to_string(k) + ".json");
    fs::rename(results, aside, ec);
    if (ec) throw io::InputError(results.string(), "", "cannot set aside results of an earlier request: " + ec.message());
  }
  write_if_changed(req, json{{"request", request}}.dump(2) + "\n");
}

// The results as stage 3 needs them: the format's checks, and every cap's pressure and flow.
void check_results(const Context& c, const fs::path& results, const json& map_doc) {
  const json doc = io::read_json_file(results.string());
  validate_results(doc, results.string());
  require_cap_variables(io::load_model(map_doc, (c.stage(0) / "posterior_map.json").string()), doc, results.string());
}

int high_fidelity_stage(const Context& c, Log& console) {
  const fs::path dir = c.stage(1);
  const std::string map_bytes = io::read_file_bytes((c.stage(0) / "posterior_map.json").string());
  const std::string surrogate = c.cfg.hf_mode == "surrogate" ? io::read_file_bytes(c.cfg.hf_model_path) : "";
  // What the results answer: this MAP, from a 3D job or from this surrogate.
  const std::string request = identity_of({c.cfg.hf_mode == "surrogate" ? "surrogate" : "3d", map_bytes, surrogate});
  json settings = c.cfg.high_fidelity;
  settings.erase("kill_grace_seconds");  // how a stop ends the command, not what it computes
  const std::string identity = identity_of({settings.dump(), map_bytes, surrogate});
  if (stage_done(dir, identity, {"results.json"})) {
    console.print("[2-high-fidelity] unchanged, skipped\n");
    return kExitOk;
  }
  begin_stage(dir);
  const json map_doc = io::parse_json_text(map_bytes, (c.stage(0) / "posterior_map.json").string());
  const double period = io::load_model(map_doc, (c.stage(0) / "posterior_map.json").string()).settings.cardiac_period;
  write_if_changed(dir / "map_model.json", map_bytes);
  write_if_changed(dir / "rcrt.dat", rcrt_dat(map_doc, period));
  write_if_changed(dir / "windkessel.json", windkessel_table(map_doc).dump(2) + "\n");
  retire_stale_results(dir, request);
  Log log((dir / "log.txt").string());
  const fs::path results = dir / "results.json";
  std::error_code ec;
  if (c.cfg.hf_mode == "surrogate") {
    log.print("[2-high-fidelity] SURROGATE mode: simulating %s at the MAP Windkessel values in place of 3D\n",
              c.cfg.hf_model_path.c_str());
    io::write_file_atomically(results.string(), surrogate_results(c, map_doc).dump() + "\n");
  } else if (c.cfg.hf_mode == "command") {
    if (const int rc = run_hf_command(c, dir, request, log); rc != kExitOk) return rc;
  } else if (!fs::exists(results, ec)) {
    const std::string msg =
        "waiting for high-fidelity results: run the 3D simulation with the MAP Windkessel values in " +
        (dir / "rcrt.dat").string() + " (also " + (dir / "map_model.json").string() + ", " +
        (dir / "windkessel.json").string() + "), write its trajectories as " + results.string() +
        " ({\"y\": {variable: samples over one cycle}, \"dy\": optional}), then rerun this command";
    write_if_changed(dir / "WAITING", msg + "\n");
    log.warn("kessel: %s\n", msg.c_str());
    return kExitResumable;
  }
  check_results(c, results, map_doc);
  if (c.cfg.hf_mode == "command") accept_results(dir, request);
  fs::remove(dir / "WAITING", ec);
  mark_done(dir, identity, {{"mode", c.cfg.hf_mode}, {"request", request}});
  return kExitOk;
}

json metrics_json(const ErrorMetrics& e) {
  return {{"epsilon_P_max", e.pressure}, {"epsilon_Q_max", e.flow}, {"caps", e.caps}, {"outlets", e.outlets}};
}

// The 0D model (as a document) against the high-fidelity results, at the results' Windkessel values.
ErrorMetrics model_errors(const Context& c, const json& doc, const std::string& name, const json& results,
                          const std::string& results_file) {
  const io::LoadedModel loaded = io::load_model(doc, name);
  return error_metrics(loaded, periodic_trajectories(loaded, name), results, c.cfg.closed_layout, results_file);
}

// The model run 2 calibrates: the optimized elements with the geometric file's boundary
// conditions, so that θ means the same in both runs.
json with_file_boundary_conditions(json fitted, const json& geometric) {
  for (auto& bc : fitted.at("boundary_conditions"))
    for (const auto& g : geometric.at("boundary_conditions"))
      if (io::string_field(g, "bc_name") == io::string_field(bc, "bc_name")) bc["bc_values"] = g.at("bc_values");
  return fitted;
}

// The series of `series` (results.json's y or dy) whose names are variables of the 0D model: a
// surrogate's or a 3D post-processing's extra variables are no input error of the optimizer's;
// counts the others in left_out.
json series_of_model(const json& series, const lpn::Model& model, int& left_out) {
  json kept = json::object();
  for (const auto& item : series.items()) {
    if (model.variable_index(item.key()) >= 0)
      kept[item.key()] = item.value();
    else
      ++left_out;
  }
  return kept;
}

int optimization_stage(const Context& c, Log& console) {
  const fs::path dir = c.stage(2), hf = c.stage(1);
  const std::string results_file = (hf / "results.json").string();
  const std::string map_bytes = io::read_file_bytes((hf / "map_model.json").string());
  const std::string results_bytes = io::read_file_bytes(results_file);
  const std::string geometric_bytes = io::read_file_bytes(c.cfg.model_path);
  const std::string identity =
      identity_of({c.cfg.optimization.dump(), kOptimizerDefaults, map_bytes, results_bytes, geometric_bytes, c.cfg.hf_mode});
  if (stage_done(dir, identity, {"optimized_model.json", "optimized_model_at_map.json", "errors.json"})) {
    console.print("[3-optimization] unchanged, skipped\n");
    return kExitOk;
  }
  const json results = io::read_json_file(results_file), map_doc = io::parse_json_text(map_bytes, (hf / "map_model.json").string());
  validate_results(results, results_file);  // it may have been replaced since stage 2 accepted it
  const io::LoadedModel map_model = io::load_model(map_doc, (hf / "map_model.json").string());
  require_cap_variables(map_model, results, results_file);
  begin_stage(dir);
  json input = map_doc;
  int left_out = 0;
  input["y"] = series_of_model(results.at("y"), *map_model.model, left_out);
  if (results.contains("dy")) input["dy"] = series_of_model(results.at("dy"), *map_model.model, left_out);
  input["calibration_parameters"] = c.cfg.optimization;
  Log log((dir / "log.txt").string());
  log.print("[3-optimization] Levenberg-Marquardt of the 0D parameters to %s\n", results_file.c_str());
  if (left_out > 0)
    log.print("  %d series of variables the 0D model does not have (the high-fidelity model's own) left out\n", left_out);
  const OptimizeOutcome outcome = optimize_document(input, results_file, [&](const optim::LmIteration& it) {
    log.print("  iteration %3d  cost %.6e  lambda %.3e\n", it.iteration, it.cost, it.lambda);
    throw_if_stop_requested();
  });
  log.print("  %s\n", outcome.summary.brief_report().c_str());
  if (!outcome.summary.usable()) {
    log.warn("kessel: %s: optimization failed: %s\n", results_file.c_str(), outcome.summary.message.c_str());
    return kExitNumerical;
  }
  const ErrorMetrics before = model_errors(c, map_doc, (hf / "map_model.json").string(), results, results_file);
  const ErrorMetrics after = model_errors(c, outcome.output, (dir / "optimized_model_at_map.json").string(), results, results_file);
  log.print("  error against the high-fidelity results%s (section 3.1.2):\n"
            "    geometric 0D:  eps_P,max %.4f %%  eps_Q,max %.4f %%\n"
            "    optimized 0D:  eps_P,max %.4f %%  eps_Q,max %.4f %%\n",
            c.cfg.hf_mode == "surrogate" ? " (SURROGATE)" : "", 100 * before.pressure, 100 * before.flow,
            100 * after.pressure, 100 * after.flow);
  const json errors = {{"high_fidelity_mode", c.cfg.hf_mode}, {"geometric", metrics_json(before)},
                       {"optimized", metrics_json(after)}};
  io::write_file_atomically((dir / "optimized_model_at_map.json").string(), outcome.output.dump(4) + "\n");
  io::write_file_atomically((dir / "optimized_model.json").string(),
                            with_file_boundary_conditions(outcome.output, io::parse_json_text(geometric_bytes, c.cfg.model_path)).dump(4) + "\n");
  io::write_file_atomically((dir / "errors.json").string(), errors.dump(2) + "\n");
  mark_done(dir, identity, {{"iterations", outcome.summary.iterations}, {"errors", errors}});
  return kExitOk;
}

// Stage k (1: high fidelity, 2: optimization) ended at its next iteration by a stop request: it
// is not marked done, and a rerun does it again.
int stoppable(const Context& c, int k, Log& console, int (*stage)(const Context&, Log&)) {
  try {
    return stage(c, console);
  } catch (const StopRequest& stop) {
    console.warn("kessel: stopped by signal %d during %s; rerun the same command to continue\n", stop.signal,
                 kStageNames[k]);
    return kExitResumable;
  }
}

Context read_context(int argc, char** argv) {
  Context c;
  const Arguments args = parse_arguments(argc, argv, {"--workdir", "--threads"}, 1, kUsage);
  if (args.options.count("--threads")) c.threads = parse_threads(args.option("--threads"));
  const std::string config = args.positional.empty() ? "" : args.positional[0], workdir = args.option("--workdir");
  if (config.empty() || workdir.empty()) throw io::InputError("kessel pipeline", "", std::string("missing argument (") + kUsage + ")");
  c.cfg = read_pipeline_config(config, c.threads);
  c.workdir = workdir;
  return c;
}

// The two SMC runs' log-evidences with their standard errors, and their difference: the log Bayes
// factor of the optimized against the geometric 0D model on the same data, called a preference
// only beyond 3 standard errors of the difference.
void print_evidence_comparison(const Context& c, Log& console) {
  double z[2], se[2];
  for (int run = 0; run < 2; ++run) {
    const json r = io::read_json_file((c.stage(run == 0 ? 0 : 3) / "stage.json").string());
    const auto number = [&](const char* key) {  // NaN is written as null
      return r.contains(key) && r.at(key).is_number() ? r.at(key).get<double>() : NAN;
    };
    z[run] = number("log_evidence");
    se[run] = number("log_evidence_se");
  }
  const double gap = z[1] - z[0], gap_se = std::hypot(se[0], se[1]);
  console.print("  log-evidence: geometric %.3f ± %.3f, optimized %.3f ± %.3f; optimized − geometric %+.3f ± %.3f",
                z[0], se[0], z[1], se[1], gap, gap_se);
  if (!std::isfinite(gap) || !std::isfinite(gap_se))
    console.print("\n");
  else if (std::fabs(gap) > 3.0 * gap_se)
    console.print(" (the data prefer the %s model)\n", gap > 0 ? "optimized" : "geometric");
  else
    console.print(" (equal within Monte-Carlo error)\n");
}

void print_summary(const Context& c, Log& console) {
  const json errors = io::read_json_file((c.stage(2) / "errors.json").string());
  console.print("\nkessel pipeline: done. Final posterior: %s\n", (c.stage(3) / "posterior.h5").string().c_str());
  console.print("  high fidelity: %s%s\n", c.cfg.hf_mode.c_str(),
                c.cfg.hf_mode == "surrogate" ? " (SURROGATE model in place of 3D)" : "");
  auto percent = [](const json& v) { return v.is_number() ? 100.0 * v.get<double>() : NAN; };
  for (const char* m : {"geometric", "optimized"})
    console.print("  %-9s 0D vs high fidelity: eps_P,max %.4f %%, eps_Q,max %.4f %%\n", m,
                  percent(errors.at(m).at("epsilon_P_max")), percent(errors.at(m).at("epsilon_Q_max")));
  print_evidence_comparison(c, console);
}

// The report is redone when a stage's record or output is newer than it: a rerun that skips
// every stage costs nothing more.
bool report_is_current(const Context& c) {
  std::error_code ec;
  const auto report = fs::last_write_time(c.workdir / "report.html", ec);
  if (ec) return false;
  for (int k = 0; k < 4; ++k)
    for (const char* file : {"stage.json", "posterior.h5", "errors.json"}) {
      const auto t = fs::last_write_time(c.stage(k) / file, ec);
      if (!ec && t > report) return false;
    }
  return true;
}

// The results are complete without the report: a missing Python or matplotlib is a note.
void write_pipeline_report(const Context& c, Log& console) {
  const std::string page = (c.workdir / "report.html").string();
  if (report_is_current(c)) {
    console.print("  report: %s (up to date)\n", page.c_str());
    return;
  }
  const ReportOutcome r = write_report(c.workdir.string(), c.workdir.string());
  if (r.status == ReportStatus::kDone) return;
  console.warn("kessel: note: no report written%s%s; the pipeline's results are complete "
               "(`kessel report %s` writes it later)\n",
               r.message.empty() ? "" : ": ", r.message.c_str(), c.workdir.string().c_str());
}

}  // namespace

std::string pipeline_help() {
  return std::string(kUsage) +
         "\n\n"
         "The paper's method end to end, one folder of DIR per stage: 1-smc-geometric (SMC on the\n"
         "geometric 0D model), 2-high-fidelity (the simulation at the MAP: external 3D job, a\n"
         "command, or a 0D surrogate), 3-optimization (Levenberg-Marquardt of the 0D model to it),\n"
         "4-smc-optimized (SMC on the optimized model); then DIR/report.html. A rerun skips finished\n"
         "stages; the SMC stages checkpoint and resume. Paths are relative to the config file.\n\n"
         "options:\n"
         "  --workdir DIR  the work folder (created; it belongs to this config from then on)\n"
         "  --threads N    worker threads, 0 = all cores (default: smc.threads)\n\n"
         "CONFIG.json keys:\n" +
         key_line("top level", kPipelineKeys) +
         key_line("high_fidelity", kHighFidelityKeys, "{", "}: mode external | command | surrogate") +
         key_line("optimization", kCalibrationParameterKeys) +
         key_line("smc", kSmcKeys) +
         key_line("smc_geometric, smc_optimized", {"per-run overrides of smc (the optimized run's seed: the geometric's + 1)"}) +
         problem_keys_help() + kExitCodesHelp +
         "reference: docs/pipeline.md; parameters and observations: docs/calibrate.md; the report:\n"
         "docs/report.md\n";
}

int pipeline_command(int argc, char** argv) {
  const Context c = read_context(argc, argv);
  check_foreign(c.workdir);
  std::string lock_note;
  const WorkdirLock lock(c.workdir, lock_note);
  Log console;
  if (!lock_note.empty()) console.warn("%s\n", lock_note.c_str());
  check_workdir(c);
  claim_workdir(c);
  std::error_code ec;
  fs::remove(c.stage(1) / "WAITING", ec);  // written again if the pipeline still waits
  install_stop_handlers();
  // A stop request that arrives outside an SMC run ends the pipeline at the next stage boundary.
  auto stopped = [&](int next) {
    if (stop_requested() == 0) return false;
    console.warn("kessel: stopped by signal %d before %s; rerun the same command to continue\n",
                 stop_requested(), kStageNames[next]);
    return true;
  };
  if (const int rc = smc_stage(c, 0, io::read_file_bytes(c.cfg.model_path), console); rc != kExitOk) return rc;
  if (stopped(1)) return kExitResumable;
  if (const int rc = stoppable(c, 1, console, high_fidelity_stage); rc != kExitOk) return rc;
  if (stopped(2)) return kExitResumable;
  if (const int rc = stoppable(c, 2, console, optimization_stage); rc != kExitOk) return rc;
  if (stopped(3)) return kExitResumable;
  const std::string optimized = io::read_file_bytes((c.stage(2) / "optimized_model.json").string());
  if (const int rc = smc_stage(c, 1, optimized, console); rc != kExitOk) return rc;
  print_summary(c, console);
  write_pipeline_report(c, console);
  return kExitOk;
}

}  // namespace kessel::app
