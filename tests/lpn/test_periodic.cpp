// The periodic-steady-state evaluation used by the samplers must agree with a long plain run
// (the peer's way: many cycles) to 1e-4 relative on every observable, in far fewer cycles.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "io/svzerod_model.hpp"
#include "lpn/elements/rcr_bc.hpp"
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

// Per-outlet θ: total resistance of outlet k scaled by e^θ_k, Rd/Rp and τ = Rd·C held (the
// calibration's parameterization), over the range an SMC run explores.
std::vector<double> scaled_params(const lpn::ForwardModel& fm, const std::vector<double>& theta) {
  auto params = fm.defaults();
  for (int k = 0; k < static_cast<int>(fm.windkessels().size()); ++k) {
    const auto& o = fm.windkessels()[static_cast<std::size_t>(k)];
    const double s = std::exp(theta[static_cast<std::size_t>(k) % theta.size()]);
    fm.set_windkessel(params, k, params[o.Rp] * s, params[o.C] / s, params[o.Rd] * s);
  }
  return params;
}

// max_cycles: 5 = 0.2 + 1 with tangents, then 1 to 3 checked cycles.
void check_against_long_run(const char* file, const std::vector<std::vector<double>>& thetas,
                            int max_cycles = 5, const lpn::PeriodicOptions& options = {}) {
  const io::LoadedModel m = io::load_model_file(case_file(file).string());
  lpn::SimulationSettings long_run = m.settings;
  long_run.number_of_cardiac_cycles = 60;  // 0.61⁶⁰ ≈ 1e-13: periodic to round-off
  const lpn::ForwardModel fm(*m.model, long_run);
  const auto obs = observables_of(*m.model, fm);
  lpn::Workspace ws(*m.model);
  for (const auto& theta : thetas) {
    const auto params = scaled_params(fm, theta);
    std::vector<double> reference(obs.size()), fast(obs.size());
    REQUIRE(fm.evaluate(params.data(), obs, ws, reference.data()).status == lpn::SolveStatus::kOk);
    ws.counters = {};
    const auto summary = lpn::simulate_periodic(*m.model, m.settings, params.data(), options, obs,
                                                ws, fast.data());
    REQUIRE(summary.simulation.status == lpn::SolveStatus::kOk);
    CHECK(summary.converged);
    if (options.two_grid > 0) {
      MESSAGE("two-grid: " << summary.cycles << " fine cycles after " << summary.coarse_cycles
                           << " coarse, fell back " << summary.transfer_failed << ", "
                           << ws.counters.steps + ws.counters.tangent_steps << " step solves");
      CHECK(summary.transferred != summary.transfer_failed);
    }
    MESSAGE(std::string(file) << " theta[0] " << theta[0] << ": " << summary.cycles << " cycles, estimate "
                 << summary.predicted_error);
    CHECK(summary.cycles <= max_cycles);
    for (std::size_t k = 0; k < obs.size(); ++k) {
      CAPTURE(k);
      CHECK(std::fabs(fast[k] - reference[k]) <= 1e-4 * std::fabs(reference[k]));
    }
  }
}

}  // namespace

// θ vectors (cycled over the outlets): the file values, both ends of the range, mixed signs.
TEST_CASE("periodic state of 0104_0001 matches a 60-cycle run to 1e-4 over theta in [-1, 1]") {
  check_against_long_run("vmr/reference/0104_0001_optimal_from_0d.json",
                         {{0.0}, {1.0}, {-1.0}, {-0.46, -0.80, 0.77, -0.21, -0.49},
                          {0.9, -0.9, 0.3, -0.6, 0.0}});
}

// The SMC's first stages sample the whole prior box [7, 13] (θ ≈ ±3 around the file's values).
// Behind 10–20× outlet resistances the vessel capacitors become slow modes that the P_c shooting
// does not hold, and the chord iteration converges only linearly; Anderson acceleration keeps it
// to a few cycles (without it one of these needed more than 20).
TEST_CASE("periodic state of 0104_0001 matches a 60-cycle run to 1e-4 at the edges of the prior box") {
  check_against_long_run("vmr/reference/0104_0001_optimal_from_0d.json",
                         {{2.5, -2.0, 1.5, 2.8, -1.2}, {-2.5, 2.0, 2.2, -1.9, 2.6},
                          {2.9, 2.9, -2.9, 2.9, 2.9}, {-2.9}},
                         9);
}

