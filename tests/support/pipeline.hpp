#pragma once
// Shared by the tests of `kessel pipeline`: the test case's config (a small network whose
// "high-fidelity" model is a surrogate), running the pipeline, and high-fidelity results as a
// 3D job would return them.
#include <sys/types.h>

#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "app/high_fidelity.hpp"
#include "cli.hpp"
#include "io/svzerod_model.hpp"

namespace kessel::test {

// The test case's pipeline config, written into dir with absolute model paths.
inline fs::path write_config(const fs::path& dir, const nlohmann::json& changes = nlohmann::json::object()) {
  nlohmann::json cfg = nlohmann::json::parse(slurp(test_data("pipeline/pipeline.json")));
  cfg["model"] = test_data("pipeline/geometric.json").string();
  cfg["observations"]["from_model"] = test_data("pipeline/surrogate.json").string();
  cfg["high_fidelity"]["model"] = test_data("pipeline/surrogate.json").string();
  cfg.merge_patch(changes);
  const fs::path file = dir / "pipeline.json";
  std::ofstream(file) << cfg.dump(2);
  return file;
}

inline CommandResult pipeline(const fs::path& config, const fs::path& workdir, const std::string& tag) {
  return run_kessel("pipeline " + config.string() + " --workdir " + workdir.string() + " --threads 2",
                    config.parent_path() / tag);
}

inline pid_t start_pipeline(const fs::path& config, const fs::path& workdir) {
  return start_kessel({"pipeline", config.string(), "--workdir", workdir.string(), "--threads", "2"},
                      config.parent_path() / "background.log");
}

// High-fidelity results as a 3D job would return them: the surrogate at the requested values.
inline nlohmann::json results_for_request(const fs::path& workdir) {
  nlohmann::json map = nlohmann::json::parse(slurp(workdir / "2-high-fidelity/map_model.json"));
  nlohmann::json s = nlohmann::json::parse(slurp(test_data("pipeline/surrogate.json")));
  for (auto& bc : s.at("boundary_conditions"))
    for (const auto& m : map.at("boundary_conditions"))
      if (bc.at("bc_name") == m.at("bc_name")) bc["bc_values"] = m.at("bc_values");
  const auto loaded = kessel::io::load_model(s, "surrogate");
  return kessel::app::periodic_trajectories(loaded, "surrogate");
}

}  // namespace kessel::test
