// The periodic-steady-state evaluation used by the samplers must agree with a long plain run
// (the peer's way: many cycles) to 1e-4 relative on every observable, in far fewer cycles.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>

#include "io/svzerod_model.hpp"
#include "lpn/periodic.hpp"

namespace {

using namespace kessel;
namespace fs = std::filesystem;

fs::path case_file(const std::string& rel) {
  const fs::path shared = fs::path(KESSEL_SHARED_CASES) / "svzerod" / rel;
  return fs::exists(shared) ? shared : fs::path(KESSEL_TEST_DATA) / "svzerod" / rel;
}

// Inlet min/max pressure, mean flow and min/max/mean pressure at every RCR outlet.
std::vector<lpn::Observable> observables_of(const lpn::Model& model, const lpn::ForwardModel& fm) {
  std::vector<lpn::Observable> obs{{model.node_pressure(0), lpn::Statistic::kMin},
                                   {model.node_pressure(0), lpn::Statistic::kMax}};
  for (const auto& o : fm.windkessels()) {
    const int node = model.element(o.element).inlet_nodes()[0];
    obs.push_back({model.node_flow(node), lpn::Statistic::kMean});
    obs.push_back({model.node_pressure(node), lpn::Statistic::kMin});
    obs.push_back({model.node_pressure(node), lpn::Statistic::kMax});
    obs.push_back({model.node_pressure(node), lpn::Statistic::kMean});
  }
  return obs;
}

void check_against_long_run(const char* file, double resistance_scale) {
  const io::LoadedModel m = io::load_model_file(case_file(file).string());
  lpn::SimulationSettings long_run = m.settings;
  long_run.number_of_cardiac_cycles = 60;  // 0.61⁶⁰ ≈ 1e-13: periodic to round-off
  const lpn::ForwardModel fm(*m.model, long_run);
  const auto obs = observables_of(*m.model, fm);
  auto params = fm.defaults();
  for (int k = 0; k < static_cast<int>(fm.windkessels().size()); ++k) {
    const auto& o = fm.windkessels()[static_cast<std::size_t>(k)];
    // Scale Rp and Rd, keep τ = Rd·C (the calibration's parameterization).
    const double s = k % 2 == 0 ? resistance_scale : 1.0 / resistance_scale;
    fm.set_windkessel(params, k, params[o.Rp] * s, params[o.C] / s, params[o.Rd] * s);
  }
  lpn::Workspace ws(*m.model);
  std::vector<double> reference(obs.size()), fast(obs.size());
  REQUIRE(fm.evaluate(params.data(), obs, ws, reference.data()).status == lpn::SolveStatus::kOk);
  const auto summary = lpn::simulate_periodic(*m.model, m.settings, params.data(), {}, obs, ws,
                                              fast.data());
  REQUIRE(summary.simulation.status == lpn::SolveStatus::kOk);
  CHECK(summary.converged);
  MESSAGE(std::string(file) << " scale " << resistance_scale << ": " << summary.cycles << " cycles");
  CHECK(summary.cycles <= 8);
  for (std::size_t k = 0; k < obs.size(); ++k) {
    CAPTURE(k);
    CHECK(std::fabs(fast[k] - reference[k]) <= 1e-4 * std::fabs(reference[k]));
  }
}

}  // namespace

TEST_CASE("periodic state of 0104_0001 matches a 60-cycle run to 1e-4") {
  for (double scale : {1.0, 3.0, 0.3}) check_against_long_run("vmr/reference/0104_0001_optimal_from_0d.json", scale);
}

TEST_CASE("periodic state of 0140_2001 matches a 60-cycle run to 1e-4") {
  check_against_long_run("vmr/reference/0140_2001_optimal_from_0d.json", 2.0);
}