TEST_CASE("periodic state of 0140_2001 matches a 60-cycle run to 1e-4 over theta in [-1, 1]") {
  check_against_long_run("vmr/reference/0140_2001_optimal_from_0d.json",
                         {{0.0}, {0.7, -1.0, 0.2}, {-0.8, 0.5, 1.0, -0.3}});
}

// Two-grid start (periodic.hpp, step 4): the periodic state on every 8-th step, taken over at
// the fine grid's quietest phase, then checked fine cycles. Same 1e-4 against 60 cycles, in the
// interior and at the edges of the prior box; in the interior it takes over (no cold fallback)
// and costs fewer step solves (steps + tangent steps, both grids) than the cold solve.
TEST_CASE("periodic: a two-grid start matches a 60-cycle run to 1e-4, in fewer step solves") {
  lpn::PeriodicOptions two_grid;
  // 8 and 16: the calibration's auto factor is min(16, steps per cycle / 50), i.e. 16 on
  // these two (60 coarse steps per cycle on 0104_0001, 55 on 0140_2001).
  for (int k : {8, 16}) {
    CAPTURE(k);
    two_grid.two_grid = k;
    check_against_long_run("vmr/reference/0104_0001_optimal_from_0d.json",
                           {{0.0}, {1.0}, {-1.0}, {-0.46, -0.80, 0.77, -0.21, -0.49}}, 3, two_grid);
    check_against_long_run("vmr/reference/0104_0001_optimal_from_0d.json",
                           {{2.5, -2.0, 1.5, 2.8, -1.2}, {2.9, 2.9, -2.9, 2.9, 2.9}, {-2.9}}, 9, two_grid);
    check_against_long_run("vmr/reference/0140_2001_optimal_from_0d.json",
                           {{0.0}, {0.7, -1.0, 0.2}}, 3, two_grid);
  }
  two_grid.two_grid = 8;
  const io::LoadedModel m =
      io::load_model_file(case_file("vmr/reference/0104_0001_optimal_from_0d.json").string());
  const lpn::ForwardModel fm(*m.model, m.settings);
  const auto obs = observables_of(*m.model, fm);
  lpn::Workspace ws(*m.model);
  const auto params = scaled_params(fm, {0.3, -0.2, 0.5, 0.1, -0.4});
  std::vector<double> cold(obs.size()), fast(obs.size());
  lpn::simulate_periodic(*m.model, m.settings, params.data(), {}, obs, ws, cold.data());
  const long cold_solves = ws.counters.steps + ws.counters.tangent_steps;
  ws.counters = {};
  const auto s = lpn::simulate_periodic(*m.model, m.settings, params.data(), two_grid, obs, ws, fast.data());
  REQUIRE(s.transferred);
  const long solves = ws.counters.steps + ws.counters.tangent_steps;
  MESSAGE("step solves: cold " << cold_solves << ", two-grid " << solves);
  CHECK(solves < 0.8 * cold_solves);
  for (std::size_t k = 0; k < obs.size(); ++k) CHECK(std::fabs(fast[k] - cold[k]) <= 3e-5 * std::fabs(cold[k]));
}

// A two-grid start that has not converged after transfer_cycles gives way to the cold solve: the
// same bits as asking for a cold solve, from whatever the workspace held.
TEST_CASE("periodic: a two-grid start that does not converge falls back to the cold solve") {
  const io::LoadedModel m =
      io::load_model_file(case_file("vmr/reference/0104_0001_optimal_from_0d.json").string());
  const lpn::ForwardModel fm(*m.model, m.settings);
  const auto obs = observables_of(*m.model, fm);
  lpn::Workspace ws(*m.model), other(*m.model);
  const auto params = scaled_params(fm, {0.3, -0.2, 0.5, 0.1, -0.4});
  std::vector<double> cold(obs.size()), fallback(obs.size());
  lpn::PeriodicOptions impatient;
  impatient.two_grid = 8;
  impatient.transfer_cycles = 2;  // the unchecked cycle and one checked cycle
  impatient.tolerance = 1e-7;     // which misses this (its estimate is ~1e-6)
  const auto f = lpn::simulate_periodic(*m.model, m.settings, params.data(), impatient, obs, ws, fallback.data());
  CHECK(f.transfer_failed);
  CHECK_FALSE(f.transferred);
  impatient.two_grid = 0;
  const auto c = lpn::simulate_periodic(*m.model, m.settings, params.data(), impatient, obs, other, cold.data());
  REQUIRE(c.converged);
  CHECK(c.cycles == f.cycles);
  CHECK(cold == fallback);
}

