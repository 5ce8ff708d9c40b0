// The generalized-α integrator and the forward run against closed-form solutions:
//  - an RCR Windkessel charged by a constant inflow (exponential approach to (Rd·Q + Pd)),
//  - an RCR driven by a sinusoidal inflow (periodic solution from the complex impedance
//    Z(ω) = Rp + Rd/(1 + iωRdC)), from a consistent initial state and from the steady pre-run,
//  - second-order convergence in Δt for ρ∞ ∈ {0, 0.5, 1},
//  - mass conservation (and equal pressures) at every junction at every stored step,
//  - resistive_junction in a Y network against hand-computed pressures and flows.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>
#include <string>
#include <vector>

#include "io/csv_output.hpp"
#include "io/svzerod_model.hpp"
#include "lpn/assembly.hpp"
#include "lpn/integrator.hpp"
#include "lpn/model.hpp"
#include "lpn/periodic.hpp"
#include "lpn/simulation.hpp"
#include "lpn/workspace.hpp"

namespace {

using namespace kessel;
using namespace kessel::lpn;
using Vec = std::vector<double>;
constexpr double kPi = std::numbers::pi;

// Keeps every stored state.
struct Recorder final : StateObserver {
  explicit Recorder(int n_vars) : n(n_vars) {}
  void record(double t, const double* y, const double* ydot) override {
    times.push_back(t);
    ys.insert(ys.end(), y, y + n);
    ydots.insert(ydots.end(), ydot, ydot + n);
  }
  double y(std::size_t k, int var) const { return ys[k * static_cast<std::size_t>(n) + var]; }
  std::size_t size() const { return times.size(); }
  int n;
  Vec times, ys, ydots;
};

// FLOW → BloodVessel (R only) → RCR. Variables: flow/pressure of IN:V and V:OUT, pressure_c:OUT.
struct RcrCircuit {
  double R = 50.0, Rp = 200.0, C = 4e-4, Rd = 1000.0, Pd = 10.0;
  double tau() const { return Rd * C; }
  NetworkDescription network(TimeFunction inflow) const {
    NetworkDescription d;
    d.node_names = {"IN:V", "V:OUT"};
    d.blocks.push_back({"BloodVessel", "V", {0}, {1},
                        {TimeFunction(R), TimeFunction(0.0), TimeFunction(0.0), TimeFunction(0.0)}});
    d.blocks.push_back({"FLOW", "IN", {}, {0}, {std::move(inflow)}});
    d.blocks.push_back({"RCR", "OUT", {1}, {},
                        {TimeFunction(Rp), TimeFunction(C), TimeFunction(Rd), TimeFunction(Pd)}});
    return d;
  }
};

// State of the RCR circuit given Q, Q̇, P_c, Ṗ_c (all other variables follow algebraically).
struct CircuitState {
  Vec y, ydot;
};
CircuitState circuit_state(const Model& m, const RcrCircuit& c, double Q, double dQ, double Pc,
                           double dPc) {
  CircuitState s{Vec(static_cast<std::size_t>(m.num_variables())),
                 Vec(static_cast<std::size_t>(m.num_variables()))};
  auto set = [&](const char* name, double v, double dv) {
    const int k = m.variable_index(name);
    REQUIRE(k >= 0);
    s.y[k] = v;
    s.ydot[k] = dv;
  };
  const double Pout = c.Rp * Q + Pc, dPout = c.Rp * dQ + dPc;
  set("flow:IN:V", Q, dQ);
  set("flow:V:OUT", Q, dQ);
  set("pressure:V:OUT", Pout, dPout);
  set("pressure:IN:V", Pout + c.R * Q, dPout + c.R * dQ);
  set("pressure_c:OUT", Pc, dPc);
  return s;
}

// Periodic solution for Q(t) = Q0 + Q1·sin(ωt).
struct SineSolution {
  RcrCircuit c;
  double Q0 = 3.0, Q1 = 2.0, T = 1.0;
  double omega() const { return 2 * kPi / T; }
  std::complex<double> capacitor_gain() const {  // P_c per unit oscillating flow
    return c.Rd / std::complex<double>(1.0, omega() * c.tau());
  }
  double Q(double t) const { return Q0 + Q1 * std::sin(omega() * t); }
  double dQ(double t) const { return Q1 * omega() * std::cos(omega() * t); }
  double Pc(double t) const {
    const auto e = std::exp(std::complex<double>(0.0, omega() * t));
    return c.Rd * Q0 + c.Pd + std::imag(capacitor_gain() * Q1 * e);
  }
  double dPc(double t) const {
    const auto e = std::exp(std::complex<double>(0.0, omega() * t));
    return std::imag(std::complex<double>(0.0, omega()) * capacitor_gain() * Q1 * e);
  }
  // Inlet pressure P_in = (R + Z(ω))·Q in phasor form.
  double P_in(double t) const { return (c.R + c.Rp) * Q(t) + Pc(t); }
  TimeFunction inflow(int samples) const {
    Vec t, v;
    for (int k = 0; k < samples; ++k) {
      t.push_back(T * k / (samples - 1));
      v.push_back(Q(t.back()));
    }
    return TimeFunction(t, v);
  }
};

SimulationSettings settings_for(int n_pc, int cycles, double T, double rho) {
  SimulationSettings s;
  s.number_of_cardiac_cycles = cycles;
  s.number_of_time_pts_per_cardiac_cycle = n_pc;
  s.cardiac_period = T;
  s.rho_infty = rho;
  s.absolute_tolerance = 1e-10;
  s.output_all_cycles = true;
  s.steady_initial = false;
  return s;
}

// Max over stored steps of |P_c − exact| / scale, for a run from the exact initial state.
template <class Exact>
double run_error(const Model& m, SimulationSettings s, const CircuitState& init, Exact exact,
                 double scale) {
  s.initial_y = init.y;
  s.initial_ydot = init.ydot;
  Workspace ws(m);
  Recorder rec(m.num_variables());
  const auto summary = simulate(m, s, m.default_parameters().data(), ws, rec);
  REQUIRE_MESSAGE(summary.status == SolveStatus::kOk, summary.message());
  const int pc = m.variable_index("pressure_c:OUT");
  REQUIRE(rec.size() == static_cast<std::size_t>((s.number_of_time_pts_per_cardiac_cycle - 1) *
                                                     s.number_of_cardiac_cycles + 1));
  double err = 0.0;
  for (std::size_t k = 0; k < rec.size(); ++k)
    err = std::max(err, std::fabs(rec.y(k, pc) - exact(rec.times[k])) / scale);
  return err;
}

}  // namespace

