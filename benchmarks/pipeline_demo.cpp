// pipeline_demo — the shipped demo `kessel pipeline examples/0104_0001/pipeline.json` timed as a
// user runs it: the whole run's wall time on 2 cores, and that of a rerun of the finished
// workdir.
//
//   pipeline_demo [--particles N] [--workdir DIR] [--threads T]
//
// Runs the whole pipeline in a fresh workdir (default /tmp/kessel_pipeline_demo), then reruns
// it, and reports both wall times, the per-stage evaluations and the error metrics; --particles
// runs a copy of the demo config with another particle count (for quick checks). Last line one
// JSON object.
#include <sys/wait.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

double timed(const std::string& cmd, int* code) {
  const auto t0 = std::chrono::steady_clock::now();
  const int status = std::system(cmd.c_str());
  *code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

json read_json(const fs::path& p) {
  std::ifstream in(p);
  return json::parse(in);
}

}  // namespace

int main(int argc, char** argv) {
  int particles = 0, threads = 2;
  fs::path workdir = "/tmp/kessel_pipeline_demo";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--particles" && i + 1 < argc) particles = std::atoi(argv[++i]);
    else if (a == "--workdir" && i + 1 < argc) workdir = argv[++i];
    else if (a == "--threads" && i + 1 < argc) threads = std::atoi(argv[++i]);
    else {
      std::fprintf(stderr, "usage: pipeline_demo [--particles N] [--workdir DIR] [--threads T]\n");
      return 2;
    }
  }
  const fs::path examples = fs::path(KESSEL_EXAMPLES) / "0104_0001";
  fs::path config = examples / "pipeline.json";
  fs::remove_all(workdir);
  if (particles > 0) {  // a copy with absolute paths and the particle count changed
    json cfg = read_json(config);
    cfg["model"] = (examples / "model.json").string();
    cfg["observations"]["from_model"] = (examples / "surrogate.json").string();
    cfg["high_fidelity"]["model"] = (examples / "surrogate.json").string();
    cfg["smc"]["particles"] = particles;
    config = workdir.string() + "-config.json";
    std::ofstream(config) << cfg.dump(2);
  }
  const std::string cmd = std::string(KESSEL_BINARY) + " pipeline " + config.string() + " --workdir " +
                          workdir.string() + " --threads " + std::to_string(threads);
  const std::string log = workdir.string() + ".log";
  int first_code = 0, rerun_code = 0;
  std::printf("pipeline_demo: %s (log %s)\n", cmd.c_str(), log.c_str());
  std::fflush(stdout);
  const double first = timed(cmd + " > " + log + " 2>&1", &first_code);
  const double rerun = timed(cmd + " >> " + log + " 2>&1", &rerun_code);
  json out = {{"benchmark", "pipeline_demo"}, {"config", config.string()}, {"threads", threads},
              {"wall_s", first}, {"rerun_wall_s", rerun}, {"exit_code", first_code},
              {"rerun_exit_code", rerun_code}, {"target_wall_s", 1500.0}, {"target_rerun_wall_s", 30.0}};
  std::printf("\n| run | wall s | exit | target |\n|---|---|---|---|\n");
  std::printf("| whole pipeline | %.1f | %d | <= 1500 s |\n| rerun (all stages skipped) | %.2f | %d | <= 30 s |\n",
              first, first_code, rerun, rerun_code);
  if (first_code == 0) {
    std::printf("\n| stage | evaluations |\n|---|---|\n");
    for (const char* s : {"1-smc-geometric", "4-smc-optimized"}) {
      const json st = read_json(workdir / s / "stage.json");
      std::printf("| %s | %ld |\n", s, st.value("evaluations", 0L));
      out[s] = {{"evaluations", st.value("evaluations", 0L)}};
    }
    const json errors = read_json(workdir / "3-optimization/errors.json");
    out["errors"] = errors;
    std::printf("\neps_P,max / eps_Q,max vs the surrogate: geometric %.3f %% / %.3f %%, optimized %.4f %% / %.4f %%\n",
                100 * errors["geometric"]["epsilon_P_max"].get<double>(), 100 * errors["geometric"]["epsilon_Q_max"].get<double>(),
                100 * errors["optimized"]["epsilon_P_max"].get<double>(), 100 * errors["optimized"]["epsilon_Q_max"].get<double>());
  }
  std::printf("%s\n", out.dump().c_str());
  return first_code == 0 && rerun_code == 0 ? 0 : 1;
}