// Plain cycling (no shooting) is the reference method the shooting replaces.
TEST_CASE("periodic: plain cycling reaches the same observables, in many more cycles") {
  const io::LoadedModel m =
      io::load_model_file(case_file("vmr/reference/0104_0001_optimal_from_0d.json").string());
  const lpn::ForwardModel fm(*m.model, m.settings);
  const auto obs = observables_of(*m.model, fm);
  lpn::Workspace ws(*m.model);
  std::vector<double> shot(obs.size()), plain(obs.size());
  const auto params = fm.defaults();
  const auto a = lpn::simulate_periodic(*m.model, m.settings, params.data(), {}, obs, ws, shot.data());
  lpn::PeriodicOptions options;
  options.shooting = false;
  options.tolerance = 1e-6;
  options.max_cycles = 60;
  const auto b = lpn::simulate_periodic(*m.model, m.settings, params.data(), options, obs, ws, plain.data());
  REQUIRE(a.simulation.status == lpn::SolveStatus::kOk);
  REQUIRE(b.simulation.status == lpn::SolveStatus::kOk);
  CHECK(b.cycles > 3 * a.cycles);
  for (std::size_t k = 0; k < obs.size(); ++k) CHECK(std::fabs(shot[k] - plain[k]) <= 1e-4 * std::fabs(plain[k]));
}

// A failure is a status: a non-finite parameter must not throw or abort.
TEST_CASE("periodic: a non-finite Windkessel parameter is a failed status") {
  const io::LoadedModel m =
      io::load_model_file(case_file("vmr/reference/0104_0001_optimal_from_0d.json").string());
  const lpn::ForwardModel fm(*m.model, m.settings);
  const auto obs = observables_of(*m.model, fm);
  lpn::Workspace ws(*m.model);
  auto params = fm.defaults();
  const auto& o = fm.windkessels()[0];
  fm.set_windkessel(params, 0, params[o.Rp], params[o.C], NAN);
  std::vector<double> out(obs.size());
  lpn::PeriodicSummary summary;
  CHECK_NOTHROW(summary = lpn::simulate_periodic(*m.model, m.settings, params.data(), {}, obs, ws, out.data()));
  CHECK(summary.simulation.status != lpn::SolveStatus::kOk);
  // A vessel's resistance: NaN rows outside the Windkessels' (the quasi-static start's), cold
  // and two-grid.
  params = fm.defaults();
  REQUIRE(std::string(m.model->element(0).type()) == "BloodVessel");
  params[static_cast<std::size_t>(m.model->element(0).first_parameter())] = NAN;
  for (const int two_grid : {0, 16}) {
    lpn::PeriodicOptions options;
    options.two_grid = two_grid;
    CHECK_NOTHROW(summary = lpn::simulate_periodic(*m.model, m.settings, params.data(), options,
                                                   obs, ws, out.data()));
    CHECK(summary.simulation.status != lpn::SolveStatus::kOk);
  }
}

// The two halves of step 4 (delayed acceptance keeps the coarse one): coarse, then from its
// transfer, is the one-call two-grid solve bit for bit; an invalid transfer is the cold solve.
TEST_CASE("periodic: the two-grid halves compose to the one-call solve, no transfer means cold") {
  const io::LoadedModel m =
      io::load_model_file(case_file("vmr/reference/0104_0001_optimal_from_0d.json").string());
  const lpn::ForwardModel fm(*m.model, m.settings);
  const auto obs = observables_of(*m.model, fm);
  lpn::Workspace ws(*m.model), other(*m.model);
  const auto params = scaled_params(fm, {-0.6, 0.4, 0.2, -0.3, 0.8});
  lpn::PeriodicOptions options;
  options.two_grid = 8;
  std::vector<double> one(obs.size()), coarse(obs.size()), two(obs.size()), cold(obs.size());
  lpn::simulate_periodic(*m.model, m.settings, params.data(), options, obs, ws, one.data());
  std::vector<double> transfer(lpn::transfer_size(*m.model), -1.0);
  CHECK(transfer.size() == 2 + 2 * 57 + 25);  // 77 unknowns less 10 merged junctions' 2 each
  const auto c = lpn::simulate_periodic_coarse(*m.model, m.settings, 8, params.data(), options, obs,
                                               other, coarse.data(), transfer.data());
  REQUIRE(c.converged);
  CHECK(transfer[0] == 1.0);
  const auto f = lpn::simulate_periodic_from(*m.model, m.settings, params.data(), options, obs, other,
                                             two.data(), transfer.data());
  CHECK(f.transferred);
  CHECK(one == two);
  for (std::size_t k = 0; k < obs.size(); ++k) CHECK(std::fabs(coarse[k] - two[k]) <= 1e-2 * std::fabs(two[k]));
  transfer[0] = 0.0;
  const auto g = lpn::simulate_periodic_from(*m.model, m.settings, params.data(), options, obs, ws,
                                             two.data(), transfer.data());
  CHECK(g.transfer_failed);
  lpn::simulate_periodic(*m.model, m.settings, params.data(), {}, obs, other, cold.data());
  CHECK(two == cold);
}

