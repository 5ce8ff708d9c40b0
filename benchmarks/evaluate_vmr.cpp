// One forward evaluation as the samplers call it: the observables of the periodic
// state (min and max pressure at the inlet node, mean flow into each RCR outlet, over one
// period) by lpn::simulate_periodic, for a fixed set of θ draws (total resistance of outlet k
// scaled by e^θ_k, θ_k uniform in [−1, 1], Rd/Rp and τ = Rd·C held; draw 0 is the file).
// Reports per model the median thread CPU time of one evaluation (median over the repeats of
// each draw, then median over draws), cycles integrated, and the largest relative error on any
// observable against a 60-cycle plain run. Last output line: one JSON object with the figures.
// --two-grid K: every evaluation is the two-grid solve (lpn/periodic.hpp, step 4) in its two
// halves, timed apart: the coarse solve on every K-th step (what delayed acceptance's surrogate
// costs; it leaves the transfer) and the fine solve from its transfer (what a full evaluation
// costs beyond its surrogate); ms/eval is their sum.
#include <time.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "io/svzerod_model.hpp"
#include "lpn/observables.hpp"
#include "lpn/periodic.hpp"

#include "timing.hpp"

namespace {

using namespace kessel;
namespace fs = std::filesystem;

using kessel::bench::thread_cpu_seconds;

fs::path model_path(const std::string& name) {
  const std::string rel = "svzerod/vmr/reference/" + name + "_optimal_from_0d.json";
  const fs::path shared = fs::path(KESSEL_SHARED_CASES) / rel;
  return fs::exists(shared) ? shared : fs::path(KESSEL_TEST_DATA) / rel;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

struct Row {
  std::string name;
  int unknowns, outlets;
  double ms, ms_worst, max_error, mean_cycles, target_ms;
  int failures;
  double ms_coarse = 0.0, ms_fine = 0.0;  // --two-grid: the halves (medians over draws)
};

Row measure(const std::string& name, int draws, int repeats, double target_ms, int two_grid) {
  const io::LoadedModel m = io::load_model_file(model_path(name).string());
  const lpn::Model& model = *m.model;
  lpn::SimulationSettings long_run = m.settings;
  long_run.number_of_cardiac_cycles = 60;
  const lpn::ForwardModel fm(model, long_run);
  std::vector<lpn::Observable> obs{{model.node_pressure(0), lpn::Statistic::kMin},
                                   {model.node_pressure(0), lpn::Statistic::kMax}};
  for (const auto& o : fm.windkessels())
    obs.push_back({model.node_flow(model.element(o.element).inlet_nodes()[0]), lpn::Statistic::kMean});
  std::mt19937_64 gen(2026);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  lpn::Workspace ws(model);
  std::vector<double> per_draw, coarse_per_draw, fine_per_draw;
  double worst_error = 0.0, cycles = 0.0;
  int failures = 0;
  for (int d = 0; d < draws; ++d) {
    auto params = fm.defaults();
    for (int k = 0; k < static_cast<int>(fm.windkessels().size()); ++k) {
      const auto& o = fm.windkessels()[static_cast<std::size_t>(k)];
      const double theta = d == 0 ? 0.0 : uniform(gen);
      const double s = std::exp(theta);
      fm.set_windkessel(params, k, params[o.Rp] * s, params[o.C] / s, params[o.Rd] * s);
    }
    std::vector<double> reference(obs.size()), out(obs.size());
    if (fm.evaluate(params.data(), obs, ws, reference.data()).status != lpn::SolveStatus::kOk) ++failures;
    std::vector<double> seconds, coarse_seconds, fine_seconds, transfer(lpn::transfer_size(model));
    lpn::PeriodicSummary summary;
    lpn::PeriodicOptions options;
    for (int r = 0; r < repeats; ++r) {
      const double c0 = thread_cpu_seconds();
      if (two_grid == 0) {
        summary = lpn::simulate_periodic(model, m.settings, params.data(), options, obs, ws, out.data());
      } else {
        lpn::simulate_periodic_coarse(model, m.settings, two_grid, params.data(), options, obs, ws,
                                      out.data(), transfer.data());
        coarse_seconds.push_back(thread_cpu_seconds() - c0);
        const double c1 = thread_cpu_seconds();
        summary = lpn::simulate_periodic_from(model, m.settings, params.data(), options, obs, ws,
                                              out.data(), transfer.data());
        fine_seconds.push_back(thread_cpu_seconds() - c1);
      }
      seconds.push_back(thread_cpu_seconds() - c0);
    }
    if (two_grid > 0) {
      coarse_per_draw.push_back(median(coarse_seconds));
      fine_per_draw.push_back(median(fine_seconds));
    }
    if (summary.simulation.status != lpn::SolveStatus::kOk) ++failures;
    double error = 0.0;
    for (std::size_t k = 0; k < obs.size(); ++k)
      error = std::max(error, std::fabs(out[k] - reference[k]) / std::fabs(reference[k]));
    worst_error = std::max(worst_error, error);
    cycles += summary.cycles;
    per_draw.push_back(median(seconds));
    std::printf("%s draw %2d: %7.3f ms, %d cycles, estimate %.1e, max rel. error %.2e\n",
                name.c_str(), d, 1e3 * per_draw.back(), summary.cycles, summary.predicted_error, error);
  }
  Row row{name, model.num_variables(), static_cast<int>(fm.windkessels().size()),
          1e3 * median(per_draw), 1e3 * *std::max_element(per_draw.begin(), per_draw.end()),
          worst_error, cycles / draws, target_ms, failures};
  if (two_grid > 0) {
    row.ms_coarse = 1e3 * median(coarse_per_draw);
    row.ms_fine = 1e3 * median(fine_per_draw);
  }
  return row;
}

}  // namespace

int main(int argc, char** argv) {
  int repeats = 5, draws = 8;
  int two_grid = 0;
  std::string only;
  for (int i = 1; i + 1 < argc; ++i) {
    if (std::string(argv[i]) == "--repeats") repeats = std::stoi(argv[i + 1]);
    if (std::string(argv[i]) == "--draws") draws = std::stoi(argv[i + 1]);
    if (std::string(argv[i]) == "--only") only = argv[i + 1];
    if (std::string(argv[i]) == "--two-grid") two_grid = std::stoi(argv[i + 1]);
  }
  if (two_grid == 1 || two_grid < 0) {
    std::fprintf(stderr, "evaluate_vmr: --two-grid needs K >= 2\n");
    return 2;
  }
  struct Case {
    const char* name;
    double target_ms;  // a reference figure for 0104_0001 only; 0 = none
  };
  std::vector<Row> rows;
  for (const Case& c : {Case{"0104_0001", 5.0}, Case{"0140_2001", 0.0}, Case{"0080_0001", 0.0}})
    if (only.empty() || only == c.name) rows.push_back(measure(c.name, draws, repeats, c.target_ms, two_grid));
  std::printf("%-10s %8s %7s %13s %12s %10s %14s %9s %8s\n", "model", "unknowns", "outlets",
              "ms/eval (med)", "ms (slowest)", "cycles", "max rel. err", "failures", "target");
  for (const Row& r : rows)
    std::printf("%-10s %8d %7d %13.3f %12.3f %10.2f %14.2e %9d %8.1f\n", r.name.c_str(), r.unknowns,
                r.outlets, r.ms, r.ms_worst, r.mean_cycles, r.max_error, r.failures, r.target_ms);
  if (two_grid > 0) {
    std::printf("two-grid K = %d, halves (median ms over draws):\n", two_grid);
    for (const Row& r : rows)
      std::printf("%-10s coarse %8.3f  fine from its transfer %8.3f\n", r.name.c_str(), r.ms_coarse, r.ms_fine);
  }
  std::printf("{\"benchmark\": \"evaluate_vmr\", \"draws\": %d, \"repeats\": %d, \"two_grid\": %d", draws,
              repeats, two_grid);
  for (const Row& r : rows)
    std::printf(", \"%s_ms_per_eval\": %.4f, \"%s_ms_slowest\": %.4f, \"%s_max_rel_error\": %.3e, "
                "\"%s_mean_cycles\": %.2f, \"%s_failures\": %d",
                r.name.c_str(), r.ms, r.name.c_str(), r.ms_worst, r.name.c_str(), r.max_error,
                r.name.c_str(), r.mean_cycles, r.name.c_str(), r.failures);
  for (const Row& r : rows)
    if (two_grid > 0)
      std::printf(", \"%s_ms_coarse\": %.4f, \"%s_ms_fine\": %.4f", r.name.c_str(), r.ms_coarse,
                  r.name.c_str(), r.ms_fine);
  std::printf("}\n");
  return 0;
}
