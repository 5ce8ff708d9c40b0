// Periodic state of an open heart chamber without RCR outlets (lpn/periodic.hpp, slow_states):
// on svZeroDSolver's chamber_elastance_inductor (pressure inlet, valve, chamber, valve, RC
// vessel, resistance) the chamber's filling settles by about 3e-4 of its distance per cycle, so
// plain cycling needs 5.6·10⁴–2.5·10⁵ cycles to a 1e-11 change. Shooting on the chamber's volume
// matches those runs within 1e-5 of each observed variable's peak (measured: 4.4e-6), in a few
// cycles.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "../../support/cli.hpp"
#include "io/svzerod_model.hpp"
#include "lpn/periodic.hpp"

using namespace kessel;

TEST_CASE(
    "periodic: an open chamber without RCR outlets shoots on its volume and matches plain cycling "
    "within 1e-5") {
  const io::LoadedModel m =
      io::load_model_file(test::case_file("chamber_elastance_inductor.json").string());
  CHECK(lpn::slow_states(*m.model) == std::vector<int>{m.model->variable_index("Vc:ventricle")});
  std::vector<lpn::Observable> obs;
  for (const char* name : {"pressure:ventricle:valve1", "Vc:ventricle", "flow:valve1:vessel"}) {
    REQUIRE(m.model->variable_index(name) >= 0);
    for (auto s : {lpn::Statistic::kMax, lpn::Statistic::kMean, lpn::Statistic::kAmplitude})
      obs.push_back({m.model->variable_index(name), s, 0.0});
  }
  const auto& names = m.model->parameter_names();
  const auto emax = static_cast<std::size_t>(
      std::find(names.begin(), names.end(), "ventricle.Emax") - names.begin());
  REQUIRE(emax < names.size());
  lpn::Workspace ws(*m.model);
  for (double theta : {-0.5, -0.25, 0.0, 0.25, 0.5}) {
    CAPTURE(theta);
    std::vector<double> p = m.model->default_parameters(), periodic(obs.size()),
                        settled(obs.size());
    p[emax] *= std::exp(theta);
    const auto a =
        lpn::simulate_periodic(*m.model, m.settings, p.data(), {}, obs, ws, periodic.data());
    lpn::PeriodicOptions plain;
    plain.tolerance = 1e-11;
    plain.shooting = false;
    plain.max_cycles = 400000;
    const auto b =
        lpn::simulate_periodic(*m.model, m.settings, p.data(), plain, obs, ws, settled.data());
    REQUIRE_MESSAGE(a.simulation.status == lpn::SolveStatus::kOk, a.simulation.message());
    REQUIRE_MESSAGE(b.simulation.status == lpn::SolveStatus::kOk, b.simulation.message());
    CHECK(a.cycles <= 8);
    CHECK(b.cycles >= 50000);  // what the shooting saves
    double worst = 0.0;
    for (std::size_t k = 0; k < obs.size(); ++k) {
      CAPTURE(k);
      // Relative to the variable's peak (its max observable): the valve's mean flow is ~0 at
      // θ = −0.5, where the chamber hardly ejects.
      const double peak = std::fabs(settled[k - k % 3]);
      const double err =
          std::fabs(periodic[k] - settled[k]) / std::max(std::fabs(settled[k]), peak);
      worst = std::max(worst, err);
      CHECK(err <= 1e-5);
    }
    MESSAGE("theta " << theta << ": " << a.cycles << " cycles (plain to 1e-11: " << b.cycles
                     << "), worst " << worst);
  }
}

// A two-grid start (lpn/periodic.hpp step 4) does not transfer on an open chamber: its coarse
// periodic state, taken up by the fine solve, fell back to the cold solve at each θ below (a
// cold restart after a wasted coarse run). So a two-grid
// request there is the cold solve itself, bit for bit, without the wasted coarse run.
TEST_CASE("periodic: an open chamber's two-grid request is its cold solve") {
  const io::LoadedModel m =
      io::load_model_file(test::case_file("chamber_elastance_inductor.json").string());
  std::vector<lpn::Observable> obs;
  for (const char* name : {"pressure:ventricle:valve1", "Vc:ventricle", "flow:valve1:vessel"})
    for (auto s : {lpn::Statistic::kMax, lpn::Statistic::kMin, lpn::Statistic::kMean})
      obs.push_back({m.model->variable_index(name), s, 0.0});
  const auto& names = m.model->parameter_names();
  const auto emax = static_cast<std::size_t>(
      std::find(names.begin(), names.end(), "ventricle.Emax") - names.begin());
  lpn::Workspace ws(*m.model);
  for (double theta : {-0.5, 0.0, 0.5}) {
    CAPTURE(theta);
    std::vector<double> p = m.model->default_parameters(), cold(obs.size()), warm(obs.size());
    p[emax] *= std::exp(theta);
    const auto a = lpn::simulate_periodic(*m.model, m.settings, p.data(), {}, obs, ws, cold.data());
    lpn::PeriodicOptions two_grid;
    two_grid.two_grid = 5;
    const auto b =
        lpn::simulate_periodic(*m.model, m.settings, p.data(), two_grid, obs, ws, warm.data());
    REQUIRE_MESSAGE(a.simulation.status == lpn::SolveStatus::kOk, a.simulation.message());
    REQUIRE_MESSAGE(b.simulation.status == lpn::SolveStatus::kOk, b.simulation.message());
    CHECK(b.coarse_cycles == 0);
    CHECK_FALSE(b.transferred);
    CHECK(b.cycles == a.cycles);
    CHECK(warm == cold);
    // The halves (delayed acceptance's surrogate, then the full solve): no transfer is handed on,
    // so the full solve is the cold one at once, not after transfer_cycles of trying.
    std::vector<double> transfer(lpn::transfer_size(*m.model), -1.0), coarse(obs.size()),
        fine(obs.size());
    lpn::simulate_periodic_coarse(*m.model, m.settings, 5, p.data(), {}, obs, ws, coarse.data(),
                                  transfer.data());
    CHECK(transfer[0] == 0.0);  // invalid
    const auto f = lpn::simulate_periodic_from(*m.model, m.settings, p.data(), {}, obs, ws,
                                               fine.data(), transfer.data());
    CHECK(f.transfer_failed);
    CHECK(f.cycles == a.cycles);
    CHECK(fine == cold);
  }
}