TEST_CASE("integrator: RCR charged by a constant inflow approaches Rd·Q + Pd exponentially") {
  const RcrCircuit c;
  const double Q0 = 5.0, T = 1.0, Pinf = c.Rd * Q0 + c.Pd, Pc0 = 0.0;
  const Model m(c.network(TimeFunction(Q0)));
  auto exact = [&](double t) { return Pinf + (Pc0 - Pinf) * std::exp(-t / c.tau()); };
  const CircuitState init = circuit_state(m, c, Q0, 0.0, Pc0, (Pinf - Pc0) / c.tau());
  const double err = run_error(m, settings_for(201, 1, T, 0.5), init, exact, Pinf);
  CHECK(err < 2e-4);

  // Every algebraic relation holds at every stored step: Q = Q0, P_out = Rp·Q + P_c,
  // P_in = P_out + R·Q.
  SimulationSettings s = settings_for(101, 1, T, 0.5);
  s.initial_y = init.y;
  s.initial_ydot = init.ydot;
  Workspace ws(m);
  Recorder rec(m.num_variables());
  REQUIRE(simulate(m, s, m.default_parameters().data(), ws, rec).status == SolveStatus::kOk);
  const int q_in = m.variable_index("flow:IN:V"), q_out = m.variable_index("flow:V:OUT"),
            p_in = m.variable_index("pressure:IN:V"), p_out = m.variable_index("pressure:V:OUT"),
            pc = m.variable_index("pressure_c:OUT");
  for (std::size_t k = 0; k < rec.size(); ++k) {
    CHECK(rec.y(k, q_in) == doctest::Approx(Q0).epsilon(1e-12));
    CHECK(rec.y(k, q_out) == doctest::Approx(Q0).epsilon(1e-12));
    CHECK(rec.y(k, p_out) == doctest::Approx(c.Rp * Q0 + rec.y(k, pc)).epsilon(1e-12));
    CHECK(rec.y(k, p_in) == doctest::Approx(rec.y(k, p_out) + c.R * Q0).epsilon(1e-12));
  }
  CHECK(rec.y(rec.size() - 1, pc) == doctest::Approx(exact(T)).epsilon(1e-3));
}

TEST_CASE("integrator: generalized-alpha is second order (halving dt divides the error by 4)") {
  const RcrCircuit c;
  SUBCASE("constant inflow, exponential charge") {
    const double Q0 = 5.0, Pinf = c.Rd * Q0 + c.Pd;
    const Model m(c.network(TimeFunction(Q0)));
    auto exact = [&](double t) { return Pinf * (1.0 - std::exp(-t / c.tau())); };
    const CircuitState init = circuit_state(m, c, Q0, 0.0, 0.0, Pinf / c.tau());
    for (double rho : {0.0, 0.5, 1.0}) {
      Vec err;
      // (With ρ∞ = 0 the ratio approaches 4 from below: 3.7 at 100 → 200 steps.)
      for (int steps : {100, 200, 400, 800})
        err.push_back(run_error(m, settings_for(steps + 1, 1, 1.0, rho), init, exact, Pinf));
      for (std::size_t k = 0; k + 1 < err.size(); ++k) {
        INFO("rho_infty = " << rho << ", refinement " << k << ": " << err[k] << " -> " << err[k + 1]);
        CHECK(err[k] / err[k + 1] > 3.6);
        CHECK(err[k] / err[k + 1] < 4.4);
      }
    }
  }
  SUBCASE("sinusoidal inflow on its periodic orbit") {
    const SineSolution sol{c};
    // Input sampled finely: its interpolation error (~(2π/20000)²/8) is far below the
    // integrator's at the step sizes used.
    const Model m(c.network(sol.inflow(20001)));
    const CircuitState init = circuit_state(m, c, sol.Q(0), sol.dQ(0), sol.Pc(0), sol.dPc(0));
    const double scale = std::abs(sol.capacitor_gain()) * sol.Q1;
    for (double rho : {0.0, 0.5, 1.0}) {
      Vec err;
      for (int steps : {50, 100, 200, 400})
        err.push_back(run_error(m, settings_for(steps + 1, 1, sol.T, rho), init,
                                [&](double t) { return sol.Pc(t); }, scale));
      for (std::size_t k = 0; k + 1 < err.size(); ++k) {
        INFO("rho_infty = " << rho << ", refinement " << k << ": " << err[k] << " -> " << err[k + 1]);
        CHECK(err[k] / err[k + 1] > 3.6);
        CHECK(err[k] / err[k + 1] < 4.4);
      }
      CHECK(err.back() < 1e-3);
    }
  }
}

