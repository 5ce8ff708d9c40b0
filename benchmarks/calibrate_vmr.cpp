// calibrate_vmr — one `kessel calibrate` SMC run of 0104_0001 in-process (issue 5's target:
// 10⁴ particles, SNR 100, synthetic data from the file's own values, ≤ 10 min wall on 2 cores,
// ≥ 1.8× speed-up from 1 to 2 threads).
//
//   calibrate_vmr [--particles N] [--scaling-particles M] [--model FILE] [--skip-scaling]
//
// Runs N particles with 2 threads (the target run), then M particles (default 2000) with 1 and
// with 2 threads for the speed-up (the same seed, so both make exactly the same evaluations).
// Reports wall time, process CPU time, evaluations (of the full model; the delayed-acceptance
// surrogate's apart), CPU ms per full evaluation (surrogates included in the CPU), CPU ms per
// likelihood call of either kind, and stages; last line one JSON object.
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <nlohmann/json.hpp>

#include "app/windkessel_calibration.hpp"
#include "smc/prior.hpp"
#include "smc/sampler.hpp"

namespace {

using nlohmann::json;
using namespace kessel;

double process_cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

struct Run {
  int particles = 0, threads = 0, stages = 0;
  long evaluations = 0, surrogate_evaluations = 0;
  double wall = 0.0, cpu = 0.0;
  bool converged = false;
};

Run calibrate(const std::string& model, int particles, int threads) {
  const json config = {{"model", model},
                       {"observations", {{"from_model", true}, {"snr", 100}}},
                       {"smc", {{"particles", particles}, {"seed", 1}}}};
  const app::WindkesselCalibration problem(config, "calibrate_vmr", threads);
  const auto& cfg = problem.config();
  const smc::IndependentPrior prior = app::make_prior(cfg);
  Run r{particles, threads};
  const double cpu0 = process_cpu_seconds();
  const auto t0 = std::chrono::steady_clock::now();
  const smc::SmcResult result = smc::run(prior, problem, cfg.smc);
  r.wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.cpu = process_cpu_seconds() - cpu0;
  r.converged = result.converged();
  r.evaluations = result.state.evaluations();
  r.surrogate_evaluations = result.state.surrogate_evaluations();
  r.stages = result.state.stage;
  return r;
}

void print(const Run& r) {
  std::printf("| %9d | %7d | %9.1f | %9.1f | %11ld | %11ld | %13.2f | %13.2f | %6d | %s |\n", r.particles,
              r.threads, r.wall, r.cpu, r.evaluations, r.surrogate_evaluations,
              1e3 * r.cpu / static_cast<double>(r.evaluations),
              1e3 * r.cpu / static_cast<double>(r.evaluations + r.surrogate_evaluations), r.stages,
              r.converged ? "yes" : "NO");
  std::fflush(stdout);
}

json to_json(const Run& r) {
  return {{"particles", r.particles}, {"threads", r.threads}, {"wall_s", r.wall}, {"cpu_s", r.cpu},
          {"evaluations", r.evaluations}, {"surrogate_evaluations", r.surrogate_evaluations},
          {"cpu_ms_per_evaluation", 1e3 * r.cpu / static_cast<double>(r.evaluations)},
          {"cpu_ms_per_call", 1e3 * r.cpu / static_cast<double>(r.evaluations + r.surrogate_evaluations)},
          {"stages", r.stages}, {"converged", r.converged}};
}

}  // namespace

int main(int argc, char** argv) {
  int particles = 10000, scaling = 2000;
  bool skip_scaling = false;
  std::string model = std::string(KESSEL_EXAMPLES) + "/0104_0001/model.json";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--particles" && i + 1 < argc) particles = std::atoi(argv[++i]);
    else if (a == "--scaling-particles" && i + 1 < argc) scaling = std::atoi(argv[++i]);
    else if (a == "--model" && i + 1 < argc) model = argv[++i];
    else if (a == "--skip-scaling") skip_scaling = true;
    else {
      std::fprintf(stderr, "usage: calibrate_vmr [--particles N] [--scaling-particles M] [--model FILE] [--skip-scaling]\n");
      return 2;
    }
  }
  std::printf("calibrate_vmr: %s, SNR 100, synthetic data, seed 1\n\n", model.c_str());
  std::printf("| particles | threads | wall s | CPU s | evaluations | surrogate evaluations | CPU ms / eval | CPU ms / call | stages | converged |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|\n");
  json out = {{"benchmark", "calibrate_vmr"}, {"model", model}};
  const Run main_run = calibrate(model, particles, 2);
  print(main_run);
  out["target_run"] = to_json(main_run);
  out["target_wall_s"] = 600.0;
  if (!skip_scaling) {
    const Run one = calibrate(model, scaling, 1);
    print(one);
    const Run two = calibrate(model, scaling, 2);
    print(two);
    const double speedup = one.wall / two.wall;
    std::printf("\nspeed-up 1 -> 2 threads at %d particles: %.2fx (target >= 1.8x)\n", scaling, speedup);
    out["scaling"] = {{"one_thread", to_json(one)}, {"two_threads", to_json(two)}, {"speedup", speedup}};
  }
  std::printf("%s\n", out.dump().c_str());
  return main_run.converged ? 0 : 1;
}
