// Warm starts of the periodic solve (lpn::PeriodicStart): an MCMC proposal θ' starts
// from its parent particle's periodic state. For each scenario, draws θ' = file + U[−w, w] per
// outlet (0104_0001, total resistance scaled by e^θ, Rd/Rp and τ held) and a parent at
// θ' + σ·N(0, 1); the parent is solved cold (its payload kept), then θ' is solved cold and warm.
// Reports per scenario and start the median thread CPU time, mean cycles, fallbacks to a cold
// start and the largest relative error on any observable against a 60-cycle plain run.
// Machine-independent figures: run under callgrind with --collect-atstart=no; only the timed
// child solves are collected (CALLGRIND_TOGGLE_COLLECT), --mode cold|warm picks one start and
// --scenario I (0–3) one scenario.
// Last output line: one JSON object with the figures.
#if __has_include(<valgrind/callgrind.h>)
#include <valgrind/callgrind.h>
#else
#define CALLGRIND_TOGGLE_COLLECT
#endif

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

struct Scenario {
  const char* name;
  double half_width;  // w: θ' − θ_file ∈ [−w, w] per outlet
  double sigma;       // parent offset per outlet
};

struct Row {
  int id = 0;  // scenario index
  std::string scenario, start;
  double ms = 0.0, cycles = 0.0, max_error = 0.0;
  int fallbacks = 0, failures = 0;
};

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

class Bench {
 public:
  explicit Bench(const fs::path& file)
      : m_(io::load_model_file(file.string())), long_run_(m_.settings), fm_(*m_.model, with_cycles(60)),
        ws_(*m_.model) {
    const lpn::Model& model = *m_.model;
    obs_ = {{model.node_pressure(0), lpn::Statistic::kMin}, {model.node_pressure(0), lpn::Statistic::kMax}};
    for (const auto& o : fm_.windkessels())
      obs_.push_back({model.node_flow(model.element(o.element).inlet_nodes()[0]), lpn::Statistic::kMean});
  }

  std::vector<Row> run(int id, const Scenario& sc, int draws, bool cold, bool warm) {
    std::mt19937_64 gen(2026);
    std::uniform_real_distribution<double> uniform(-sc.half_width, sc.half_width);
    std::normal_distribution<double> normal(0.0, 1.0);
    Row rc{id, sc.name, "cold"}, rw{id, sc.name, "warm"};
    std::vector<double> tc, tw;
    std::vector<double> payload(lpn::payload_size(*m_.model)), next(payload.size());
    std::vector<double> reference(obs_.size()), out(obs_.size());
    for (int d = 0; d < draws; ++d) {
      std::vector<double> child = fm_.defaults(), parent = fm_.defaults();
      for (int k = 0; k < static_cast<int>(fm_.windkessels().size()); ++k) {
        const double t = uniform(gen), tp = t + sc.sigma * normal(gen);
        scale(child, k, std::exp(t));
        scale(parent, k, std::exp(tp));
      }
      fm_.evaluate(child.data(), obs_, ws_, reference.data());
      lpn::simulate_periodic(*m_.model, m_.settings, parent.data(), {}, obs_, ws_, out.data(),
                             {nullptr, payload.data()});
      if (cold) solve(child, {nullptr, next.data()}, reference, out, rc, tc);
      if (warm) solve(child, {payload.data(), next.data()}, reference, out, rw, tw);
    }
    std::vector<Row> rows;
    for (auto* r : {&rc, &rw}) {
      const auto& t = r == &rc ? tc : tw;
      if (t.empty()) continue;
      r->ms = 1e3 * median(t);
      r->cycles /= draws;
      rows.push_back(*r);
    }
    return rows;
  }

 private:
  lpn::SimulationSettings with_cycles(int n) {
    long_run_.number_of_cardiac_cycles = n;
    return long_run_;
  }
  void scale(std::vector<double>& p, int k, double s) const {
    const auto& o = fm_.windkessels()[static_cast<std::size_t>(k)];
    fm_.set_windkessel(p, k, p[o.Rp] * s, p[o.C] / s, p[o.Rd] * s);
  }
  void solve(const std::vector<double>& params, const lpn::PeriodicStart& start,
             const std::vector<double>& reference, std::vector<double>& out, Row& row,
             std::vector<double>& seconds) {
    const double c0 = bench::thread_cpu_seconds();
    CALLGRIND_TOGGLE_COLLECT;
    const auto s = lpn::simulate_periodic(*m_.model, m_.settings, params.data(), {}, obs_, ws_,
                                          out.data(), start);
    CALLGRIND_TOGGLE_COLLECT;
    seconds.push_back(bench::thread_cpu_seconds() - c0);
    row.cycles += s.cycles;
    row.fallbacks += s.warm_failed ? 1 : 0;
    if (s.simulation.status != lpn::SolveStatus::kOk) ++row.failures;
    for (std::size_t k = 0; k < out.size(); ++k)
      row.max_error = std::max(row.max_error, std::fabs(out[k] - reference[k]) / std::fabs(reference[k]));
  }

  io::LoadedModel m_;
  lpn::SimulationSettings long_run_;
  lpn::ForwardModel fm_;
  lpn::Workspace ws_;
  std::vector<lpn::Observable> obs_;
};

}  // namespace

int main(int argc, char** argv) {
  int draws = 10, only = -1;
  std::string mode = "both";
  for (int i = 1; i + 1 < argc; ++i) {
    if (std::string(argv[i]) == "--draws") draws = std::stoi(argv[i + 1]);
    if (std::string(argv[i]) == "--mode") mode = argv[i + 1];
    if (std::string(argv[i]) == "--scenario") only = std::stoi(argv[i + 1]);
  }
  const std::string rel = "svzerod/vmr/reference/0104_0001_optimal_from_0d.json";
  const fs::path shared = fs::path(KESSEL_SHARED_CASES) / rel;
  Bench bench(fs::exists(shared) ? shared : fs::path(KESSEL_TEST_DATA) / rel);
  const Scenario scenarios[] = {{"posterior, small step", 0.2, 0.05},
                                {"posterior, SMC step", 0.2, 0.15},
                                {"posterior, large step", 0.2, 0.3},
                                {"prior box edge", 2.0, 0.3}};
  std::vector<Row> rows;
  for (int i = 0; i < 4; ++i)
    if (only < 0 || only == i)
      for (const Row& r : bench.run(i, scenarios[i], draws, mode != "warm", mode != "cold")) rows.push_back(r);
  std::printf("%-24s %-5s %10s %8s %10s %14s %9s\n", "scenario", "start", "ms (med)", "cycles",
              "fallbacks", "max rel. err", "failures");
  for (const Row& r : rows)
    std::printf("%-24s %-5s %10.3f %8.2f %10d %14.2e %9d\n", r.scenario.c_str(), r.start.c_str(),
                r.ms, r.cycles, r.fallbacks, r.max_error, r.failures);
  std::printf("{\"benchmark\": \"warm_start\", \"draws\": %d", draws);
  for (const Row& r : rows)
    std::printf(", \"%d_%s_ms\": %.4f, \"%d_%s_cycles\": %.2f, \"%d_%s_max_rel_error\": %.3e, \"%d_%s_fallbacks\": %d",
                r.id, r.start.c_str(), r.ms, r.id, r.start.c_str(), r.cycles, r.id, r.start.c_str(),
                r.max_error, r.id, r.start.c_str(), r.fallbacks);
  std::printf("}\n");
  return 0;
}