TEST_CASE("simulate: after the steady pre-run an RCR under sinusoidal inflow settles on Z(omega)") {
  // The default path: steady_initial (mean inflow, C = 0), then several cycles; the transient
  // decays like exp(−t/RdC), so the last cycle is the periodic solution up to the time error.
  const RcrCircuit c;
  const SineSolution sol{c};
  const Model m(c.network(sol.inflow(20001)));
  SimulationSettings s;
  s.number_of_cardiac_cycles = 6;  // 15 time constants
  s.number_of_time_pts_per_cardiac_cycle = 1001;
  s.cardiac_period = sol.T;
  s.absolute_tolerance = 1e-10;
  Workspace ws(m);
  Recorder rec(m.num_variables());
  const auto summary = simulate(m, s, m.default_parameters().data(), ws, rec);
  REQUIRE(summary.status == SolveStatus::kOk);
  REQUIRE(rec.size() == 1001u);  // the last cycle only, times 0 … T
  CHECK(rec.times.front() == 0.0);
  CHECK(rec.times.back() == doctest::Approx(sol.T));
  const int p_in = m.variable_index("pressure:IN:V"), q_in = m.variable_index("flow:IN:V");
  const double scale = std::abs(c.R + c.Rp + sol.capacitor_gain()) * sol.Q1;
  double worst_p = 0.0, worst_q = 0.0;
  for (std::size_t k = 0; k < rec.size(); ++k) {
    const double t = rec.times[k];  // the last cycle starts at a multiple of T
    worst_p = std::max(worst_p, std::fabs(rec.y(k, p_in) - sol.P_in(t)) / scale);
    worst_q = std::max(worst_q, std::fabs(rec.y(k, q_in) - sol.Q(t)) / sol.Q1);
  }
  CHECK(worst_p < 1e-4);
  CHECK(worst_q < 1e-4);
  // The mean pressure over a period is (R + Rp + Rd)·Q0 + Pd (the impedance at ω = 0).
  double mean = 0.0;
  for (std::size_t k = 0; k + 1 < rec.size(); ++k) mean += rec.y(k, p_in);
  mean /= static_cast<double>(rec.size() - 1);
  CHECK(mean == doctest::Approx((c.R + c.Rp + c.Rd) * sol.Q0 + c.Pd).epsilon(1e-5));
}

namespace {

// Σ inlet flows − Σ outlet flows and max pressure spread of every junction, over all states.
struct JunctionCheck {
  double worst_mass = 0.0, worst_pressure = 0.0;
  int junctions = 0;
};

JunctionCheck check_junctions(const Model& m, const Recorder& rec) {
  JunctionCheck out;
  for (int e = 0; e < m.num_elements(); ++e) {
    if (m.category(e) != Category::kJunction) continue;
    ++out.junctions;
    const Element& el = m.element(e);
    const bool normal = el.type() == std::string("NORMAL_JUNCTION");
    for (std::size_t k = 0; k < rec.size(); ++k) {
      double sum = 0.0, scale = 1.0;
      for (int node : el.inlet_nodes()) {
        sum += rec.y(k, m.node_flow(node));
        scale = std::max(scale, std::fabs(rec.y(k, m.node_flow(node))));
      }
      for (int node : el.outlet_nodes()) sum -= rec.y(k, m.node_flow(node));
      out.worst_mass = std::max(out.worst_mass, std::fabs(sum) / scale);
      if (!normal) continue;
      const double p0 = rec.y(k, m.node_pressure(el.inlet_nodes()[0]));
      for (int node : el.outlet_nodes())
        out.worst_pressure = std::max(out.worst_pressure,
                                      std::fabs(rec.y(k, m.node_pressure(node)) - p0) /
                                          std::max(1.0, std::fabs(p0)));
    }
  }
  return out;
}

}  // namespace

TEST_CASE("simulate: flow is conserved at every junction at every stored step") {
  SUBCASE("0104_0001: 13 BloodVesselJunctions, stenosed vessels") {
    io::LoadedModel lm = io::load_model_file(std::string(KESSEL_TEST_DATA) +
                                             "/svzerod/vmr/reference/0104_0001_optimal_from_0d.json");
    lm.settings.number_of_cardiac_cycles = 1;
    lm.settings.output_all_cycles = true;
    const Model& m = *lm.model;
    Workspace ws(m);
    Recorder rec(m.num_variables());
    REQUIRE(simulate(m, lm.settings, m.default_parameters().data(), ws, rec).status ==
            SolveStatus::kOk);
    REQUIRE(rec.size() == 968u);
    const JunctionCheck j = check_junctions(m, rec);
    CHECK(j.junctions == 13);
    CHECK(j.worst_mass < 1e-12);
  }
  SUBCASE("bifurcation with a NORMAL_JUNCTION: conserved flow and equal pressures") {
    io::LoadedModel lm = io::load_model_file(
        std::string(KESSEL_TEST_DATA) + "/svzerod/pulsatileFlow_bifurcationR_RCR_cycle_error.json");
    lm.settings.use_cycle_to_cycle_error = false;
    lm.settings.number_of_cardiac_cycles = 3;
    lm.settings.number_of_time_pts_per_cardiac_cycle = 101;
    const Model& m = *lm.model;
    Workspace ws(m);
    Recorder rec(m.num_variables());
    REQUIRE(simulate(m, lm.settings, m.default_parameters().data(), ws, rec).status ==
            SolveStatus::kOk);
    REQUIRE(rec.size() == 301u);
    const JunctionCheck j = check_junctions(m, rec);
    CHECK(j.junctions == 1);
    CHECK(j.worst_mass < 1e-12);
    CHECK(j.worst_pressure < 1e-12);
  }
}

