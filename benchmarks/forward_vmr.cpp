// Forward-solver speed on the three VMR models (svZeroDSolver inputs, file settings), one
// thread, in-process: time per cardiac cycle and per time step (median of repeats), Newton
// iterations and LU factorizations, growth with the number of unknowns, peak memory; the time
// per cycle of each of 4 runs taken together in lanes (lpn/lanes.hpp; their outlets' Rp and Rd
// scaled by up to ±1 %, each run the same bits as alone); and the peer's marginal CPU time per
// cycle as a process, timed in the same run (peer_process.hpp; --peer PATH, default
// build/peer/svzerodsolver from scripts/build_peer.sh).
// Last output line: one JSON object with the figures.
//   build/benchmarks/forward_vmr [--repeats R] [--only NAME] [--peer PATH]
#include <sys/resource.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "io/svzerod_model.hpp"
#include "lpn/integrator.hpp"
#include "lpn/lanes.hpp"
#include "lpn/observables.hpp"
#include "lpn/simulation.hpp"
#include "lpn/workspace.hpp"
#include "peer_process.hpp"
#include "timing.hpp"

namespace {

using namespace kessel;
namespace fs = std::filesystem;

using kessel::bench::thread_cpu_seconds;

class NullObserver final : public lpn::StateObserver {
 public:
  void record(double, const double*, const double*) override {}
};

fs::path model_path(const std::string& name) {
  const std::string rel = "svzerod/vmr/reference/" + name + "_optimal_from_0d.json";
  const fs::path shared = fs::path(KESSEL_SHARED_CASES) / rel;
  return fs::exists(shared) ? shared : fs::path(KESSEL_TEST_DATA) / rel;
}

struct Row {
  std::string name;
  int unknowns, nnz, steps_per_cycle, cycles;
  double ms_per_cycle, us_per_step, newton_per_step, factorizations, peer_ms, target_ms;
  double lanes_ms_per_cycle = 0.0;
};

// Median thread CPU time of W runs of the file's cycles together (step_lanes from each run's
// steady pre-run), per run and cycle; the fraction of steps taken in lanes into in_lanes.
double measure_lanes(const io::LoadedModel& m, int repeats, double& in_lanes) {
  constexpr int W = lpn::Lanes::W;
  const auto& s = m.settings;
  const lpn::Model& model = *m.model;
  std::vector<std::vector<double>> params(W, model.default_parameters());
  const lpn::ForwardModel fm(model, s);
  for (int l = 0; l < W; ++l)
    for (std::size_t o = 0; o < fm.windkessels().size(); ++o)
      for (const int k : {fm.windkessels()[o].Rp, fm.windkessels()[o].Rd})
        params[static_cast<std::size_t>(l)][static_cast<std::size_t>(k)] *=
            std::exp(0.01 * std::sin(1.3 * l + static_cast<double>(o)));
  const int steps = (s.number_of_time_pts_per_cardiac_cycle - 1) * s.number_of_cardiac_cycles;
  const lpn::IntegratorSettings is{s.rho_infty,
                                   s.cardiac_period / (s.number_of_time_pts_per_cardiac_cycle - 1),
                                   s.absolute_tolerance, s.maximum_nonlinear_iterations};
  const lpn::EvalContext unsteady{0.0, false, s.cardiac_period, nullptr};
  std::vector<double> cpu;
  for (int r = 0; r < repeats; ++r) {
    std::vector<lpn::Workspace> spaces;
    for (int l = 0; l < W; ++l) spaces.emplace_back(model);
    lpn::Workspace* ws[W];
    const double* p[W];
    const double c0 = thread_cpu_seconds();
    for (int l = 0; l < W; ++l) {
      ws[l] = &spaces[static_cast<std::size_t>(l)];
      p[l] = params[static_cast<std::size_t>(l)].data();
      lpn::initialize_state(model, s, p[l], *ws[l]);
      lpn::GeneralizedAlpha(model, is).begin(p[l], unsteady, *ws[l]);
    }
    lpn::SolveStatus status[W];
    const lpn::LaneSteps count =
        lpn::step_lanes(model, is, p, unsteady, ws, steps, status, nullptr);
    cpu.push_back(thread_cpu_seconds() - c0);
    in_lanes = count.in_lanes / static_cast<double>(steps);
  }
  std::sort(cpu.begin(), cpu.end());
  return 1e3 * cpu[cpu.size() / 2] / (W * s.number_of_cardiac_cycles);
}

Row measure(const std::string& name, double peer_ms, double target_ms, int repeats) {
  const io::LoadedModel m = io::load_model_file(model_path(name).string());
  const auto& s = m.settings;
  std::vector<double> seconds, cpu;
  lpn::SolveCounters counters;
  for (int r = 0; r < repeats; ++r) {
    lpn::Workspace ws(*m.model);
    NullObserver none;
    const auto t0 = std::chrono::steady_clock::now();
    const double c0 = thread_cpu_seconds();
    const auto summary = lpn::simulate(*m.model, s, m.model->default_parameters().data(), ws, none);
    cpu.push_back(thread_cpu_seconds() - c0);
    seconds.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    if (summary.status != lpn::SolveStatus::kOk) std::fprintf(stderr, "%s failed\n", name.c_str());
    counters = ws.counters;
  }
  std::sort(seconds.begin(), seconds.end());
  std::sort(cpu.begin(), cpu.end());
  // Figures below: the median thread CPU time of a repeat. Wall times are printed alongside.
  const double median = cpu[cpu.size() / 2];
  std::printf("%s: per run of %d cycles: CPU median %.3f ms; wall fastest %.3f ms, median %.3f ms\n",
              name.c_str(), s.number_of_cardiac_cycles, 1e3 * median, 1e3 * seconds.front(),
              1e3 * seconds[seconds.size() / 2]);
  const int steps = (s.number_of_time_pts_per_cardiac_cycle - 1) * s.number_of_cardiac_cycles;
  const double total_steps = steps + 31.0;  // plus the steady pre-run
  double in_lanes = 0.0;
  const double lanes_ms = measure_lanes(m, repeats, in_lanes);
  std::printf("%s: 4 runs in lanes: %.3f ms per cycle per run, %.1f %% of the steps in lanes\n",
              name.c_str(), lanes_ms, 100.0 * in_lanes);
  return {name,
          m.model->num_variables(),
          m.model->pattern().nnz(),
          s.number_of_time_pts_per_cardiac_cycle - 1,
          s.number_of_cardiac_cycles,
          1e3 * median / s.number_of_cardiac_cycles,
          1e6 * median / total_steps,
          counters.newton_iterations / static_cast<double>(counters.steps),
          static_cast<double>(counters.factorizations),
          peer_ms,
          target_ms,
          lanes_ms};
}

}  // namespace