namespace {

// Twelve θ (5 % apart in ln R) of 0104_0001 for the solves of a batch at once.
struct Batch {
  io::LoadedModel m =
      io::load_model_file(case_file("vmr/reference/0104_0001_optimal_from_0d.json").string());
  lpn::ForwardModel fm{*m.model, m.settings};
  std::vector<lpn::Observable> obs = observables_of(*m.model, fm);
  static constexpr std::size_t kRuns = 12;
  std::vector<std::vector<double>> params;
  std::vector<lpn::Workspace> spaces;
  lpn::PeriodicOptions options;
  Batch() {
    options.two_grid = 16;
    for (std::size_t k = 0; k < kRuns; ++k) {
      std::vector<double> theta(5);
      for (std::size_t j = 0; j < 5; ++j)
        theta[j] = 0.05 * std::sin(1.3 * static_cast<double>(k) + static_cast<double>(j));
      params.push_back(scaled_params(fm, theta));
      spaces.emplace_back(*m.model);
    }
  }
  template <class T>
  static std::vector<T*> pointers(std::vector<std::vector<T>>& v) {
    std::vector<T*> p;
    for (auto& x : v) p.push_back(x.data());
    return p;
  }
  std::vector<const double*> param_pointers() const {
    std::vector<const double*> p;
    for (const auto& x : params) p.push_back(x.data());
    return p;
  }
  std::vector<lpn::Workspace*> workspaces() {
    std::vector<lpn::Workspace*> w;
    for (auto& x : spaces) w.push_back(&x);
    return w;
  }
  std::vector<std::vector<double>> vectors(std::size_t n) const {
    return std::vector<std::vector<double>>(kRuns, std::vector<double>(n, 0.0));
  }
};

void check_same(const lpn::PeriodicSummary& a, const lpn::PeriodicSummary& b) {
  CHECK(a.simulation.status == b.simulation.status);
  CHECK(a.simulation.failed_at == b.simulation.failed_at);
  CHECK(a.cycles == b.cycles);
  CHECK(a.predicted_error == b.predicted_error);
  CHECK(a.converged == b.converged);
  CHECK(a.transferred == b.transferred);
  CHECK(a.transfer_failed == b.transfer_failed);
}

}  // namespace

// Step 4's fine half for twelve θ at once, each from its coarse transfer (two without one: they
// solve cold): each solve is the solve alone to the bit (observables, summary); the plain cycles
// of those sharing a pivot order run in lanes.
TEST_CASE_FIXTURE(Batch,
                  "periodic: a batch's fine solves in lanes are each solve alone to the bit") {
  const std::size_t nt = lpn::transfer_size(*m.model), no = obs.size();
  auto out = vectors(no), transfer = vectors(nt), alone_out = vectors(no);
  std::vector<lpn::PeriodicSummary> fine(kRuns);
  lpn::Workspace ws(*m.model);
  for (std::size_t k = 0; k < kRuns; ++k)
    REQUIRE(lpn::simulate_periodic_coarse(*m.model, m.settings, 16, params[k].data(), options, obs,
                                          ws, out[k].data(), transfer[k].data())
                .converged);
  for (const std::size_t k : {3, 8}) transfer[k][0] = 0.0;  // marked invalid: a cold solve
  auto p = param_pointers();
  auto w = workspaces();
  auto po = pointers(out);
  std::vector<const double*> handoff;
  for (auto& t : transfer) handoff.push_back(t.data());
  const lpn::LaneSteps f =
      lpn::simulate_periodic_from_many(*m.model, m.settings, kRuns, p.data(), options, obs,
                                       w.data(), po.data(), handoff.data(), fine.data());
  for (std::size_t k = 0; k < kRuns; ++k) {
    const auto a = lpn::simulate_periodic_from(*m.model, m.settings, params[k].data(), options, obs,
                                               ws, alone_out[k].data(), transfer[k].data());
    CHECK(a.transferred == (k != 3 && k != 8));
    check_same(fine[k], a);
    CHECK(out[k] == alone_out[k]);
  }
  MESSAGE("steps in lanes: " << f.in_lanes << ", handed back " << f.handed_back);
  CHECK(f.in_lanes > 0);
}