TEST_CASE("resistive_junction: a Y network under steady flow matches the hand-computed solution") {
  // FLOW Q0 → V0 (R = 10) → J → V1 (R = 20) → RESISTANCE (R = 300, Pd = 50)
  //                           → V2 (R = 30) → RESISTANCE (R = 600, Pd = 20)
  // J: resistive_junction with port resistances R_J = [5, 7, 11] (inlet, outlet 1, outlet 2)
  // or one scalar R for every port.
  const double Q0 = 6.0, Rv0 = 10, Rv1 = 20, Rv2 = 30, Ra = 300, Pda = 50, Rb = 600, Pdb = 20;
  auto vessel = [](int id, const char* name, double R, nlohmann::json bcs) {
    return nlohmann::json{{"vessel_id", id}, {"vessel_name", name}, {"boundary_conditions", bcs},
                          {"zero_d_element_values", {{"R_poiseuille", R}}}};
  };
  auto make = [&](nlohmann::json R) {
    return nlohmann::json{
        // A tight tolerance: generalized-α reaches the algebraic steady state geometrically
        // (the end-of-step error shrinks by (1 − α_f)/α_f per step) and stops iterating once
        // the residual is below it.
        {"simulation_parameters",
         {{"number_of_cardiac_cycles", 3}, {"number_of_time_pts_per_cardiac_cycle", 11},
          {"absolute_tolerance", 1e-11}}},
        {"boundary_conditions",
         {{{"bc_name", "INFLOW"}, {"bc_type", "FLOW"}, {"bc_values", {{"Q", {Q0, Q0}}, {"t", {0.0, 1.0}}}}},
          {{"bc_name", "OUT1"}, {"bc_type", "RESISTANCE"}, {"bc_values", {{"R", Ra}, {"Pd", Pda}}}},
          {{"bc_name", "OUT2"}, {"bc_type", "RESISTANCE"}, {"bc_values", {{"R", Rb}, {"Pd", Pdb}}}}}},
        {"vessels",
         {vessel(0, "V0", Rv0, {{"inlet", "INFLOW"}}), vessel(1, "V1", Rv1, {{"outlet", "OUT1"}}),
          vessel(2, "V2", Rv2, {{"outlet", "OUT2"}})}},
        {"junctions",
         {{{"junction_name", "J"}, {"junction_type", "resistive_junction"},
           {"inlet_vessels", {0}}, {"outlet_vessels", {1, 2}}, {"junction_values", {{"R", R}}}}}}};
  };
  for (const bool per_port : {true, false}) {
    CAPTURE(per_port);
    const double RJ0 = per_port ? 5 : 8, RJ1 = per_port ? 7 : 8, RJ2 = per_port ? 11 : 8;
    const io::LoadedModel lm = io::load_model(
        make(per_port ? nlohmann::json{RJ0, RJ1, RJ2} : nlohmann::json(8.0)), "y_network.json");
    const Model& m = *lm.model;
    // By hand: P_c drives two branches of total resistance G_k⁻¹ to Pd_k, and Q1 + Q2 = Q0.
    const double G1 = 1.0 / (RJ1 + Rv1 + Ra), G2 = 1.0 / (RJ2 + Rv2 + Rb);
    const double Pc = (Q0 + G1 * Pda + G2 * Pdb) / (G1 + G2);
    const double Q1 = G1 * (Pc - Pda), Q2 = G2 * (Pc - Pdb);
    const std::vector<std::pair<std::string, double>> expected{
        {"flow:INFLOW:V0", Q0},
        {"pressure:INFLOW:V0", Pc + RJ0 * Q0 + Rv0 * Q0},
        {"flow:V0:J", Q0},
        {"pressure:V0:J", Pc + RJ0 * Q0},
        {"flow:J:V1", Q1},
        {"pressure:J:V1", Pc - RJ1 * Q1},
        {"flow:J:V2", Q2},
        {"pressure:J:V2", Pc - RJ2 * Q2},
        {"flow:V1:OUT1", Q1},
        {"pressure:V1:OUT1", Ra * Q1 + Pda},
        {"flow:V2:OUT2", Q2},
        {"pressure:V2:OUT2", Rb * Q2 + Pdb},
        {"pressure_c:J", Pc}};
    REQUIRE(m.num_variables() == static_cast<int>(expected.size()));
    Workspace ws(m);
    Recorder rec(m.num_variables());
    const auto summary = simulate(m, lm.settings, m.default_parameters().data(), ws, rec);
    REQUIRE_MESSAGE(summary.status == SolveStatus::kOk, summary.message());
    REQUIRE(rec.size() == 11u);
    for (std::size_t k = 0; k < rec.size(); ++k)
      for (const auto& [name, value] : expected) {
        const int v = m.variable_index(name);
        REQUIRE_MESSAGE(v >= 0, name);
        INFO(name << " at t = " << rec.times[k]);
        CHECK(rec.y(k, v) == doctest::Approx(value).epsilon(1e-10));
      }
  }
}

