#pragma once
// The `kessel pipeline` config: a `kessel calibrate` config (model = the geometric 0D model;
// parameters, observations, smc) plus
//   "smc_geometric", "smc_optimized"  per-run overrides of "smc" (the optimized run's seed
//                                     defaults to the geometric run's seed + 1: independent)
//   "high_fidelity"   {"mode": "external"} |
//                     {"mode": "command", "command": "...", "kill_grace_seconds": 30} |
//                     {"mode": "surrogate", "model": "higher_fidelity_model.json"}
//   "optimization"    the calibrator's calibration_parameters (kessel optimize)
// Observations "from_model": true means the geometric model's own values; a path names the
// model that generates synthetic data. Both runs calibrate against the same data.
// Paths are relative to the config file. A list of parameters may name boundary conditions only:
// stage 3 fits every vessel and junction parameter, which stage 4 then cannot also calibrate. Every problem throws io::InputError naming the file and
// the JSON path; nothing is written before the whole config has been checked.
#include <set>
#include <string>

#include <nlohmann/json.hpp>

namespace kessel::app {

// The keys of the config's top level and of high_fidelity (the one list of each); smc,
// smc_geometric and smc_optimized take kSmcKeys (app/calibration_problem.hpp), optimization
// kCalibrationParameterKeys (app/optimize_command.hpp).
inline const std::set<std::string> kPipelineKeys = {"model", "parameters", "observations", "smc",
                                                    "smc_geometric", "smc_optimized", "high_fidelity",
                                                    "optimization"};
inline const std::set<std::string> kHighFidelityKeys = {"mode", "model", "command", "kill_grace_seconds"};
// high_fidelity.kill_grace_seconds: its default and its largest value.
inline constexpr double kDefaultKillGrace = 30.0, kMaxKillGrace = 3600.0;

struct PipelineConfig {
  std::string file;              // as given on the command line
  std::string canonical;         // absolute, normalized (identifies the workdir's owner)
  std::string model_path;        // the geometric model, resolved
  std::string data_model_path;   // the synthetic-data model, resolved; empty for given values
  std::string data_file_path;    // observations.data (measurements CSV), resolved; or empty
  nlohmann::json parameters, observations;
  nlohmann::json smc[2];         // merged smc settings of run 1 (geometric) and run 2 (optimized)
  nlohmann::json high_fidelity;  // as written
  std::string hf_mode;           // "external" | "command" | "surrogate"
  std::string hf_model_path;     // surrogate mode: resolved
  std::string hf_command;        // command mode: the template
  double hf_kill_grace = kDefaultKillGrace;  // command mode: seconds from SIGTERM to SIGKILL
  nlohmann::json optimization;   // calibration_parameters
  bool closed_layout = true;     // optimization.sample_layout (for the error metrics)
};

// Parses and checks the config, including both runs' calibrate configs against the geometric
// model (threads: the --threads option, 0 = from the config).
PipelineConfig read_pipeline_config(const std::string& file, int threads);

// The calibrate config of run k (0 geometric, 1 optimized) as the stage folder holds it: model
// "model.json", data "data_model.json" when synthetic, output "posterior.h5".
nlohmann::json run_config(const PipelineConfig& cfg, int run);

}  // namespace kessel::app