// A waveform (values at phases of the cycle, on and between time steps, at both ends) from the
// periodic solve, which starts its cycles at the model's quietest phase, against a 60-cycle plain
// run whose recorded cycle starts at phase 0: the phases must land in the same place.
TEST_CASE("periodic: waveform samples match a 60-cycle run at the same phases") {
  const io::LoadedModel m = io::load_model_file(case_file("vmr/reference/0104_0001_optimal_from_0d.json").string());
  lpn::SimulationSettings long_run = m.settings;
  long_run.number_of_cardiac_cycles = 60;
  const lpn::ForwardModel fm(*m.model, long_run);
  const double T = m.settings.cardiac_period;
  const double dt = T / (m.settings.number_of_time_pts_per_cardiac_cycle - 1);
  const int outlet_node = m.model->element(fm.windkessels()[2].element).inlet_nodes()[0];
  std::vector<lpn::Observable> obs;
  for (int variable : {m.model->node_pressure(0), m.model->node_flow(outlet_node)})
    for (double tau : {0.0, 0.37 * dt, 17 * dt, 0.13 * T, 0.5 * T + 0.5 * dt, 0.71 * T, T - 0.2 * dt, T})
      obs.push_back({variable, lpn::Statistic::kAt, tau});
  const std::size_t n = obs.size();
  lpn::Workspace ws(*m.model);
  for (const std::vector<double>& theta : {std::vector<double>{0.0}, {0.8, -0.5, 0.3, -0.9, 0.6}}) {
    const auto params = scaled_params(fm, theta);
    std::vector<double> reference(n), fast(n), two_grid(n);
    REQUIRE(fm.evaluate(params.data(), obs, ws, reference.data()).status == lpn::SolveStatus::kOk);
    REQUIRE(lpn::simulate_periodic(*m.model, m.settings, params.data(), {}, obs, ws, fast.data()).converged);
    lpn::PeriodicOptions tg;
    tg.two_grid = 16;
    REQUIRE(lpn::simulate_periodic(*m.model, m.settings, params.data(), tg, obs, ws, two_grid.data()).converged);
    for (std::size_t w = 0; w < 2; ++w) {
      double scale = 0.0;
      for (std::size_t k = 8 * w; k < 8 * w + 8; ++k) scale = std::max(scale, std::fabs(reference[k]));
      for (std::size_t k = 8 * w; k < 8 * w + 8; ++k) {
        CAPTURE(k);
        CHECK(std::fabs(fast[k] - reference[k]) <= 1e-4 * scale);
        CHECK(std::fabs(two_grid[k] - reference[k]) <= 1e-4 * scale);
      }
      // Periodic: the cycle's two ends are the same state.
      CHECK(std::fabs(fast[8 * w] - fast[8 * w + 7]) <= 1e-4 * scale);
    }
  }
}