TEST_CASE("integrator: alpha_m, alpha_f, gamma from rho_infty (Jansen et al. 2000)") {
  const RcrCircuit c;
  const Model m(c.network(TimeFunction(1.0)));
  for (double rho : {0.0, 0.25, 0.5, 1.0}) {
    CAPTURE(rho);
    const GeneralizedAlpha ga(m, IntegratorSettings{rho, 0.01, 1e-8, 30});
    CHECK(ga.alpha_m() == doctest::Approx((3 - rho) / (2 * (1 + rho))));
    CHECK(ga.alpha_f() == doctest::Approx(1 / (1 + rho)));
    // Second order needs γ = ½ + α_m − α_f; unconditional stability α_m ≥ α_f ≥ ½.
    CHECK(ga.gamma() == doctest::Approx(0.5 + ga.alpha_m() - ga.alpha_f()));
    CHECK(ga.alpha_m() >= ga.alpha_f());
    CHECK(ga.alpha_f() >= 0.5);
  }
  const GeneralizedAlpha half(m, IntegratorSettings{});
  CHECK(half.alpha_m() == doctest::Approx(5.0 / 6.0));
  CHECK(half.alpha_f() == doctest::Approx(2.0 / 3.0));
  CHECK(half.gamma() == doctest::Approx(2.0 / 3.0));
}

TEST_CASE("integrator: a linear network's Newton matrix is factored once per phase") {
  // K = α_m·E + α_f·γ·Δt·F is constant for a fixed Δt when nothing depends on the solution.
  const RcrCircuit c;
  const SineSolution sol{c};
  const Model m(c.network(sol.inflow(101)));
  for (const bool steady : {false, true}) {
    CAPTURE(steady);
    SimulationSettings s = settings_for(101, 3, sol.T, 0.5);
    s.steady_initial = steady;
    Workspace ws(m);
    Recorder rec(m.num_variables());
    REQUIRE(simulate(m, s, m.default_parameters().data(), ws, rec).status == SolveStatus::kOk);
    CHECK(ws.counters.steps == 300 + (steady ? 31 : 0));
    CHECK(ws.counters.newton_iterations >= 300);
    CHECK(ws.counters.factorizations == (steady ? 2 : 1));  // the pre-run has its own Δt and C = 0
  }
}

namespace {
// 0104_0001 (18 stenosed vessels) at its file settings, for the Newton tests below.
struct Stenosed {
  io::LoadedModel m = io::load_model_file(std::string(KESSEL_TEST_DATA) +
                                          "/svzerod/vmr/reference/0104_0001_optimal_from_0d.json");
  const Model& model = *m.model;
  const SimulationSettings& s = m.settings;
  std::vector<double> params = model.default_parameters();
  double dt = s.cardiac_period / (s.number_of_time_pts_per_cardiac_cycle - 1);
  int two_cycles = 2 * (s.number_of_time_pts_per_cardiac_cycle - 1);
  EvalContext ctx{0.0, false, s.cardiac_period, nullptr};
  // The integrator at the file's settings; chord false: exact Newton.
  GeneralizedAlpha integrator(bool chord) const {
    return GeneralizedAlpha(
        model, {s.rho_infty, dt, s.absolute_tolerance, s.maximum_nonlinear_iterations, chord});
  }
};
}  // namespace

// Chord corrections (integrator.hpp) against exact Newton on 0104_0001 (stenosed vessels): two
// cycles from the steady pre-run, step by step. Both accept only max|r| < tol, so the states
// may differ by what the tolerance leaves (measured: 3e-13 relative); the chord run must need
// under a third of the factorizations for at most 10 % more corrections (measured: 475 against
// 1 935, 2.12 corrections per step against 2.00).
TEST_CASE_FIXTURE(
    Stenosed,
    "integrator: chord corrections keep exact Newton's steps with a third of the factorizations") {
  const int steps = two_cycles;
  Workspace exact_ws(model), chord_ws(model);
  const GeneralizedAlpha exact = integrator(false), chord = integrator(true);
  for (auto [ga, ws] : {std::pair{&exact, &exact_ws}, std::pair{&chord, &chord_ws}}) {
    REQUIRE(initialize_state(model, s, params.data(), *ws).status == SolveStatus::kOk);
    ws->counters = {};
    ga->begin(params.data(), ctx, *ws);
  }
  const auto n = static_cast<std::size_t>(model.num_variables());
  std::vector<double> scale(n, 0.0), diff(n, 0.0);  // per variable: max |y|, max |Δy| over the run
  for (int i = 0; i < steps; ++i) {
    REQUIRE(exact.step(params.data(), dt * i, ctx, exact_ws) == SolveStatus::kOk);
    REQUIRE(chord.step(params.data(), dt * i, ctx, chord_ws) == SolveStatus::kOk);
    for (std::size_t v = 0; v < n; ++v) {
      scale[v] = std::max(scale[v], std::fabs(exact_ws.y[v]));
      diff[v] = std::max(diff[v], std::fabs(chord_ws.y[v] - exact_ws.y[v]));
    }
  }
  double worst = 0.0;
  for (std::size_t v = 0; v < n; ++v)  // a variable that stays 0 must stay 0 (no NaN to hide it)
    worst = std::max(worst, diff[v] / std::max(scale[v], 1e-300));
  MESSAGE("max relative state difference " << worst << "; factorizations "
          << chord_ws.counters.factorizations << " vs " << exact_ws.counters.factorizations
          << "; corrections " << chord_ws.counters.newton_iterations << " vs "
          << exact_ws.counters.newton_iterations);
  CHECK(worst < 1e-10);
  CHECK(exact_ws.counters.factorizations >= steps);
  CHECK(chord_ws.counters.factorizations * 3 < exact_ws.counters.factorizations);
  CHECK(chord_ws.counters.newton_iterations < 1.1 * exact_ws.counters.newton_iterations);
}