int main(int argc, char** argv) {
  int repeats = 7;
  std::string only, peer = fs::exists("build/peer/svzerodsolver") ? "build/peer/svzerodsolver" : "";
  for (int i = 1; i + 1 < argc; ++i) {
    if (std::string(argv[i]) == "--repeats") repeats = std::stoi(argv[i + 1]);
    if (std::string(argv[i]) == "--only") only = argv[i + 1];
    if (std::string(argv[i]) == "--peer") peer = argv[i + 1];
  }
  if (!peer.empty()) peer = fs::absolute(peer).string();
  const fs::path dir = fs::temp_directory_path() / ("forward_vmr." + std::to_string(getpid()));
  fs::create_directories(dir);
  struct Case {
    const char* name;
    double target_ms;
  };
  std::vector<Row> rows;
  for (const Case& c : {Case{"0104_0001", 0.6}, Case{"0140_2001", 1.5}, Case{"0080_0001", 6.0}}) {
    if (!only.empty() && only != c.name) continue;
    // The peer: 6 and 12 cycles (the marginal cost of 6), at least 3 repeats.
    const double peer_ms = peer.empty() ? std::numeric_limits<double>::quiet_NaN()
                                        : bench::process_ms_per_cycle(model_path(c.name), 6, std::max(3, repeats / 2), dir,
                                                                      [&](const fs::path& f) {
                                                                        return std::vector<std::string>{
                                                                            peer, f.string(), (dir / "peer.csv").string()};
                                                                      });
    rows.push_back(measure(c.name, peer_ms, c.target_ms, repeats));
  }
  fs::remove_all(dir);
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  std::printf("%-10s %8s %6s %11s %12s %11s %9s %8s %10s %12s %9s\n", "model", "unknowns", "nnz",
              "steps/cyc", "ms/cycle", "us/step", "newton/st", "LU/run", "peer ms", "lanes ms/run",
              "target");
  for (const Row& r : rows)
    std::printf("%-10s %8d %6d %11d %12.3f %11.3f %9.2f %8.0f %10.1f %12.3f %9.1f\n",
                r.name.c_str(), r.unknowns, r.nnz, r.steps_per_cycle, r.ms_per_cycle, r.us_per_step,
                r.newton_per_step, r.factorizations, r.peer_ms, r.lanes_ms_per_cycle, r.target_ms);
  std::printf("peak RSS of this process: %.1f MiB; per-step cost per unknown: ", usage.ru_maxrss / 1024.0);
  for (const Row& r : rows) std::printf("%s %.1f ns  ", r.name.c_str(), 1e3 * r.us_per_step / r.unknowns);
  std::printf("\n{");
  for (const Row& r : rows)
    std::printf(
        "\"%s_ms_per_cycle\": %.4f, \"%s_us_per_step\": %.4f, \"%s_unknowns\": %d, "
        "\"%s_lanes_ms_per_cycle\": %.4f, ",
        r.name.c_str(), r.ms_per_cycle, r.name.c_str(), r.us_per_step, r.name.c_str(), r.unknowns,
        r.name.c_str(), r.lanes_ms_per_cycle);
  for (const Row& r : rows)
    std::printf("\"%s_peer_ms_per_cycle\": %s, ", r.name.c_str(), bench::json_number(r.peer_ms).c_str());
  std::printf("\"peak_rss_mib\": %.1f, \"repeats\": %d}\n", usage.ru_maxrss / 1024.0, repeats);
  return 0;
}