// No RCR to shoot on: the loop cycles to its periodic state, Anderson-accelerated; the
// reference is plain cycling (no acceleration) to a 1e-11 change per cycle.
// The LV's pressure, volume, the aortic flow and the parameter scaled by e^θ, by name.
struct LoopNames {
  const char *lv_pressure, *lv_volume, *aortic_flow, *elastance;
};
static void check_closed_loop(const char* file, const LoopNames& v,
                              const std::vector<double>& thetas, int plain_cycles_at_least,
                              int cycles_at_most = 12) {
  const io::LoadedModel m = io::load_model_file(case_file(file).string());
  std::vector<lpn::Observable> obs;
  for (const char* name : {v.lv_pressure, v.lv_volume, v.aortic_flow}) {
    REQUIRE(m.model->variable_index(name) >= 0);
    for (auto s : {lpn::Statistic::kMax, lpn::Statistic::kMean, lpn::Statistic::kAmplitude})
      obs.push_back({m.model->variable_index(name), s, 0.0});
  }
  const auto& names = m.model->parameter_names();
  const auto emax =
      static_cast<std::size_t>(std::find(names.begin(), names.end(), v.elastance) - names.begin());
  REQUIRE(emax < names.size());
  lpn::Workspace ws(*m.model);
  int most = 0, fewest_plain = 1 << 30;
  for (double theta : thetas) {
    CAPTURE(theta);
    std::vector<double> p = m.model->default_parameters(), periodic(obs.size()), settled(obs.size());
    p[emax] *= std::exp(theta);
    const auto a = lpn::simulate_periodic(*m.model, m.settings, p.data(), {}, obs, ws, periodic.data());
    lpn::PeriodicOptions plain;
    plain.tolerance = 1e-11;
    plain.shooting = false;
    const auto b = lpn::simulate_periodic(*m.model, m.settings, p.data(), plain, obs, ws, settled.data());
    REQUIRE_MESSAGE(a.simulation.status == lpn::SolveStatus::kOk, a.simulation.message());
    REQUIRE_MESSAGE(b.simulation.status == lpn::SolveStatus::kOk, b.simulation.message());
    most = std::max(most, a.cycles);
    fewest_plain = std::min(fewest_plain, b.cycles);
    double worst = 0.0;
    for (std::size_t k = 0; k < obs.size(); ++k) {
      CAPTURE(k);
      const double err = std::fabs(periodic[k] - settled[k]) / std::fabs(settled[k]);
      worst = std::max(worst, err);
      CHECK(err <= 1e-4);
    }
    MESSAGE(std::string(file) << " theta " << theta << ": " << a.cycles << " cycles (plain to 1e-11: " << b.cycles
                 << "), worst relative error " << worst);
  }
  CHECK(most <= cycles_at_most);
  CHECK(fewest_plain >= plain_cycles_at_least);  // the loop is slow: acceleration is what makes it cheap
}

TEST_CASE("periodic: closed loops through heart chambers match plain cycling to 1e-11 within 1e-4 over LV Emax") {
  check_closed_loop("closed_loop_two_hill.json",
                    {"pressure:LV:AV", "Vc:LV", "flow:AV:AR_SYS", "LV.Emax"},
                    {-1.0, -0.5, 0.0, 0.5, 1.0}, 40);
  check_closed_loop("closedLoopHeart_singleVessel_decomposed.json",
                    {"pressure:MV:LV", "Vc:LV", "flow:AV:aortic_cap", "LV.Emax"},
                    {-1.0, -0.75, -0.5, 0.0, 0.5, 1.0}, 15);
  check_closed_loop("closedLoopHeart_singleVessel.json",
                    {"P_LV:CLH", "V_LV:CLH", "flow:CLH:J_heart_outlet", "CLH.Elv_s"},
                    {-0.5, 0.0, 0.5}, 15, 14);  // the hard valves: 9–13 cycles
}

// The workspace remembers the quietest phase of each grid (Workspace::quietest): a workspace
// that solved another θ first gives a fresh workspace's bits, without a new sweep; a changed
// input of c(t) (an outlet's P_d) sweeps again.
TEST_CASE("periodic: a remembered quietest phase gives a fresh workspace's bits") {
  const io::LoadedModel m =
      io::load_model_file(case_file("vmr/reference/0104_0001_optimal_from_0d.json").string());
  const lpn::ForwardModel fm(*m.model, m.settings);
  const auto obs = observables_of(*m.model, fm);
  lpn::PeriodicOptions options;
  options.two_grid = 16;
  auto solve = [&](const std::vector<double>& params, lpn::Workspace& ws) {
    std::vector<double> out(obs.size());
    REQUIRE(
        lpn::simulate_periodic(*m.model, m.settings, params.data(), options, obs, ws, out.data())
            .converged);
    return out;
  };
  lpn::Workspace used(*m.model);
  solve(scaled_params(fm, {0.5, -0.4, 0.3, 0.1, -0.7}), used);
  REQUIRE(used.quietest.size() == 2);  // the fine grid's transfer time, the coarse start
  const auto params = scaled_params(fm, {-0.6, 0.4, 0.2, -0.3, 0.8});
  lpn::Workspace fresh(*m.model);
  CHECK(solve(params, used) == solve(params, fresh));
  CHECK(used.quietest.size() == 2);  // remembered, not swept again
  auto pd = params;
  pd[static_cast<std::size_t>(m.model->element(fm.windkessels()[0].element).first_parameter() +
                              lpn::RcrBC::kPd)] += 1333.0;
  lpn::Workspace fresh_pd(*m.model);
  CHECK(solve(pd, used) == solve(pd, fresh_pd));
  CHECK(used.quietest.size() == 4);
}