// The residual after a correction is formed from K_f·d = r (assemble_stenosis_residual), not
// from the rows: every accepted step of 0104_0001 (18 stenosed vessels), two cycles from the
// steady pre-run, must still satisfy the file's tolerance on the whole residual
// −(E·ẏ + F·y + c) assembled afresh at its α-level iterate in a second workspace.
TEST_CASE_FIXTURE(Stenosed,
                  "integrator: the stenosis residual from the correction leaves every step within "
                  "the tolerance on all rows") {
  const int steps = two_cycles;
  const double tol = s.absolute_tolerance;
  Workspace ws(model), check(model);
  const GeneralizedAlpha ga = integrator(true);
  REQUIRE(initialize_state(model, s, params.data(), ws).status == SolveStatus::kOk);
  ga.begin(params.data(), ctx, ws);
  ga.begin(params.data(), ctx, check);
  REQUIRE(check.stenosis.size() == 18);
  const auto n = static_cast<std::size_t>(model.num_variables());
  std::vector<double> z(2 * n);
  double worst = 0.0, worst_row = 0.0;  // max |r| over all rows, and over the rows without c
  for (int i = 0; i < steps; ++i) {
    const std::vector<double> y0 = ws.y, yd0 = ws.ydot;
    REQUIRE(ga.step(params.data(), dt * i, ctx, ws) == SolveStatus::kOk);
    for (std::size_t v = 0; v < n; ++v) {
      z[v] = yd0[v] + ga.alpha_m() * (ws.ydot[v] - yd0[v]);
      z[n + v] = y0[v] + ga.alpha_f() * (ws.y[v] - y0[v]);
    }
    EvalContext at = ctx;
    at.t = dt * i + ga.alpha_f() * dt;
    assemble_time(model, params.data(), at, check);
    assemble_solution(model, params.data(), z.data() + n, z.data(), at, check);
    worst = std::max(worst, assemble_residual(model, z.data(), check));
    for (std::size_t v = 0; v < n; ++v)
      if (check.c_solution[v] == 0.0) worst_row = std::max(worst_row, std::fabs(check.r[v]));
  }
  MESSAGE("max |r| over all rows " << worst << ", over the linear rows " << worst_row
                                   << " (tolerance " << tol << ")");
  CHECK(worst < 1.01 * tol);     // round-off of the assembled rows: ~1e-11 here
  CHECK(worst_row < 0.1 * tol);  // the solve's round-off on rows of pressures ~1e5 (cgs): ~2e-10
}

// One correction from an iterate off the solution (the last step's end state as the α-level
// iterate, residual ~1e2): the residual assemble_stenosis_residual forms from the correction and
// the factored K against the one assembled afresh at the moved iterate in a second workspace, on
// every row.
TEST_CASE_FIXTURE(
    Stenosed,
    "assembly: the stenosis residual after a correction is the residual assembled afresh") {
  Workspace ws(model), fresh(model);
  const GeneralizedAlpha ga = integrator(true);
  REQUIRE(initialize_state(model, s, params.data(), ws).status == SolveStatus::kOk);
  ga.begin(params.data(), ctx, ws);
  ga.begin(params.data(), ctx, fresh);
  for (int i = 0; i < 100; ++i)
    REQUIRE(ga.step(params.data(), dt * i, ctx, ws) == SolveStatus::kOk);
  REQUIRE(ws.factor_current);
  const auto n = static_cast<std::size_t>(model.num_variables());
  std::vector<double> z(2 * n);
  std::copy(ws.ydot.begin(), ws.ydot.end(), z.begin());
  std::copy(ws.y.begin(), ws.y.end(), z.begin() + static_cast<std::ptrdiff_t>(n));
  EvalContext at = ctx;
  at.t = 100 * dt + ga.alpha_f() * dt;
  for (Workspace* w : {&ws, &fresh}) assemble_time(model, params.data(), at, *w);
  assemble_solution(model, params.data(), z.data() + n, z.data(), at, ws);
  const double before = assemble_residual(model, z.data(), ws);
  REQUIRE(before > 1.0);
  std::vector<double> d = ws.r;
  REQUIRE(ws.lu.solve(d.data()));
  for (std::size_t v = 0; v < n; ++v) {  // appendix B.1: ẏ += d, y += γΔt·d at the α levels
    z[v] += ga.alpha_m() * d[v];
    z[n + v] += ga.alpha_f() * ga.gamma() * dt * d[v];
  }
  const double after = assemble_stenosis_residual(z.data(), static_cast<int>(n), d.data(), ws);
  assemble_solution(model, params.data(), z.data() + n, z.data(), at, fresh);
  const double assembled = assemble_residual(model, z.data(), fresh);
  double worst = 0.0;
  for (std::size_t v = 0; v < n; ++v) worst = std::max(worst, std::fabs(ws.r[v] - fresh.r[v]));
  MESSAGE("max |r| before " << before << ", after " << after << " (assembled " << assembled
                            << "), largest difference " << worst);
  CHECK(after > 1e-8);  // still a chord step off the solution: the comparison is not of zeros
  CHECK(worst < 1e-11 * before);
  CHECK(std::fabs(after - assembled) < 1e-11 * before);
}

