// The sampler-facing API: Windkessel parameters in, last-cycle statistics out.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <numbers>

#include "io/csv_output.hpp"
#include "io/svzerod_model.hpp"
#include "lpn/observables.hpp"

namespace {

using namespace kessel;
namespace fs = std::filesystem;

fs::path case_file(const std::string& rel) {
  const fs::path shared = fs::path(KESSEL_SHARED_CASES) / "svzerod" / rel;
  return fs::exists(shared) ? shared : fs::path(KESSEL_TEST_DATA) / "svzerod" / rel;
}

}  // namespace

// Steady flow Q into R_vessel then an RCR: at steady state P_in = Q·(R + Rp + Rd) exactly, with
// min = max = mean; changing Rp, C, Rd through the API changes it as the formula says.
TEST_CASE("observables of a steady RCR network follow Ohm's law") {
  const io::LoadedModel m = io::load_model_file(case_file("steadyFlow_R_RCR.json").string());
  lpn::SimulationSettings s = m.settings;
  s.number_of_cardiac_cycles = 30;  // let the Windkessel settle completely
  const lpn::ForwardModel fm(*m.model, s);
  REQUIRE(fm.windkessels().size() == 1);
  const int p_in = m.model->variable_index("pressure:INFLOW:branch0_seg0");
  const int q_out = m.model->variable_index("flow:branch0_seg0:OUT");
  REQUIRE(p_in >= 0);
  REQUIRE(q_out >= 0);
  const std::vector<lpn::Observable> obs{{p_in, lpn::Statistic::kMin},
                                         {p_in, lpn::Statistic::kMax},
                                         {p_in, lpn::Statistic::kMean},
                                         {q_out, lpn::Statistic::kMean}};
  const int flow_bc = m.model->element_index("INFLOW");
  const double Qin = m.model->element(flow_bc).parameter_function(0).mean();
  const int vessel = m.model->element_index("branch0_seg0");
  const double R = m.model->default_parameters()[m.model->element(vessel).first_parameter()];
  lpn::Workspace ws(*m.model);
  for (double scale : {1.0, 2.0, 0.5}) {
    auto params = fm.defaults();
    const auto& o = fm.windkessels()[0];
    const double Rp = params[o.Rp] * scale, C = params[o.C], Rd = params[o.Rd] * scale;
    fm.set_windkessel(params, 0, Rp, C, Rd);
    double out[4];
    const auto summary = fm.evaluate(params.data(), obs, ws, out);
    REQUIRE(summary.status == lpn::SolveStatus::kOk);
    const double expected = Qin * (R + Rp + Rd);
    CHECK(out[0] == doctest::Approx(expected).epsilon(1e-9));
    CHECK(out[1] == doctest::Approx(expected).epsilon(1e-9));
    CHECK(out[2] == doctest::Approx(expected).epsilon(1e-9));
    CHECK(out[3] == doctest::Approx(Qin).epsilon(1e-9));
  }
}

namespace {

// An observable's statistic computed from the stored last cycle (the trapezoidal mean).
double recorded_statistic(const io::StateRecorder& states, const lpn::Observable& o) {
  double lo = INFINITY, hi = -INFINITY, integral = 0.0;
  for (int i = 0; i < states.size(); ++i) {
    const double v = states.y(i)[o.variable];
    lo = std::min(lo, v);
    hi = std::max(hi, v);
    if (i > 0) integral += 0.5 * (v + states.y(i - 1)[o.variable]) * (states.times[i] - states.times[i - 1]);
  }
  switch (o.statistic) {
    case lpn::Statistic::kMin: return lo;
    case lpn::Statistic::kMax: return hi;
    case lpn::Statistic::kAmplitude: return hi - lo;
    case lpn::Statistic::kMean: return integral / (states.times.back() - states.times.front());
    case lpn::Statistic::kAt: break;
  }
  return NAN;
}

}  // namespace