// Step 4's coarse grid solves its steps to kCoarseNewtonFactor × the file's Newton tolerance:
// its observables stay within 1e-4 of the coarse grid's own error (the same coarse solve at the
// file's tolerance against the fine solve), so the surrogate keeps its accuracy.
TEST_CASE(
    "periodic: the coarse grid's looser Newton tolerance moves its observables far less than the "
    "grid does") {
  const io::LoadedModel m =
      io::load_model_file(case_file("vmr/reference/0104_0001_optimal_from_0d.json").string());
  const lpn::ForwardModel fm(*m.model, m.settings);
  const auto obs = observables_of(*m.model, fm);
  const int k = 16;
  lpn::SimulationSettings grid = m.settings;  // the coarse grid at the file's tolerance
  grid.number_of_time_pts_per_cardiac_cycle =
      (m.settings.number_of_time_pts_per_cardiac_cycle - 1) / k + 1;
  lpn::Workspace ws(*m.model);
  for (const std::vector<double>& theta : {std::vector<double>{0.0},
                                           {-0.46, -0.80, 0.77, -0.21, -0.49},
                                           {2.5, -2.0, 1.5, 2.8, -1.2}}) {
    const auto params = scaled_params(fm, theta);
    std::vector<double> fine(obs.size()), tight(obs.size()), loose(obs.size());
    std::vector<double> transfer(lpn::transfer_size(*m.model));
    REQUIRE(lpn::simulate_periodic(*m.model, m.settings, params.data(), {}, obs, ws, fine.data())
                .converged);
    REQUIRE(
        lpn::simulate_periodic(*m.model, grid, params.data(), {}, obs, ws, tight.data()).converged);
    REQUIRE(lpn::simulate_periodic_coarse(*m.model, m.settings, k, params.data(), {}, obs, ws,
                                          loose.data(), transfer.data())
                .converged);
    double grid_error = 0.0, tolerance_error = 0.0;
    for (std::size_t i = 0; i < obs.size(); ++i) {
      grid_error = std::max(grid_error, std::fabs(tight[i] - fine[i]) / std::fabs(fine[i]));
      tolerance_error =
          std::max(tolerance_error, std::fabs(loose[i] - tight[i]) / std::fabs(fine[i]));
    }
    MESSAGE("coarse grid error " << grid_error << ", of its Newton tolerance " << tolerance_error);
    CHECK(grid_error > 1e-4);
    CHECK(tolerance_error < 1e-4 * grid_error);
  }
}