// The discrete tangent of the generalized-α step (GeneralizedAlpha::tangent) against central
// differences of whole runs, on 0104_0001 (stenosed vessels: a nonlinear network), 150 steps
// from the steady pre-run with each RCR capacitor pressure perturbed.
TEST_CASE("integrator: the step tangent matches central differences of the run") {
  const io::LoadedModel m = io::load_model_file(
      std::string(KESSEL_TEST_DATA) + "/svzerod/vmr/reference/0104_0001_optimal_from_0d.json");
  const Model& model = *m.model;
  SimulationSettings s = m.settings;
  s.absolute_tolerance = 1e-10;  // Newton's own error well below the difference quotients'
  const std::vector<double> params = model.default_parameters();
  const std::vector<int> slow = capacitor_pressures(model);
  const int k = static_cast<int>(slow.size()), n = model.num_variables();
  REQUIRE(k == 5);
  const int steps = s.number_of_time_pts_per_cardiac_cycle - 1;
  const double dt = s.cardiac_period / steps;
  Workspace ws(model);
  auto run = [&](int column, double h, bool tangent) {
    REQUIRE(initialize_state(model, s, params.data(), ws).status == SolveStatus::kOk);
    if (column >= 0) ws.y[slow[column]] += h;
    const GeneralizedAlpha ga(model, {s.rho_infty, dt, s.absolute_tolerance, s.maximum_nonlinear_iterations});
    const EvalContext ctx{0.0, false, s.cardiac_period, nullptr};
    ga.begin(params.data(), ctx, ws);
    if (tangent) {
      ws.S_y.assign(static_cast<std::size_t>(n * k), 0.0);
      ws.S_ydot.assign(ws.S_y.size(), 0.0);
      for (int c = 0; c < k; ++c) ws.S_y[static_cast<std::size_t>(slow[c] * k + c)] = 1.0;
    }
    for (int i = 0; i < 150; ++i) {
      REQUIRE(ga.step(params.data(), dt * i, ctx, ws) == SolveStatus::kOk);
      if (tangent) REQUIRE(ga.tangent(ws, k, ws.S_y.data(), ws.S_ydot.data()));
    }
    return std::pair{ws.y, ws.ydot};
  };
  const auto base = run(-1, 0.0, true);
  const std::vector<double> S_y = ws.S_y, S_ydot = ws.S_ydot;
  for (int c = 0; c < k; ++c) {
    CAPTURE(c);
    const double h = 1e-4 * std::fabs(base.first[slow[c]]);
    const auto plus = run(c, h, false), minus = run(c, -h, false);
    double err_y = 0.0, scale_y = 0.0, err_yd = 0.0, scale_yd = 0.0;
    for (int i = 0; i < n; ++i) {
      const double fd_y = (plus.first[i] - minus.first[i]) / (2 * h);
      const double fd_yd = (plus.second[i] - minus.second[i]) / (2 * h);
      err_y = std::max(err_y, std::fabs(fd_y - S_y[static_cast<std::size_t>(i * k + c)]));
      err_yd = std::max(err_yd, std::fabs(fd_yd - S_ydot[static_cast<std::size_t>(i * k + c)]));
      scale_y = std::max(scale_y, std::fabs(fd_y));
      scale_yd = std::max(scale_yd, std::fabs(fd_yd));
    }
    CHECK(err_y <= 1e-6 * scale_y);
    CHECK(err_yd <= 1e-5 * scale_yd);
  }
}

// A closed loop has no vessel caps: the cycle-to-cycle rule watches its chambers instead of
// passing at once.
TEST_CASE("simulate: the cycle-to-cycle rule runs a closed loop until its chambers settle") {
  io::LoadedModel lm =
      io::load_model_file(std::string(KESSEL_TEST_DATA) + "/svzerod/closed_loop_two_hill.json");
  lm.settings.use_cycle_to_cycle_error = true;
  lm.settings.sim_cycle_to_cycle_percent_error = 0.1;
  const lpn::Model& model = *lm.model;
  const double* params = model.default_parameters().data();
  lpn::Workspace ws(model);
  io::StateRecorder states(model.num_variables());
  const auto summary = lpn::simulate(model, lm.settings, params, ws, states);
  REQUIRE(summary.status == lpn::SolveStatus::kOk);
  CHECK(summary.extra_cycles > 0);
  // The last cycle's mean chamber volumes against the periodic state's (1e-11 tolerance).
  std::vector<lpn::Observable> obs;
  for (const char* v : {"Vc:LA", "Vc:LV", "Vc:RA", "Vc:RV"})
    obs.push_back({model.variable_index(v), lpn::Statistic::kMean, 0.0});
  lpn::PeriodicOptions tight;
  tight.tolerance = 1e-11;
  std::vector<double> settled(obs.size());
  REQUIRE(lpn::simulate_periodic(model, lm.settings, params, tight, obs, ws, settled.data())
              .simulation.status == lpn::SolveStatus::kOk);
  for (std::size_t k = 0; k < obs.size(); ++k) {
    double integral = 0.0;
    for (int i = 1; i < states.size(); ++i)
      integral += 0.5 * (states.y(i)[obs[k].variable] + states.y(i - 1)[obs[k].variable]) *
                  (states.times[i] - states.times[i - 1]);
    const double mean = integral / (states.times.back() - states.times.front());
    CHECK(std::fabs(mean - settled[k]) <= 5e-3 * settled[k]);
  }
}

