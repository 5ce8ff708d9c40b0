// smc_memory — the SMC memory estimate (WindkesselCalibration::memory_estimate, which refuses a
// config above 3/4 of the memory the process may use) against the peak RSS of `kessel
// calibrate` runs: for each model, two runs at N₁ and N₂ particles, and the measured cost per
// particle (ΔRSS/ΔN, so the process's fixed part drops out) against the estimate's.
//
//   smc_memory [--small N1] [--large N2] [--threads T]
//
// Defaults N₁ = 4000, N₂ = 100000 (0104_0001 at a tenth of them), 2 threads; synthetic data, SNR
// 4, one MCMC move per stage (the clouds' size, not the moves, sets the memory).
#include <fcntl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "app/windkessel_calibration.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct Case {
  std::string name;
  json config;  // without smc.particles and output
  int scale_down = 1;  // N₁, N₂ divided by this (the expensive model)
};

fs::path case_file(const std::string& name) {
  const fs::path shared = fs::path(KESSEL_SHARED_CASES) / "svzerod" / name;
  return fs::exists(shared) ? shared : fs::path(KESSEL_TEST_DATA) / "svzerod" / name;
}

// θ = ln(Rp), ln(Rd), ln(C) of both outlets of the bifurcation: six parameters.
json six_parameters() {
  json list = json::array();
  for (const char* block : {"OUT1", "OUT2"})
    for (const char* name : {"Rp", "Rd", "C"})
      list.push_back({{"block", block}, {"name", name}, {"transform", "log_scale"},
                      {"prior", {{"type", "uniform"}, {"lower", -0.5}, {"upper", 0.5}}}});
  return list;
}

std::vector<Case> cases() {
  const json smc = {{"seed", 3}, {"mcmc_steps", 1}};
  const json obs = {{"from_model", true}, {"snr", 4}};
  return {
      {"pulsatileFlow_R_RCR", {{"model", case_file("pulsatileFlow_R_RCR.json")}, {"observations", obs}, {"smc", smc}}},
      {"bifurcation, 6 θ",
       {{"model", case_file("pulsatileFlow_bifurcationR_RCR_cycle_error.json")},
        {"parameters", six_parameters()},
        {"observations", obs},
        {"smc", smc}}},
      {"0104_0001", {{"model", fs::path(KESSEL_EXAMPLES) / "0104_0001" / "model.json"}, {"observations", obs}, {"smc", smc}},
       10},
  };
}

// Peak RSS in bytes of `kessel calibrate config --threads T` (its own, via wait4); exits on failure.
double peak_rss(const fs::path& config, int threads) {
  const pid_t pid = fork();
  if (pid == 0) {
    const std::string t = std::to_string(threads);
    const int null = ::open("/dev/null", O_WRONLY);
    dup2(null, 1);
    dup2(null, 2);
    execl(KESSEL_BINARY, KESSEL_BINARY, "calibrate", config.c_str(), "--threads", t.c_str(), nullptr);
    _exit(127);
  }
  int status = 0;
  rusage usage{};
  if (pid < 0 || wait4(pid, &status, 0, &usage) != pid || !WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    std::fprintf(stderr, "smc_memory: kessel calibrate %s failed\n", config.c_str());
    std::exit(1);
  }
  return static_cast<double>(usage.ru_maxrss) * 1024.0;
}

struct Row {
  std::string name;
  int d = 0, p = 0, n1 = 0, n2 = 0;
  double rss1 = 0, rss2 = 0, measured = 0, estimated = 0;
};

Row measure(const Case& c, int n1, int n2, int threads, const fs::path& dir) {
  Row row{c.name, 0, 0, n1 / c.scale_down, n2 / c.scale_down};
  double estimate[2];
  for (int k = 0; k < 2; ++k) {
    json cfg = c.config;
    cfg["smc"]["particles"] = k == 0 ? row.n1 : row.n2;
    cfg["output"] = (dir / "posterior.h5").string();
    const fs::path file = dir / "calibrate.json";
    std::ofstream(file) << cfg.dump(2);
    const kessel::app::WindkesselCalibration problem(cfg, file.string(), threads);
    estimate[k] = problem.memory_estimate();
    row.d = problem.dimension();
    row.p = problem.payload_size();
    (k == 0 ? row.rss1 : row.rss2) = peak_rss(file, threads);
  }
  row.measured = (row.rss2 - row.rss1) / (row.n2 - row.n1);
  row.estimated = (estimate[1] - estimate[0]) / (row.n2 - row.n1);
  return row;
}

int argument(int argc, char** argv, const char* name, int fallback) {
  for (int i = 1; i + 1 < argc; ++i)
    if (std::string(argv[i]) == name) return std::atoi(argv[i + 1]);
  return fallback;
}

}  // namespace

int main(int argc, char** argv) {
  const int n1 = argument(argc, argv, "--small", 4000), n2 = argument(argc, argv, "--large", 100000);
  const int threads = argument(argc, argv, "--threads", 2);
  if (!(n1 >= 100 && n2 > n1)) {
    std::fprintf(stderr, "usage: smc_memory [--small N1] [--large N2] [--threads T] (100 <= N1 < N2)\n");
    return 2;
  }
  const fs::path dir = fs::temp_directory_path() / ("kessel_smc_memory_" + std::to_string(getpid()));
  fs::create_directories(dir);
  std::vector<Row> rows;
  for (const Case& c : cases()) rows.push_back(measure(c, n1, n2, threads, dir));
  fs::remove_all(dir);
  std::printf("%-22s %3s %3s %7s %7s %10s %10s %14s %14s %6s\n", "model", "d", "p", "N1", "N2", "RSS1 MiB",
              "RSS2 MiB", "measured B/N", "estimate B/N", "ratio");
  json out = json::object();
  double worst = 0.0;
  for (const Row& r : rows) {
    std::printf("%-22s %3d %3d %7d %7d %10.1f %10.1f %14.0f %14.0f %6.2f\n", r.name.c_str(), r.d, r.p, r.n1, r.n2,
                r.rss1 / 1048576.0, r.rss2 / 1048576.0, r.measured, r.estimated, r.measured / r.estimated);
    out[r.name] = {{"measured_bytes_per_particle", std::round(r.measured)},
                   {"estimated_bytes_per_particle", std::round(r.estimated)}};
    worst = std::max(worst, r.measured / r.estimated);
  }
  std::printf("largest measured/estimated: %.2f (at most 1: the estimate covers the runs)\n", worst);
  out["largest_ratio"] = worst;
  out["threads"] = threads;
  std::printf("%s\n", out.dump().c_str());
  return 0;
}