// The accumulated statistics equal those computed from the full stored last cycle.
TEST_CASE("observables agree with the stored last cycle of 0104_0001") {
  const io::LoadedModel m =
      io::load_model_file(case_file("vmr/reference/0104_0001_optimal_from_0d.json").string());
  const lpn::ForwardModel fm(*m.model, m.settings);
  std::vector<lpn::Observable> obs;
  const int p_in = m.model->node_pressure(0);
  obs.push_back({p_in, lpn::Statistic::kMin});
  obs.push_back({p_in, lpn::Statistic::kMax});
  for (const auto& o : fm.windkessels()) {
    const int node = m.model->element(o.element).inlet_nodes()[0];
    obs.push_back({m.model->node_flow(node), lpn::Statistic::kMean});
  }
  lpn::Workspace ws(*m.model);
  std::vector<double> out(obs.size());
  REQUIRE(fm.evaluate(fm.defaults().data(), obs, ws, out.data()).status == lpn::SolveStatus::kOk);

  lpn::Workspace ws2(*m.model);
  io::StateRecorder states(m.model->num_variables());
  REQUIRE(lpn::simulate(*m.model, m.settings, fm.defaults().data(), ws2, states).status ==
          lpn::SolveStatus::kOk);
  for (std::size_t k = 0; k < obs.size(); ++k)
    CHECK(out[k] == doctest::Approx(recorded_statistic(states, obs[k])).epsilon(1e-12));
  // Mass conservation over a periodic cycle: outlet mean flows sum to the mean inflow.
  double inflow = 0.0;
  {
    double integral = 0.0;
    const int q_in = m.model->node_flow(0);
    for (int i = 1; i < states.size(); ++i)
      integral += 0.5 * (states.y(i)[q_in] + states.y(i - 1)[q_in]) * (states.times[i] - states.times[i - 1]);
    inflow = integral / (states.times.back() - states.times.front());
  }
  double outflow = 0.0;
  for (std::size_t k = 2; k < obs.size(); ++k) outflow += out[k];
  CHECK(outflow == doctest::Approx(inflow).epsilon(2e-3));
}

// A value at a phase is the linear interpolant of the recorded states, wherever the recorded
// cycle starts: recorded f(t) = a + b·φ(t) (φ the phase) from a start phase in mid-cycle, so the
// interpolant is exact and the expected values are f at each requested phase.
TEST_CASE("observables: a value at a phase interpolates the recorded cycle from its start phase") {
  const double T = 0.8, dt = T / 40;
  const std::vector<double> taus = {0.0, 0.3 * dt, 11 * dt, 13.5 * dt, 0.5 * T, 39.9 * dt, T};
  std::vector<lpn::Observable> obs;
  for (double tau : taus) obs.push_back({0, lpn::Statistic::kAt, tau});
  obs.push_back({0, lpn::Statistic::kMax, 0.0});
  for (int first : {0, 7, 39}) {
    lpn::ObservableAccumulator acc(obs, T);
    acc.reset();
    acc.set_start_phase(first * dt);
    // Over one cycle from phase first·dt the phase wraps once: f is continuous except at the wrap,
    // so use f = cos(2πφ/T) sampled exactly, and compare to its linear interpolant by hand.
    std::vector<double> t(41), f(41);
    for (int i = 0; i <= 40; ++i) {
      t[static_cast<std::size_t>(i)] = i * dt;
      f[static_cast<std::size_t>(i)] = std::cos(2.0 * std::numbers::pi * (first + i) * dt / T);
      const double y = f[static_cast<std::size_t>(i)];
      acc.record(i * dt, &y, &y);
    }
    std::vector<double> out(obs.size());
    REQUIRE(acc.values(out.data()));
    for (std::size_t k = 0; k < taus.size(); ++k) {
      double offset = taus[k] - first * dt;
      if (offset < 0.0) offset += T;
      const auto i = std::min<std::size_t>(static_cast<std::size_t>(offset / dt), 39);
      const double w = (offset - t[i]) / dt;
      CAPTURE(first);
      CAPTURE(k);
      CHECK(out[k] == doctest::Approx(f[i] + w * (f[i + 1] - f[i])).epsilon(1e-12));
      CHECK(std::fabs(out[k] - std::cos(2.0 * std::numbers::pi * taus[k] / T)) < 0.004);  // (2π/40)²/8
    }
    CHECK(out.back() == doctest::Approx(1.0));
  }
}

TEST_CASE("observables of a chamber: its volume's max, min and amplitude (stroke volume)") {
  const io::LoadedModel m = io::load_model_file(case_file("chamber_elastance_inductor.json").string());
  const lpn::ForwardModel fm(*m.model, m.settings);
  const int vc = m.model->variable_index("Vc:ventricle");
  REQUIRE(vc >= 0);
  const std::vector<lpn::Observable> obs{{vc, lpn::Statistic::kMax},
                                         {vc, lpn::Statistic::kMin},
                                         {vc, lpn::Statistic::kAmplitude}};
  lpn::Workspace ws(*m.model);
  std::vector<double> out(obs.size());
  REQUIRE(fm.evaluate(fm.defaults().data(), obs, ws, out.data()).status == lpn::SolveStatus::kOk);
  lpn::Workspace ws2(*m.model);
  io::StateRecorder states(m.model->num_variables());
  REQUIRE(lpn::simulate(*m.model, m.settings, fm.defaults().data(), ws2, states).status ==
          lpn::SolveStatus::kOk);
  for (std::size_t k = 0; k < obs.size(); ++k)
    CHECK(out[k] == doctest::Approx(recorded_statistic(states, obs[k])).epsilon(1e-12));
  CHECK(out[2] > 0.0);
}