// The decomposed heart at LV Emax·e^0.5: its step at t ≈ 0.752 s does not converge (Newton cycles
// at a steep valve). The step is taken as two steps of Δt/2: written out here with integrators
// that never halve (a full step, and on its failure two half steps on the state before it), the
// run must give the same states bit for bit, and count one step per full step.
TEST_CASE("integrator: a step that does not converge is taken as exactly two half steps") {
  io::LoadedModel lm =
      io::load_model_file(std::string(KESSEL_TEST_DATA) + "/svzerod/closedLoopHeart_singleVessel_decomposed.json");
  const Model& model = *lm.model;
  const auto& s = lm.settings;
  const auto& names = model.parameter_names();
  std::vector<double> params = model.default_parameters();
  params[static_cast<std::size_t>(std::find(names.begin(), names.end(), "LV.Emax") - names.begin())] *= std::exp(0.5);
  const int steps = s.number_of_time_pts_per_cardiac_cycle - 1;
  const double dt = s.cardiac_period / steps;
  const EvalContext ctx{0.0, false, s.cardiac_period, nullptr};
  const IntegratorSettings base{s.rho_infty, dt, s.absolute_tolerance, s.maximum_nonlinear_iterations};
  IntegratorSettings no_halving = base, half = base;
  no_halving.halvings = half.halvings = 0;
  half.dt = dt / 2;
  const GeneralizedAlpha production(model, base), full(model, no_halving), halves(model, half);
  Workspace a(model), b(model);
  for (Workspace* ws : {&a, &b}) {
    REQUIRE(initialize_state(model, s, params.data(), *ws).status == SolveStatus::kOk);
    production.begin(params.data(), ctx, *ws);
  }
  int halved = 0;
  for (int i = 0; i < steps; ++i) {
    CAPTURE(i);
    REQUIRE(production.step(params.data(), dt * i, ctx, a) == SolveStatus::kOk);
    if (full.step(params.data(), dt * i, ctx, b) != SolveStatus::kOk) {
      ++halved;
      b.factor_current = false;
      REQUIRE(halves.step(params.data(), dt * i, ctx, b) == SolveStatus::kOk);
      REQUIRE(halves.step(params.data(), dt * i + dt / 2, ctx, b) == SolveStatus::kOk);
      b.factor_current = b.factor_fresh = false;
    }
    REQUIRE(a.y == b.y);
    REQUIRE(a.ydot == b.ydot);
  }
  CHECK(halved > 0);
  CHECK(a.counters.halved_steps == halved);
  CHECK(a.counters.steps == steps);
}

// A chamber's E(t) changes the Newton matrix every step. The factorization is then updated by
// a rank-k correction (NumericLu::allow_updates) instead of refactored: over a cardiac cycle of
// the two-hill closed loop (four chambers), the states match those of a run that refactors
// every step to 1e-12, and at most one step in 50 refactors.
TEST_CASE(
    "integrator: a chamber's E(t) updates the factorization, with the states of full "
    "refactorizations") {
  io::LoadedModel lm =
      io::load_model_file(std::string(KESSEL_TEST_DATA) + "/svzerod/closed_loop_two_hill.json");
  const Model& model = *lm.model;
  const auto& s = lm.settings;
  const std::vector<double> params = model.default_parameters();
  const int steps = s.number_of_time_pts_per_cardiac_cycle - 1;
  const double dt = s.cardiac_period / steps;
  const EvalContext ctx{0.0, false, s.cardiac_period, nullptr};
  const GeneralizedAlpha integrator(
      model, {s.rho_infty, dt, s.absolute_tolerance, s.maximum_nonlinear_iterations});
  Workspace updated(model), refactored(model);
  refactored.lu.allow_updates(model.pattern(), {});
  for (Workspace* ws : {&updated, &refactored}) {
    REQUIRE(initialize_state(model, s, params.data(), *ws).status == SolveStatus::kOk);
    integrator.begin(params.data(), ctx, *ws);
  }
  double worst = 0.0;
  for (int i = 0; i < 2 * steps; ++i) {
    REQUIRE(integrator.step(params.data(), dt * i, ctx, updated) == SolveStatus::kOk);
    REQUIRE(integrator.step(params.data(), dt * i, ctx, refactored) == SolveStatus::kOk);
    for (std::size_t k = 0; k < updated.y.size(); ++k)
      worst = std::max(
          worst, std::fabs(updated.y[k] - refactored.y[k]) / (1.0 + std::fabs(refactored.y[k])));
  }
  MESSAGE("worst relative state difference " << worst << "; " << updated.counters.factorizations
                                             << " factorizations and " << updated.counters.updates
                                             << " updates");
  CHECK(worst < 1e-12);  // measured 1.5e-14
  CHECK(refactored.counters.updates == 0);
  CHECK(refactored.counters.factorizations >= 2 * steps);
  // Measured: 17 factorizations (where a valve opens or closes) and 1 359 updates in 1 376 steps.
  CHECK(updated.counters.factorizations * 50 <= 2 * steps);
  CHECK(updated.counters.updates * 100 >= 97 * 2 * steps);
}