namespace {
// Min/max/mean pressure and mean flow at every boundary condition's node.
std::vector<lpn::Observable> boundary_observables(const lpn::Model& model) {
  std::vector<lpn::Observable> obs;
  for (int i = 0; i < model.num_elements(); ++i) {
    if (model.category(i) != lpn::Category::kBoundaryCondition) continue;
    const lpn::Element& e = model.element(i);
    for (const auto* nodes : {&e.inlet_nodes(), &e.outlet_nodes()})
      for (const int node : *nodes)
        for (const auto s : {lpn::Statistic::kMin, lpn::Statistic::kMax, lpn::Statistic::kMean})
          obs.push_back({model.node_pressure(node), s});
    for (const auto* nodes : {&e.inlet_nodes(), &e.outlet_nodes()})
      for (const int node : *nodes) obs.push_back({model.node_flow(node), lpn::Statistic::kMean});
  }
  return obs;
}

// Checks a periodic solve's observables against a long plain run's, each to 1e-4 of itself (a
// mean near 0: to 1e-12 of the largest observable); returns the worst relative error.
double check_against_long_run(const std::vector<double>& reference,
                              const std::vector<double>& fast) {
  double scale = 0.0;  // a pressure's or flow's size: errors of a mean near 0 against it
  for (const double v : reference) scale = std::max(scale, std::fabs(v));
  double worst = 0.0;  // relative to each observable, or to the scale for a mean near 0
  for (std::size_t k = 0; k < reference.size(); ++k) {
    CAPTURE(k);
    const double error = std::fabs(fast[k] - reference[k]);
    CHECK(error <= 1e-4 * std::fabs(reference[k]) + 1e-12 * scale);
    worst = std::max(worst, error / std::max(std::fabs(reference[k]), 1e-8 * scale));
  }
  return worst;
}

struct LongRunComparison {
  lpn::PeriodicSummary summary;
  std::vector<double> reference, fast;
};

// The periodic solve of a file's model at its defaults and a plain run of reference_cycles.
LongRunComparison against_long_run(const io::LoadedModel& m,
                                   const std::vector<lpn::Observable>& obs, int reference_cycles) {
  lpn::SimulationSettings long_run = m.settings;
  long_run.number_of_cardiac_cycles = reference_cycles;
  const lpn::ForwardModel fm(*m.model, long_run);
  lpn::Workspace ws(*m.model);
  const auto params = fm.defaults();
  LongRunComparison c{{}, std::vector<double>(obs.size()), std::vector<double>(obs.size())};
  REQUIRE(fm.evaluate(params.data(), obs, ws, c.reference.data()).status == lpn::SolveStatus::kOk);
  c.summary =
      lpn::simulate_periodic(*m.model, m.settings, params.data(), {}, obs, ws, c.fast.data());
  REQUIRE(c.summary.simulation.status == lpn::SolveStatus::kOk);
  return c;
}
}  // namespace

// Nothing to shoot on (resistance, coronary and pressure outlets): the solve stops on the
// cycle's periodicity defect, and must still agree with a long plain run.
TEST_CASE("periodic: open models without RCR outlets match a long run to 1e-4 in few cycles") {
  struct Case {
    const char* file;
    int reference_cycles, max_cycles;
  };
  // 2 cycles: the first from the steady pre-run, the second periodic (the change between two
  // cycles' observables took a third).
  for (const Case& c : {Case{"vmr/reference/0080_0001_optimal_from_0d.json", 30, 2},
                        Case{"pulsatileFlow_R_coronary.json", 200, 2},
                        Case{"pulsatileFlow_CStenosis_steadyPressure.json", 60, 2},
                        Case{"pulsatileFlow_CRL.json", 60, 2}}) {
    const std::string file = c.file;
    CAPTURE(file);
    const io::LoadedModel m = io::load_model_file(case_file(c.file).string());
    const lpn::Model& model = *m.model;
    REQUIRE(lpn::capacitor_pressures(model).empty());
    const LongRunComparison r =
        against_long_run(m, boundary_observables(model), c.reference_cycles);
    CHECK(r.summary.converged);
    MESSAGE(file << ": " << r.summary.cycles << " cycles, estimate " << r.summary.predicted_error);
    CHECK(r.summary.cycles <= c.max_cycles);
    MESSAGE(file << ": worst relative error " << check_against_long_run(r.reference, r.fast));
  }
}

// Open models with hard valves (the closed-loop heart block, its loop closed from outside by a
// coupling block): hard valves are not shot on (the tangents do not follow their zeroed flows)
// and their chambers keep the change between cycles' observables as the rule; it must still land
// on the long run's periodic state (the references agree at 100 and 200 cycles).
TEST_CASE("periodic: open models with hard valves match a long run to 1e-4 on the change rule") {
  for (const char* name : {"coupledBlock_closedLoopHeart_singleVessel.json",
                           "coupledBlock_closedLoopHeart_withCoronaries.json"}) {
    const std::string file = name;
    CAPTURE(file);
    const io::LoadedModel m = io::load_model_file(case_file(name).string());
    const lpn::Model& model = *m.model;
    REQUIRE(!model.hard_valve_elements().empty());
    REQUIRE(lpn::slow_states(model).empty());
    const auto obs = boundary_observables(model);
    REQUIRE(obs.size() >= 8);
    const LongRunComparison r = against_long_run(m, obs, 100);
    CHECK(r.summary.converged);
    MESSAGE(file << ": " << r.summary.cycles << " cycles, estimate " << r.summary.predicted_error);
    CHECK(r.summary.cycles < 50);
    MESSAGE(file << ": worst relative error " << check_against_long_run(r.reference, r.fast));
  }
}
