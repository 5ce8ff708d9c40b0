// Every element's local E, F, c (and dc/dy, dc/dẏ) against the formulas of the paper's
// appendix B and of the element headers, for random parameter values; the solution-dependent
// derivatives and the parameter Jacobians against central differences; TimeFunction against
// svZeroDSolver's periodic interpolation rules.
//
// Each element is stamped through a tiny square Model (the element under test first, then the
// boundary conditions that close the system), so the DOF map and the pattern are exercised too.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "io/svzerod_model.hpp"
#include "lpn/activation.hpp"
#include "lpn/assembly.hpp"
#include "lpn/elements/closed_loop_coronary.hpp"
#include "lpn/elements/closed_loop_heart_pulmonary.hpp"
#include "lpn/model.hpp"
#include "lpn/workspace.hpp"

namespace {

using namespace kessel::lpn;
using Vec = std::vector<double>;

// A dense local view (rows = the element's equations, cols = its local variables).
struct Local {
  int n_eq = 0, n_var = 0;
  Vec E, F, dc_dy, dc_dydot, c;
  double at(const Vec& m, int i, int j) const { return m[static_cast<std::size_t>(i * n_var + j)]; }
  // E·ẏ + F·y + c for local vectors.
  Vec residual(const Vec& y, const Vec& ydot) const {
    Vec r(c);
    for (int i = 0; i < n_eq; ++i)
      for (int j = 0; j < n_var; ++j) r[i] += at(E, i, j) * ydot[j] + at(F, i, j) * y[j];
    return r;
  }
};

// Builds a NetworkDescription by hand.
struct Net {
  NetworkDescription d;
  int node(const std::string& name) {
    d.node_names.push_back(name);
    return static_cast<int>(d.node_names.size()) - 1;
  }
  void block(const std::string& type, const std::string& name, std::vector<int> in,
             std::vector<int> out, std::vector<TimeFunction> params) {
    d.blocks.push_back({type, name, std::move(in), std::move(out), std::move(params)});
  }
};

std::vector<TimeFunction> constants(std::size_t n, double v = 1.0) {
  return std::vector<TimeFunction>(n, TimeFunction(v));
}

// Stamps the whole model at (y, ẏ) in context ctx and returns element `elem`'s local view.
// `state_constants`, if given, replaces the workspace's initial-state constants.
Local stamp_local(const Model& m, int elem, const Vec& params, const EvalContext& ctx,
                  const Vec& y, const Vec& ydot, const Vec& state_constants = {}) {
  Workspace ws(m);
  if (!state_constants.empty()) {
    REQUIRE(state_constants.size() == ws.state_constants.size());
    ws.state_constants = state_constants;
  }
  assemble_matrices(m, params.data(), ctx, ws);
  assemble_time(m, params.data(), ctx, ws);
  assemble_solution(m, params.data(), y.data(), ydot.data(), ctx, ws);
  const Element& e = m.element(elem);
  Local l;
  l.n_eq = e.num_equations();
  l.n_var = static_cast<int>(e.variables().size());
  for (Vec* v : {&l.E, &l.F, &l.dc_dy, &l.dc_dydot})
    v->assign(static_cast<std::size_t>(l.n_eq * l.n_var), 0.0);
  for (int i = 0; i < l.n_eq; ++i) {
    for (int j = 0; j < l.n_var; ++j) {
      const int k = m.pattern().slot(e.first_equation() + i, e.variables()[j]);
      if (k < 0) continue;
      const auto ij = static_cast<std::size_t>(i * l.n_var + j);
      l.E[ij] = ws.E[k];
      l.F[ij] = ws.F[k];
      l.dc_dy[ij] = ws.dc_dy[k];
      l.dc_dydot[ij] = ws.dc_dydot[k];
    }
    l.c.push_back(ws.c_time[e.first_equation() + i] + ws.c_solution[e.first_equation() + i]);
  }
  return l;
}

// Expected matrix as rows of values; every entry of the stamp is compared (zeros too).
using Rows = std::vector<Vec>;

void check_matrix(const Local& l, const Vec& got, const Rows& want, const char* what) {
  REQUIRE(static_cast<int>(want.size()) == l.n_eq);
  for (int i = 0; i < l.n_eq; ++i) {
    REQUIRE(static_cast<int>(want[i].size()) == l.n_var);
    for (int j = 0; j < l.n_var; ++j) {
      INFO(what << "(" << i << ", " << j << ")");
      CHECK(l.at(got, i, j) == doctest::Approx(want[i][j]).epsilon(1e-13));
    }
  }
}

void check_vector(const Vec& got, const Vec& want, const char* what) {
  REQUIRE(got.size() == want.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    INFO(what << "[" << i << "]");
    CHECK(got[i] == doctest::Approx(want[i]).epsilon(1e-13));
  }
}

Rows zeros(int n_eq, int n_var) { return Rows(static_cast<std::size_t>(n_eq), Vec(static_cast<std::size_t>(n_var), 0.0)); }

// The element's parameters inside a full parameter vector.
Vec with_element_params(const Model& m, int elem, const Vec& p) {
  Vec all = m.default_parameters();
  const Element& e = m.element(elem);
  REQUIRE(static_cast<int>(p.size()) == e.num_parameters());
  for (std::size_t k = 0; k < p.size(); ++k) all[e.first_parameter() + k] = p[k];
  return all;
}

// Local vector of an element from a global one.
Vec local_of(const Model& m, int elem, const Vec& global) {
  Vec out;
  for (int v : m.element(elem).variables()) out.push_back(global[v]);
  return out;
}

struct Random {
  std::mt19937_64 gen{20240611};
  double uniform(double a, double b) { return std::uniform_real_distribution<double>(a, b)(gen); }
  // A value bounded away from zero, random sign (|Q| terms are smooth there).
  double signed_away(double a, double b) { return (uniform(0, 1) < 0.5 ? -1.0 : 1.0) * uniform(a, b); }
  Vec state(int n) {
    Vec v(static_cast<std::size_t>(n));
    for (double& x : v) x = signed_away(0.5, 5.0);
    return v;
  }
};

double sgn(double x) { return x > 0 ? 1.0 : (x < 0 ? -1.0 : 0.0); }

const EvalContext kUnsteady{0.37, false, 1.0, nullptr};
const EvalContext kSteady{0.37, true, 1.0, nullptr};

// FLOW → <vessel type> → RESISTANCE, the vessel first.
Net vessel_network(const std::string& type) {
  Net n;
  const int a = n.node("IN:V"), b = n.node("V:OUT");
  n.block(type, "V", {a}, {b}, constants(4));
  n.block("FLOW", "IN", {}, {a}, constants(1));
  n.block("RESISTANCE", "OUT", {b}, {}, constants(2));
  return n;
}

// FLOW → BloodVesselJunction (n outlets) → n × RESISTANCE.
Net junction_network(const std::string& type, int n_out, std::size_t n_params) {
  Net n;
  const int in = n.node("IN:J");
  std::vector<int> outs;
  // (std::string += avoids a GCC 12 -Wrestrict false positive on operator+.)
  auto name = [](std::string prefix, int i) { return prefix += std::to_string(i); };
  for (int i = 0; i < n_out; ++i) outs.push_back(n.node(name("J:O", i)));
  n.block(type, "J", {in}, outs, constants(n_params));
  n.block("FLOW", "IN", {}, {in}, constants(1));
  for (int i = 0; i < n_out; ++i)
    n.block("RESISTANCE", name("O", i), {outs[i]}, {}, constants(2));
  return n;
}

// Central differences of the local residual E·ẏ + F·y + c w.r.t. each element parameter,
// against Element::parameter_jacobian.
void check_parameter_jacobian(const Model& m, int elem, const Vec& p, const Vec& y,
                              const Vec& ydot) {
  const Element& e = m.element(elem);
  const int n_p = e.num_parameters(), n_eq = e.num_equations();
  Vec J(static_cast<std::size_t>(n_eq * n_p), -999.0);
  const Vec yl = local_of(m, elem, y), ydl = local_of(m, elem, ydot);
  REQUIRE(e.parameter_jacobian(p.data(), yl.data(), ydl.data(), ParameterJacobian{J.data(), n_p}));
  for (int k = 0; k < n_p; ++k) {
    const double h = 1e-6 * std::max(1.0, std::fabs(p[k]));
    Vec plus = p, minus = p;
    plus[k] += h;
    minus[k] -= h;
    const Vec rp = stamp_local(m, elem, with_element_params(m, elem, plus), kUnsteady, y, ydot)
                       .residual(yl, ydl);
    const Vec rm = stamp_local(m, elem, with_element_params(m, elem, minus), kUnsteady, y, ydot)
                       .residual(yl, ydl);
    for (int i = 0; i < n_eq; ++i) {
      INFO("dr" << i << "/dα" << k << " (" << m.parameter_names()[e.first_parameter() + k] << ")");
      const double fd = (rp[i] - rm[i]) / (2 * h);
      CHECK(J[static_cast<std::size_t>(i * n_p + k)] == doctest::Approx(fd).epsilon(1e-6));
    }
  }
}

// Central differences of c w.r.t. each local y and ẏ, against the stamped dc/dy and dc/dẏ.
void check_solution_derivatives(const Model& m, int elem, const Vec& params, const Vec& y,
                                const Vec& ydot, const EvalContext& ctx = kUnsteady) {
  const Local l = stamp_local(m, elem, params, ctx, y, ydot);
  const auto& vars = m.element(elem).variables();
  for (int j = 0; j < l.n_var; ++j) {
    for (int which = 0; which < 2; ++which) {
      Vec yp = y, ym = y, dp = ydot, dm = ydot;
      Vec& xp = which == 0 ? yp : dp;
      Vec& xm = which == 0 ? ym : dm;
      const double h = 1e-6 * std::max(1.0, std::fabs(xp[vars[j]]));
      xp[vars[j]] += h;
      xm[vars[j]] -= h;
      const Vec cp = stamp_local(m, elem, params, ctx, yp, dp).c;
      const Vec cm = stamp_local(m, elem, params, ctx, ym, dm).c;
      for (int i = 0; i < l.n_eq; ++i) {
        INFO((which == 0 ? "dc/dy(" : "dc/dydot(") << i << ", " << j << ")");
        const double fd = (cp[i] - cm[i]) / (2 * h);
        const double analytic = l.at(which == 0 ? l.dc_dy : l.dc_dydot, i, j);
        CHECK(analytic == doctest::Approx(fd).epsilon(1e-6));
      }
    }
  }
}

}  // namespace

TEST_CASE("BloodVessel: E, F, c and their linearizations match paper appendix B.2") {
  const Model m(vessel_network("BloodVessel").d);
  REQUIRE(m.element(0).type() == std::string("BloodVessel"));
  Random rnd;
  for (int trial = 0; trial < 5; ++trial) {
    const double R = rnd.uniform(0.1, 10), C = rnd.uniform(1e-3, 1), L = rnd.uniform(0.1, 5),
                 S = rnd.uniform(0.1, 3);
    const Vec params = with_element_params(m, 0, {R, C, L, S});
    const Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
    const Local l = stamp_local(m, 0, params, kUnsteady, y, ydot);
    const Vec yl = local_of(m, 0, y), ydl = local_of(m, 0, ydot);
    const double Qin = yl[1], dQin = ydl[1];
    check_matrix(l, l.E, {{0, 0, 0, -L}, {-C, C * R, 0, 0}}, "E");
    check_matrix(l, l.F, {{1, -R, -1, 0}, {0, 1, 0, -1}}, "F");
    check_vector(l.c, {-S * std::fabs(Qin) * Qin, S * std::fabs(Qin) * 2 * C * dQin}, "c");
    check_matrix(l, l.dc_dydot, {{0, 0, 0, 0}, {0, S * std::fabs(Qin) * 2 * C, 0, 0}}, "dc/dydot");
    check_matrix(l, l.dc_dy,
                 {{0, S * sgn(Qin) * -2 * Qin, 0, 0}, {0, S * sgn(Qin) * 2 * C * dQin, 0, 0}},
                 "dc/dy");
    // The governing equations (B.2) with ΔP = P_out − P_in, ΔQ = Q_out − Q_in.
    const Vec r = l.residual(yl, ydl);
    const double dP = yl[2] - yl[0], dQ = yl[3] - yl[1];
    CHECK(r[0] == doctest::Approx(-(R + S * std::fabs(Qin)) * Qin - L * ydl[3] - dP));
    CHECK(r[1] == doctest::Approx(C * (R + 2 * S * std::fabs(Qin)) * dQin - C * ydl[0] - dQ));
  }
}

TEST_CASE("BloodVessel: without stenosis the element is linear (no solution-dependent part)") {
  const Model m(vessel_network("BloodVessel").d);
  const Vec params = with_element_params(m, 0, {2.0, 0.5, 1.5, 0.0});
  Random rnd;
  const Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
  const Local l = stamp_local(m, 0, params, kUnsteady, y, ydot);
  check_vector(l.c, {0.0, 0.0}, "c");
  CHECK(m.nonlinear_elements(params.data()).empty());
  const Vec stenosed = with_element_params(m, 0, {2.0, 0.5, 1.5, 0.1});
  CHECK(m.nonlinear_elements(stenosed.data()) == std::vector<int>{0});
}

TEST_CASE("BloodVessel: dc/dy and dc/dydot of the stenosis term match central differences") {
  const Model m(vessel_network("BloodVessel").d);
  Random rnd;
  for (int trial = 0; trial < 4; ++trial) {
    const Vec params = with_element_params(
        m, 0, {rnd.uniform(0.1, 10), rnd.uniform(1e-3, 1), rnd.uniform(0.1, 5),
               rnd.signed_away(0.1, 3)});
    check_solution_derivatives(m, 0, params, rnd.state(m.num_variables()),
                               rnd.state(m.num_variables()));
  }
}

TEST_CASE("BloodVessel: parameter Jacobian matches appendix B.2.2 and central differences") {
  const Model m(vessel_network("BloodVessel").d);
  Random rnd;
  for (int trial = 0; trial < 4; ++trial) {
    const double R = rnd.uniform(0.1, 10), C = rnd.uniform(1e-3, 1), L = rnd.uniform(0.1, 5),
                 S = rnd.signed_away(0.1, 3);
    const Vec p{R, C, L, S};
    const Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
    check_parameter_jacobian(m, 0, p, y, ydot);
    // The paper's matrix, entry by entry.
    const Vec yl = local_of(m, 0, y), yd = local_of(m, 0, ydot);
    Vec J(8);
    REQUIRE(m.element(0).parameter_jacobian(p.data(), yl.data(), yd.data(), {J.data(), 4}));
    const double Q = yl[1], aQ = std::fabs(Q);
    const Vec want{-Q, 0, -yd[3], -aQ * Q, C * yd[1], -yd[0] + (R + 2 * S * aQ) * yd[1], 0,
                   2 * C * aQ * yd[1]};
    check_vector(J, want, "J");
  }
}

TEST_CASE("BloodVesselCRL: capacitor at the inlet, stenosis on Q_out, derivatives by FD") {
  const Model m(vessel_network("BloodVesselCRL").d);
  REQUIRE(m.element(0).type() == std::string("BloodVesselCRL"));
  Random rnd;
  for (int trial = 0; trial < 4; ++trial) {
    const double R = rnd.uniform(0.1, 10), C = rnd.uniform(1e-3, 1), L = rnd.uniform(0.1, 5),
                 S = rnd.signed_away(0.1, 3);
    const Vec params = with_element_params(m, 0, {R, C, L, S});
    const Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
    const Local l = stamp_local(m, 0, params, kUnsteady, y, ydot);
    const double Qout = local_of(m, 0, y)[3];
    check_matrix(l, l.E, {{0, 0, 0, -L}, {-C, 0, 0, 0}}, "E");
    check_matrix(l, l.F, {{1, 0, -1, -R}, {0, 1, 0, -1}}, "F");
    check_vector(l.c, {-S * std::fabs(Qout) * Qout, 0.0}, "c");
    check_matrix(l, l.dc_dydot, zeros(2, 4), "dc/dydot");
    check_matrix(l, l.dc_dy, {{0, 0, 0, -2 * S * std::fabs(Qout)}, {0, 0, 0, 0}}, "dc/dy");
    check_solution_derivatives(m, 0, params, y, ydot);
  }
}

TEST_CASE("NORMAL_JUNCTION (2 inlets, 2 outlets): equal pressures and mass conservation") {
  Net n;
  const int a = n.node("A:J"), b = n.node("B:J"), c = n.node("J:C"), d = n.node("J:D");
  n.block("NORMAL_JUNCTION", "J", {a, b}, {c, d}, {});
  n.block("FLOW", "A", {}, {a}, constants(1));
  n.block("FLOW", "B", {}, {b}, constants(1));
  n.block("RESISTANCE", "C", {c}, {}, constants(2));
  n.block("RESISTANCE", "D", {d}, {}, constants(2));
  const Model m(n.d);
  Random rnd;
  const Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
  const Local l = stamp_local(m, 0, m.default_parameters(), kUnsteady, y, ydot);
  // Local variables: P0 Q0 P1 Q1 (inlets) P2 Q2 P3 Q3 (outlets).
  check_matrix(l, l.F,
               {{1, 0, -1, 0, 0, 0, 0, 0},
                {1, 0, 0, 0, -1, 0, 0, 0},
                {1, 0, 0, 0, 0, 0, -1, 0},
                {0, 1, 0, 1, 0, -1, 0, -1}},
               "F");
  check_matrix(l, l.E, zeros(4, 8), "E");
  check_vector(l.c, {0, 0, 0, 0}, "c");
  Vec J;
  CHECK(m.element(0).parameter_jacobian(nullptr, nullptr, nullptr, {J.data(), 0}));
}

TEST_CASE("BloodVesselJunction (3 outlets): matrices of appendix B.3, FD derivatives") {
  const Model m(junction_network("BloodVesselJunction", 3, 9).d);
  const Element& e = m.element(0);
  REQUIRE(e.type() == std::string("BloodVesselJunction"));
  REQUIRE(e.num_parameters() == 9);
  // Parameter order: all R, then all L, then all stenosis coefficients.
  CHECK(m.parameter_names()[0] == "J.R_poiseuille[0]");
  CHECK(m.parameter_names()[2] == "J.R_poiseuille[2]");
  CHECK(m.parameter_names()[3] == "J.L[0]");
  CHECK(m.parameter_names()[8] == "J.stenosis_coefficient[2]");
  Random rnd;
  for (int trial = 0; trial < 4; ++trial) {
    Vec p(9);
    for (int i = 0; i < 3; ++i) {
      p[i] = rnd.uniform(0.1, 10);
      p[3 + i] = rnd.uniform(0.1, 5);
      p[6 + i] = rnd.signed_away(0.1, 3);
    }
    const Vec params = with_element_params(m, 0, p);
    const Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
    const Local l = stamp_local(m, 0, params, kUnsteady, y, ydot);
    const Vec yl = local_of(m, 0, y);
    Rows E = zeros(4, 8), F = zeros(4, 8), dcdy = zeros(4, 8);
    Vec c(4, 0.0);
    F[0][1] = 1;
    for (int i = 0; i < 3; ++i) {
      const int Pi = 2 + 2 * i, Qi = 3 + 2 * i;
      const double Q = yl[Qi];
      F[0][Qi] = -1;
      F[1 + i][0] = 1;
      F[1 + i][Pi] = -1;
      F[1 + i][Qi] = -p[i];
      E[1 + i][Qi] = -p[3 + i];
      c[1 + i] = -p[6 + i] * std::fabs(Q) * Q;
      dcdy[1 + i][Qi] = 2 * -p[6 + i] * std::fabs(Q);
    }
    check_matrix(l, l.E, E, "E");
    check_matrix(l, l.F, F, "F");
    check_vector(l.c, c, "c");
    check_matrix(l, l.dc_dy, dcdy, "dc/dy");
    check_matrix(l, l.dc_dydot, zeros(4, 8), "dc/dydot");
    check_solution_derivatives(m, 0, params, y, ydot);
    check_parameter_jacobian(m, 0, p, y, ydot);
  }
}

TEST_CASE("resistive_junction (2 inlets, 3 outlets): one resistance per port to P_c") {
  Net n;
  std::vector<int> ins, outs;
  for (const char* s : {"A", "B"}) ins.push_back(n.node(std::string(s) + ":RJ"));
  for (const char* s : {"C", "D", "E"}) outs.push_back(n.node(std::string("RJ:") + s));
  n.block("resistive_junction", "RJ", ins, outs, constants(5));
  n.block("FLOW", "A", {}, {ins[0]}, constants(1));
  n.block("FLOW", "B", {}, {ins[1]}, constants(1));
  for (int i = 0; i < 3; ++i)
    n.block("RESISTANCE", std::string(1, static_cast<char>('C' + i)), {outs[i]}, {}, constants(2));
  const Model m(n.d);
  REQUIRE(m.num_variables() == 11);
  CHECK(m.variable_names()[10] == "pressure_c:RJ");
  Random rnd;
  Vec R(5);
  for (double& r : R) r = rnd.uniform(0.1, 10);
  const Vec y = rnd.state(11), ydot = rnd.state(11);
  const Local l = stamp_local(m, 0, with_element_params(m, 0, R), kUnsteady, y, ydot);
  Rows F = zeros(6, 11);
  for (int k = 0; k < 5; ++k) {
    const bool inlet = k < 2;
    F[k][2 * k] = inlet ? 1 : -1;        // P_in,k − R_k·Q − P_c   /   P_c − R_k·Q − P_out,k
    F[k][2 * k + 1] = -R[k];
    F[k][10] = inlet ? -1 : 1;
    F[5][2 * k + 1] = inlet ? 1 : -1;  // Σ Q_in − Σ Q_out
  }
  check_matrix(l, l.F, F, "F");
  check_matrix(l, l.E, zeros(6, 11), "E");
  check_vector(l.c, Vec(6, 0.0), "c");
}

TEST_CASE("FLOW, PRESSURE, RESISTANCE: prescribed values at t, sample means when steady") {
  const TimeFunction q({0.0, 0.3, 1.0}, {1.0, 4.0, 2.0});
  const TimeFunction pd({0.0, 0.5, 1.0}, {10.0, 30.0, 10.0});
  const double t = kUnsteady.t;  // 0.37: between the 2nd and 3rd sample of q
  const double q_t = 4.0 + (2.0 - 4.0) / 0.7 * (t - 0.3), pd_t = 10.0 + 20.0 / 0.5 * t;
  Random rnd;

  SUBCASE("FLOW and RESISTANCE") {
    Net n;
    const int a = n.node("IN:V"), b = n.node("V:OUT");
    n.block("FLOW", "IN", {}, {a}, {q});
    n.block("RESISTANCE", "OUT", {b}, {}, {TimeFunction(1.0), pd});
    n.block("BloodVessel", "V", {a}, {b}, constants(4));
    const Model m(n.d);
    const double R = rnd.uniform(1, 100);
    Vec params = m.default_parameters();
    params[m.element(1).first_parameter()] = R;
    const Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
    const Local flow = stamp_local(m, 0, params, kUnsteady, y, ydot);
    check_matrix(flow, flow.F, {{0, 1}}, "F");
    check_matrix(flow, flow.E, {{0, 0}}, "E");
    check_vector(flow.c, {-q_t}, "c");
    check_vector(stamp_local(m, 0, params, kSteady, y, ydot).c, {-(1.0 + 4.0 + 2.0) / 3.0},
                 "c steady");
    const Local res = stamp_local(m, 1, params, kUnsteady, y, ydot);
    check_matrix(res, res.F, {{1, -R}}, "F");
    check_matrix(res, res.E, {{0, 0}}, "E");
    check_vector(res.c, {-pd_t}, "c");
    check_vector(stamp_local(m, 1, params, kSteady, y, ydot).c, {-50.0 / 3.0}, "c steady");
  }
  SUBCASE("PRESSURE") {
    Net n;
    const int a = n.node("IN:V"), b = n.node("V:OUT");
    n.block("PRESSURE", "IN", {}, {a}, {pd});
    n.block("BloodVessel", "V", {a}, {b}, constants(4));
    n.block("FLOW", "OUT", {b}, {}, constants(1));
    const Model m(n.d);
    const Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
    const Local l = stamp_local(m, 0, m.default_parameters(), kUnsteady, y, ydot);
    check_matrix(l, l.F, {{1, 0}}, "F");
    check_vector(l.c, {-pd_t}, "c");
  }
}

TEST_CASE("RCR: matrices with internal P_c, eliminating P_c gives the paper's eq. (B.4)") {
  Net n;
  const int a = n.node("IN:W");
  n.block("RCR", "W", {a}, {}, {TimeFunction(1.0), TimeFunction(1.0), TimeFunction(1.0),
                                 TimeFunction({0.0, 0.6, 1.0}, {5.0, 15.0, 5.0})});
  n.block("FLOW", "IN", {}, {a}, constants(1));
  const Model m(n.d);
  REQUIRE(m.num_variables() == 3);
  CHECK(m.variable_names()[2] == "pressure_c:W");
  Random rnd;
  const double Pd_t = 5.0 + 10.0 / 0.6 * kUnsteady.t;
  for (int trial = 0; trial < 4; ++trial) {
    const double Rp = rnd.uniform(10, 1000), C = rnd.uniform(1e-5, 1e-3), Rd = rnd.uniform(100, 1e4);
    const Vec params = with_element_params(m, 0, {Rp, C, Rd, 0.0});
    const Vec y = rnd.state(3), ydot = rnd.state(3);
    const Local l = stamp_local(m, 0, params, kUnsteady, y, ydot);
    check_matrix(l, l.E, {{0, 0, 0}, {0, 0, -Rd * C}}, "E");
    check_matrix(l, l.F, {{1, -Rp, -1}, {0, Rd, -1}}, "F");
    check_vector(l.c, {0.0, Pd_t}, "c");
    // With P_c = P − Rp·Q (row 0) row 1 becomes (Rp + Rd)Q − P + P_d − Rd·C·Ṗ + Rp·Rd·C·Q̇
    // (the paper's E prints Rp·Rd for the Q̇ coefficient; the capacitance belongs there).
    const double P = rnd.uniform(1e3, 1e4), Q = rnd.uniform(-5, 5), dP = rnd.uniform(-1e4, 1e4),
                 dQ = rnd.uniform(-50, 50);
    const Vec r = l.residual({P, Q, P - Rp * Q}, {dP, dQ, dP - Rp * dQ});
    CHECK(std::fabs(r[0]) <= 1e-12 * P);
    CHECK(r[1] ==
          doctest::Approx((Rp + Rd) * Q - P + Pd_t - Rd * C * dP + Rp * Rd * C * dQ).epsilon(1e-12));
    // Steady pre-run: C = 0, i.e. P = (Rp + Rd)·Q + P_d with P_d at its sample mean.
    const Local s = stamp_local(m, 0, params, kSteady, y, ydot);
    check_matrix(s, s.E, {{0, 0, 0}, {0, 0, 0}}, "E steady");
    check_matrix(s, s.F, {{1, -Rp, -1}, {0, Rd, -1}}, "F steady");
    check_vector(s.c, {0.0, 25.0 / 3.0}, "c steady");
  }
}

namespace {

// FLOW → a coronary outlet: local variables P, Q, V_im.
Model coronary_model(const std::string& type, std::size_t n_params, int pim_index) {
  Net n;
  const int a = n.node("IN:K");
  auto params = constants(n_params);
  params[static_cast<std::size_t>(pim_index)] = TimeFunction({0.0, 0.4, 1.0}, {2.0, 12.0, 2.0});
  n.block(type, "K", {a}, {}, params);
  n.block("FLOW", "IN", {}, {a}, constants(1));
  return Model(n.d);
}

// P_im of coronary_model at t (and its sample mean, 16/3).
double pim_at(double t) { return t <= 0.4 ? 2.0 + 25.0 * t : 12.0 - 10.0 / 0.6 * (t - 0.4); }

struct CoronaryValues {
  double Ra, Ram, Rv, Ca, Cim, Pim, Pv;
};

// The unsteady equations of coronary_bc.hpp.
void check_coronary_unsteady(const Local& l, const CoronaryValues& v, double Pim0, double Pcim0) {
  const double CR = v.Cim * v.Rv;
  check_matrix(l, l.E, {{-v.Ca * CR, v.Ra * v.Ca * CR, -CR}, {0, 0, -CR * v.Ram}}, "E");
  check_matrix(l, l.F, {{0, CR, -1}, {CR, -CR * v.Ra, -(v.Rv + v.Ram)}}, "F");
  check_vector(l.c,
               {v.Cim * (-v.Pim + v.Pv + Pim0 - Pcim0),
                v.Ram * v.Cim * v.Pv - v.Cim * (v.Rv + v.Ram) * (v.Pim + Pcim0 - Pim0)},
               "c");
}

}  // namespace

TEST_CASE("CORONARY: unsteady and steady equations, initial-state constants") {
  const Model m = coronary_model("CORONARY", 7, 5);
  REQUIRE(m.variable_names()[2] == "volume_im:K");
  Random rnd;
  for (int trial = 0; trial < 4; ++trial) {
    CoronaryValues v{rnd.uniform(10, 1e3), rnd.uniform(10, 1e3), rnd.uniform(10, 1e3),
                     rnd.uniform(1e-5, 1e-3), rnd.uniform(1e-5, 1e-3), 0.0, rnd.uniform(0, 50)};
    const Vec params = with_element_params(m, 0, {v.Ra, v.Ram, v.Rv, v.Ca, v.Cim, 0.0, v.Pv});
    const Vec y = rnd.state(3), ydot = rnd.state(3);

    // Initial-state constants: P_Ca = P − Ra·Q, Q_am = Q − Ca·(Ṗ − Ra·Q̇),
    // P_cim,0 = P_Ca − Ram·Q_am, P_im,0 = P_im (its sample mean after a steady pre-run).
    Workspace ws(m);
    ws.y = y;
    ws.ydot = ydot;
    for (const bool steady : {false, true}) {
      compute_state_constants(m, params.data(), EvalContext{0.0, steady, 1.0, nullptr}, ws);
      const Vec yl = local_of(m, 0, y), yd = local_of(m, 0, ydot);
      const double P_Ca = yl[0] - v.Ra * yl[1];
      const double Q_am = yl[1] - v.Ca * (yd[0] - v.Ra * yd[1]);
      CHECK(ws.state_constants[0] == doctest::Approx(steady ? 16.0 / 3.0 : pim_at(0.0)));
      CHECK(ws.state_constants[1] == doctest::Approx(P_Ca - v.Ram * Q_am));
    }
    const double Pim0 = rnd.uniform(0, 20), Pcim0 = rnd.uniform(0, 100);
    for (double t : {0.1, 0.37, 0.75, 1.2}) {
      v.Pim = pim_at(std::fmod(t, 1.0));
      const Local l = stamp_local(m, 0, params, EvalContext{t, false, 1.0, nullptr}, y, ydot,
                                  {Pim0, Pcim0});
      check_coronary_unsteady(l, v, Pim0, Pcim0);
    }
    const Local s = stamp_local(m, 0, params, kSteady, y, ydot, {Pim0, Pcim0});
    check_matrix(s, s.E, zeros(2, 3), "E steady");
    check_matrix(s, s.F, {{0, 0, 1}, {-1, v.Ra + v.Ram + v.Rv, 0}}, "F steady");
    check_vector(s.c, {0.0, v.Pv}, "c steady");
  }
}

TEST_CASE("CORONARY_VAR_RES: Ram(t) activation over the wrapped cycle, steady uses Ram_min") {
  const Model m = coronary_model("CORONARY_VAR_RES", 10, 6);
  Random rnd;
  const double T = 0.8, Tvc = 0.3, Tvr = 0.35;
  // e(τ) of the header, evaluated independently.
  auto activation = [&](double tau) {
    if (tau <= Tvc) return 0.5 * (1 - std::cos(std::numbers::pi * tau / Tvc));
    if (tau <= Tvc + Tvr) return 0.5 * (1 + std::cos(std::numbers::pi * (tau - Tvc) / Tvr));
    return 0.0;
  };
  for (int trial = 0; trial < 3; ++trial) {
    const double Ra = rnd.uniform(10, 1e3), Rmin = rnd.uniform(10, 100), Rmax = rnd.uniform(200, 1e3),
                 Rv = rnd.uniform(10, 1e3), Ca = rnd.uniform(1e-5, 1e-3), Cim = rnd.uniform(1e-5, 1e-3),
                 Pv = rnd.uniform(0, 50);
    const Vec params =
        with_element_params(m, 0, {Ra, Rmin, Rmax, Rv, Ca, Cim, 0.0, Pv, Tvc, Tvr});
    const Vec y = rnd.state(3), ydot = rnd.state(3);
    const double Pim0 = rnd.uniform(0, 20), Pcim0 = rnd.uniform(0, 100);
    // Contraction, relaxation, rest, and the same three after wrapping by T.
    for (double t : {0.0, 0.1, 0.3, 0.5, 0.7, 0.9, 1.3, 1.55}) {
      const double tau = std::fmod(t, T);
      const double root = std::sqrt(Rmin) + (std::sqrt(Rmax) - std::sqrt(Rmin)) * activation(tau);
      const CoronaryValues v{Ra, root * root, Rv, Ca, Cim, pim_at(std::fmod(t, 1.0)), Pv};
      INFO("t = " << t);
      const Local l = stamp_local(m, 0, params, EvalContext{t, false, T, nullptr}, y, ydot,
                                  {Pim0, Pcim0});
      check_coronary_unsteady(l, v, Pim0, Pcim0);
    }
    CHECK(m.time_varying_matrix());
    const Local s = stamp_local(m, 0, params, EvalContext{0.5, true, T, nullptr}, y, ydot,
                                {Pim0, Pcim0});
    check_matrix(s, s.F, {{0, 0, 1}, {-1, Ra + Rmin + Rv, 0}}, "F steady");
    // P_cim,0 uses Ram_min.
    Workspace ws(m);
    ws.y = y;
    ws.ydot = ydot;
    compute_state_constants(m, params.data(), EvalContext{0.0, false, T, nullptr}, ws);
    const Vec yl = local_of(m, 0, y), yd = local_of(m, 0, ydot);
    CHECK(ws.state_constants[1] ==
          doctest::Approx(yl[0] - Ra * yl[1] - Rmin * (yl[1] - Ca * (yd[0] - Ra * yd[1]))));
  }
}

TEST_CASE("assemble_residual is -(E·ydot + F·y + c) of the stamped rows") {
  // FLOW → stenosed BloodVessel → RCR: linear, time-dependent and nonlinear rows together.
  Net n;
  const int a = n.node("IN:V"), b = n.node("V:OUT");
  n.block("FLOW", "IN", {}, {a}, {TimeFunction({0.0, 0.5, 1.0}, {1.0, 3.0, 1.0})});
  n.block("BloodVessel", "V", {a}, {b}, {TimeFunction(3.0), TimeFunction(0.2), TimeFunction(1.5),
                                         TimeFunction(0.7)});
  n.block("RCR", "OUT", {b}, {}, {TimeFunction(100.0), TimeFunction(1e-3), TimeFunction(1e3),
                                  TimeFunction(4.0)});
  const Model m(n.d);
  Random rnd;
  const Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
  const Vec& p = m.default_parameters();
  Workspace ws(m);
  assemble_matrices(m, p.data(), kUnsteady, ws);
  assemble_time(m, p.data(), kUnsteady, ws);
  assemble_solution(m, p.data(), y.data(), ydot.data(), kUnsteady, ws);
  const double max_abs = assemble_residual(m, y.data(), ydot.data(), ws);
  double want_max = 0.0;
  for (int e = 0; e < m.num_elements(); ++e) {
    const Local l = stamp_local(m, e, p, kUnsteady, y, ydot);
    const Vec r = l.residual(local_of(m, e, y), local_of(m, e, ydot));
    for (int i = 0; i < l.n_eq; ++i) {
      CHECK(ws.r[m.element(e).first_equation() + i] == doctest::Approx(-r[i]).epsilon(1e-13));
      want_max = std::max(want_max, std::fabs(r[i]));
    }
  }
  CHECK(max_abs == doctest::Approx(want_max).epsilon(1e-13));
  // A NaN in one row (not the first) is reported as NaN, also on the nonlinear rows alone, not
  // dropped by the maximum.
  for (const int row : {1, m.num_variables() - 1}) {
    ws.c_time[static_cast<std::size_t>(row)] = std::numeric_limits<double>::quiet_NaN();
    CHECK(std::isnan(assemble_residual(m, y.data(), ydot.data(), ws)));
    ws.c_time[static_cast<std::size_t>(row)] = 0.0;
  }
  ws.c_time[static_cast<std::size_t>(ws.nonlinear_rows.back())] =
      std::numeric_limits<double>::quiet_NaN();
  CHECK(std::isnan(assemble_nonlinear_residual(ws.z.data(), ws)));
}

TEST_CASE("TimeFunction: periodic piecewise-linear interpolation as svZeroDSolver evaluates it") {
  const std::vector<double> t{0.0, 0.25, 0.5, 1.0}, v{1.0, 3.0, -1.0, 5.0};
  const TimeFunction f(t, v);
  CHECK_FALSE(f.is_constant());
  CHECK(f.period() == 1.0);
  SUBCASE("exact samples") {
    for (std::size_t k = 0; k + 1 < t.size(); ++k) CHECK(f(t[k]) == v[k]);
  }
  SUBCASE("linear between samples") {
    CHECK(f(0.125) == doctest::Approx(2.0));
    CHECK(f(0.3) == doctest::Approx(3.0 + (-4.0) * 0.05 / 0.25));
    CHECK(f(0.75) == doctest::Approx(2.0));
    CHECK(f(0.999) == doctest::Approx(-1.0 + 6.0 * 0.499 / 0.5));
  }
  SUBCASE("wrap at the period: fmod(t, T), so t = T gives the first sample, not the last") {
    CHECK(f(1.0) == v[0]);
    CHECK(f(2.0) == v[0]);
    CHECK(f(1.25) == v[1]);
    for (double s : {0.1, 0.3, 0.6, 0.9}) {
      CHECK(f(s + 1.0) == doctest::Approx(f(s)).epsilon(1e-12));
      CHECK(f(s + 7.0) == doctest::Approx(f(s)).epsilon(1e-12));
    }
  }
  SUBCASE("mean is the plain sample average (duplicated end points count twice)") {
    CHECK(f.mean() == doctest::Approx((1.0 + 3.0 - 1.0 + 5.0) / 4.0));
    const TimeFunction g({0.0, 0.5, 1.0}, {1.0, 3.0, 1.0});
    CHECK(g.mean() == doctest::Approx(5.0 / 3.0));  // the time average would be 2
  }
  SUBCASE("a first sample after 0 is wrapped relative to 0 and extrapolated on the first interval") {
    const TimeFunction h({0.2, 0.6, 1.2}, {2.0, 4.0, 1.0});
    CHECK(h.period() == doctest::Approx(1.0));
    CHECK(h(0.1) == doctest::Approx(2.0 + (4.0 - 2.0) / 0.4 * (0.1 - 0.2)));
    CHECK(h(1.1) == doctest::Approx(h(0.1)));
  }
  SUBCASE("constants") {
    const TimeFunction c(4.5);
    CHECK(c.is_constant());
    CHECK(c(0.0) == 4.5);
    CHECK(c(123.4) == 4.5);
    CHECK(c.mean() == 4.5);
    CHECK(c.period() == 0.0);
  }
}

namespace {

// PRESSURE → <two-port type> → RESISTANCE, the element first, with its parameters `p`
// (a chamber's `activation` type given).
Net two_port_network(const std::string& type, const Vec& p, const std::string& activation = "") {
  Net n;
  const int a = n.node("IN:X"), b = n.node("X:OUT");
  std::vector<TimeFunction> params;
  for (double x : p) params.emplace_back(x);
  n.d.blocks.push_back({type, "X", {a}, {b}, std::move(params), activation});
  n.block("PRESSURE", "IN", {}, {a}, constants(1));
  n.block("RESISTANCE", "OUT", {b}, {}, constants(2));
  return n;
}

enum : int { kPin = 0, kQin = 1, kPout = 2, kQout = 3, kInternal = 4 };

}  // namespace

TEST_CASE("ValveTanh: matrices and c of its header, dc/dy by central differences") {
  const double Rmax = 1e3, Rmin = 10.0, k = 0.4;
  const Model m(two_port_network("ValveTanh", {Rmax, Rmin, k}).d);
  CHECK(m.variable_names()[static_cast<std::size_t>(m.element(0).variables()[kInternal])] ==
        "valve_status:X");
  Random rnd;
  for (int trial = 0; trial < 5; ++trial) {
    const Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
    const Vec yl = local_of(m, 0, y);
    const Local l = stamp_local(m, 0, m.default_parameters(), kUnsteady, y, ydot);
    check_matrix(l, l.E, zeros(3, 5), "E");
    check_matrix(l, l.F, {{1, -(Rmax + Rmin) / 2, -1, 0, 0}, {0, 1, 0, -1, 0}, {0, 0, 0, 0, 1}},
                 "F");
    // The equations of the header, summed: r₀ = P_in − P_out − Q_in·R(s), r₂ = status − s.
    const double s = 0.5 * (1.0 + std::tanh(k * (yl[kPout] - yl[kPin])));
    const Vec r = l.residual(yl, local_of(m, 0, ydot));
    CHECK(r[0] == doctest::Approx(yl[kPin] - yl[kPout] - yl[kQin] * (Rmin + (Rmax - Rmin) * s))
                      .epsilon(1e-12));
    CHECK(r[1] == doctest::Approx(yl[kQin] - yl[kQout]).epsilon(1e-12));
    CHECK(r[2] == doctest::Approx(yl[kInternal] - s).epsilon(1e-12));
    check_solution_derivatives(m, 0, m.default_parameters(), y, ydot);
  }
}

TEST_CASE("PiecewiseValve: R_min while P_out < P_in, R_max otherwise, dc/dQ_in by differences") {
  const double Rmax = 1e4, Rmin = 5.0;
  const Model m(two_port_network("PiecewiseValve", {Rmax, Rmin}).d);
  Random rnd;
  for (const double dp : {+2.0, -2.0, 0.0}) {  // P_in − P_out: open, closed, and equal (closed)
    Vec y = rnd.state(m.num_variables());
    const Vec ydot = rnd.state(m.num_variables());
    const auto& vars = m.element(0).variables();
    y[vars[kPin]] = y[vars[kPout]] + dp;
    const Vec yl = local_of(m, 0, y);
    const Local l = stamp_local(m, 0, m.default_parameters(), kUnsteady, y, ydot);
    const double R = dp > 0.0 ? Rmin : Rmax;
    const Vec r = l.residual(yl, local_of(m, 0, ydot));
    CHECK(r[0] == doctest::Approx(yl[kPin] - yl[kPout] - R * yl[kQin]).epsilon(1e-12));
    CHECK(r[1] == doctest::Approx(yl[kQin] - yl[kQout]).epsilon(1e-12));
    if (dp != 0.0) check_solution_derivatives(m, 0, m.default_parameters(), y, ydot);
  }
}

TEST_CASE("BloodVesselRC: the flow-through RC of its header") {
  const double Rpd = 0.1, Cp = 1.09;
  const Model m(two_port_network("BloodVesselRC", {Rpd, Cp}).d);
  Random rnd;
  const Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
  const Local l = stamp_local(m, 0, m.default_parameters(), kUnsteady, y, ydot);
  // The header's equations at (y, ẏ).
  const Vec yl = local_of(m, 0, y), ydl = local_of(m, 0, ydot), r = l.residual(yl, ydl);
  CHECK(r[0] == doctest::Approx(Cp * ydl[kPin] + (yl[kPin] - yl[kPout]) / Rpd - yl[kQin]).epsilon(1e-12));
  CHECK(r[1] == doctest::Approx(yl[kQin] - yl[kQout]).epsilon(1e-12));
  check_matrix(l, l.E, {{Cp, 0, 0, 0}, {0, 0, 0, 0}}, "E");
  check_matrix(l, l.F, {{1 / Rpd, -1, -1 / Rpd, 0}, {0, 1, 0, -1}}, "F");
  check_vector(l.c, {0, 0}, "c");
}

namespace {

// A chamber's local view at t: its E(t), V_rest(t) laws against the stamped row 0.
void check_chamber(const Local& l, double L, double E_t, double V_rest) {
  check_matrix(l, l.E, {{0, 0, 0, 0, 0}, {0, 0, 0, -L, 0}, {0, 0, 0, 0, -1}}, "E");
  check_matrix(l, l.F, {{1, 0, 0, 0, -E_t}, {1, 0, -1, 0, 0}, {0, 1, 0, -1, 0}}, "F");
  CHECK(l.c[0] == doctest::Approx(E_t * V_rest).epsilon(1e-12));
  CHECK(l.c[1] == 0.0);
  CHECK(l.c[2] == 0.0);
}

}  // namespace

TEST_CASE("elastance chambers: E(t), V_rest(t) of their headers at t, with the activation A(t)") {
  Random rnd;
  const double t = 0.37;  // kUnsteady's time; T = 1
  SUBCASE("ChamberElastanceInductor with half_cosine (t_active 0.2, t_twitch 0.3)") {
    const double Emax = 1.057, Emin = 0.091, Vrd = 26.1, Vrs = 18.0, L = 3.5e-4;
    const Model m(two_port_network("ChamberElastanceInductor", {Emax, Emin, Vrd, Vrs, L, 0.2, 0.3},
                                   "half_cosine")
                      .d);
    CHECK(m.variable_names()[static_cast<std::size_t>(m.element(0).variables()[kInternal])] ==
          "Vc:X");
    CHECK(m.parameter_names()[5] == "X.t_active");
    const double A = 0.5 * (1.0 - std::cos(2.0 * std::numbers::pi * (t - 0.2) / 0.3));
    const Vec y = rnd.state(m.num_variables());
    check_chamber(stamp_local(m, 0, m.default_parameters(), kUnsteady, y, y), L,
                  Emin + (Emax - Emin) * A, Vrs + (1.0 - A) * (Vrd - Vrs));
  }
  SUBCASE("LinearElastanceChamber with piecewise_cosine, in its relaxation") {
    const double Emax = 1662.0, Epass = 40.9, Vrest = 72.1;
    const double tC = 0.1, tR = 0.25, TC = 0.15, TR = 0.3;
    const Model m(two_port_network("LinearElastanceChamber", {Emax, Epass, Vrest, tC, tR, TC, TR},
                                   "piecewise_cosine")
                      .d);
    const double A = 0.5 * (1.0 + std::cos(std::numbers::pi * (t - tR) / TR));
    const Vec y = rnd.state(m.num_variables());
    check_chamber(stamp_local(m, 0, m.default_parameters(), kUnsteady, y, y), 0.0, Epass + Emax * A,
                  Vrest);
  }
  SUBCASE("ChamberElastanceInductorExponential with wrapping_cosine: the passive law in c") {
    const double Emax = 0.2, L = 1e-4, Kxp = 0.5, Kxv = 0.05, Vaso = 10.0, Tsa = 0.4, tpwave = 8.0;
    const Model m(two_port_network("ChamberElastanceInductorExponential",
                                   {Emax, L, Kxp, Kxv, Vaso, Tsa, tpwave}, "wrapping_cosine")
                      .d);
    // τ = 0.37 lies between t_p = 0.125 and T − T_sa + t_p = 0.725: the atrium is at rest.
    Vec y = rnd.state(m.num_variables());
    const Local rest = stamp_local(m, 0, m.default_parameters(), kUnsteady, y, y);
    const double Vc = y[static_cast<std::size_t>(m.element(0).variables()[kInternal])];
    CHECK(rest.at(rest.F, 0, kInternal) == 0.0);
    CHECK(rest.c[0] == doctest::Approx(-Kxp * (std::exp(Kxv * (Vc - Vaso)) - 1.0)).epsilon(1e-12));
    // At τ = 0.9 the cosine that wraps over the beat's end is active.
    const EvalContext late{0.9, false, 1.0, nullptr};
    const double A = 0.5 * (1.0 - std::cos(2.0 * std::numbers::pi * (0.9 - 0.125 - 0.6) / 0.4));
    const Local act = stamp_local(m, 0, m.default_parameters(), late, y, y);
    CHECK(act.at(act.F, 0, kInternal) == doctest::Approx(-A * Emax).epsilon(1e-12));
    CHECK(act.c[0] ==
          doctest::Approx(A * Emax * Vaso - (1.0 - A) * Kxp * (std::exp(Kxv * (Vc - Vaso)) - 1.0))
              .epsilon(1e-12));
    check_solution_derivatives(m, 0, m.default_parameters(), y, y, late);  // A(0.9) ≈ 0.96
  }
  SUBCASE("two_hill: the normalization makes the peak 1 (against a 10⁶-point scan)") {
    const double Emax = 3e8, Epass = 1.3e7, Vrest = 2e-6;
    const Vec a = {0.207, 0.1855, 0.3117, 1.32, 27.4};
    const Model m(two_port_network("LinearElastanceChamber",
                                   {Emax, Epass, Vrest, a[0], a[1], a[2], a[3], a[4]}, "two_hill")
                      .d);
    double peak = 0.0;
    auto raw = [&](double s) {
      const double g1 = std::pow(s / a[1], a[3]), g2 = std::pow(s / a[2], a[4]);
      return g1 / (1.0 + g1) / (1.0 + g2);
    };
    for (int k = 0; k < 1000000; ++k) peak = std::max(peak, raw(k * 1e-6));
    const double A = raw(t - a[0]) / peak;
    const Vec y = rnd.state(m.num_variables());
    const Local l = stamp_local(m, 0, m.default_parameters(), kUnsteady, y, y);
    CHECK(l.at(l.F, 0, kInternal) == doctest::Approx(-(Epass + Emax * A)).epsilon(1e-10));
  }
}

TEST_CASE("ClosedLoopRCR: the Windkessel of its header between its inlet and outlet nodes") {
  const double Rp = 0.13, C = 0.24, Rd = 1.36;
  const Model m(two_port_network("ClosedLoopRCR", {Rp, C, Rd}).d);
  CHECK(m.variable_names()[static_cast<std::size_t>(m.element(0).variables()[kInternal])] ==
        "P_c:X");
  Random rnd;
  const Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
  const Vec yl = local_of(m, 0, y), ydl = local_of(m, 0, ydot);
  const Vec r = stamp_local(m, 0, m.default_parameters(), kUnsteady, y, ydot).residual(yl, ydl);
  // r = E·ẏ + F·y + c: the header's equations.
  CHECK(r[0] == doctest::Approx(C * ydl[kInternal] - yl[kQin] + yl[kQout]).epsilon(1e-12));
  CHECK(r[1] == doctest::Approx(yl[kPin] - Rp * yl[kQin] - yl[kInternal]).epsilon(1e-12));
  CHECK(r[2] == doctest::Approx(yl[kInternal] - Rd * yl[kQout] - yl[kPout]).epsilon(1e-12));
}

namespace {

// closedLoopHeart_singleVessel's heart parameters, in the element's order.
const Vec kHeart = {0.40742,     8.976868,    2.125279,    3.125202,    0.509365,    0.806369,
                    0.000217032, 0.007887459, 0.000186865, 0.035061704, 0.000351787, 0.005310825,
                    0.000110776, 0.034320234, 9.424629,    5.606007,    0.098865401, 1.090989,
                    0.556854,    9.22244,     0.004837,    9.194992,    0.008067,    0.208858,
                    0.303119,    4.848742,    9.355754};

// The header's 14 equations as residuals E·ẏ + F·y + c, written out, with valves open where
// `open` says.
Vec heart_equations(const Vec& p, const Vec& y, const Vec& yd, double A, double e,
                    const bool open[4]) {
  using H = ClosedLoopHeartPulmonary;
  const double vt = open[0], vp = open[1], vm = open[2], va = open[3];
  auto psi = [&](int Kxp, int Kxv, int Vaso, double V) {
    return p[Kxp] * (std::exp(p[Kxv] * (V - p[Vaso])) - 1.0);
  };
  const double Erv = e * p[H::kErvS], Elv = e * p[H::kElvS];
  return {y[H::kPin] - A * p[H::kEmaxRa] * (y[H::kVra] - p[H::kVasoRa]) -
              (1 - A) * psi(H::kKxpRa, H::kKxvRa, H::kVasoRa, y[H::kVra]),
          p[H::kCpa] * yd[H::kPout] - va * y[H::kQlv] + y[H::kQout],
          yd[H::kVra] - y[H::kQin] + vt * y[H::kQra],
          p[H::kLraV] * yd[H::kQra] - y[H::kPin] + y[H::kPrv] + p[H::kRraV] * vt * y[H::kQra],
          y[H::kPrv] - Erv * (y[H::kVrv] - p[H::kVrvU]),
          yd[H::kVrv] - vt * y[H::kQra] + vp * y[H::kQrv],
          p[H::kLrvA] * yd[H::kQrv] - y[H::kPrv] + y[H::kPpul] + p[H::kRrvA] * vp * y[H::kQrv],
          p[H::kCp] * yd[H::kPpul] - vp * y[H::kQrv] + (y[H::kPpul] - y[H::kPla]) / p[H::kRpd],
          y[H::kPla] - A * p[H::kEmaxLa] * (y[H::kVla] - p[H::kVasoLa]) -
              (1 - A) * psi(H::kKxpLa, H::kKxvLa, H::kVasoLa, y[H::kVla]),
          yd[H::kVla] - vp * y[H::kQrv] + vm * y[H::kQla],
          p[H::kLlaV] * yd[H::kQla] - y[H::kPla] + y[H::kPlv] + p[H::kRlaV] * vm * y[H::kQla],
          y[H::kPlv] - Elv * (y[H::kVlv] - p[H::kVlvU]),
          yd[H::kVlv] - vm * y[H::kQla] + va * y[H::kQlv],
          p[H::kLlvA] * yd[H::kQlv] - y[H::kPlv] + y[H::kPout] + p[H::kRlvAo] * va * y[H::kQlv]};
}

}  // namespace

TEST_CASE(
    "ClosedLoopHeartAndPulmonary: its header's equations for every valve state, dc/dy by "
    "differences, closed flows") {
  using H = ClosedLoopHeartPulmonary;
  const Model m(two_port_network("ClosedLoopHeartAndPulmonary", kHeart).d);
  const Element& heart = m.element(0);
  CHECK(m.variable_names()[static_cast<std::size_t>(heart.variables()[H::kVlv])] == "V_LV:X");
  const struct {
    int Q, up, down;
  } valves[4] = {{H::kQra, H::kPin, H::kPrv},
                 {H::kQrv, H::kPrv, H::kPpul},
                 {H::kQla, H::kPla, H::kPlv},
                 {H::kQlv, H::kPlv, H::kPout}};
  Random rnd;
  const double T = 1.0169;
  int closed_seen = 0;
  for (int trial = 0; trial < 32; ++trial) {
    CAPTURE(trial);
    Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
    const auto& vars = heart.variables();
    y[vars[H::kVra]] = 40.0;  // atrial volumes near Vaso: exp terms of order 1
    y[vars[H::kVla]] = 45.0;
    // A valve is closed when P_down ≥ P_up and Q ≤ 0 (header); its flow's sign is drawn from the
    // trial's bits so that every valve is closed in some trials, open by flow in others.
    bool open[4];
    for (int k = 0; k < 4; ++k) {
      const bool negative = ((trial >> k) & 1) != 0;
      y[vars[valves[k].Q]] = (negative ? -1.0 : 1.0) * rnd.uniform(0.5, 2.0);
      open[k] = !(y[vars[valves[k].up]] <= y[vars[valves[k].down]] && negative);
      closed_seen += open[k] ? 0 : 1;
    }
    const EvalContext ctx{0.95, false, T, nullptr};  // in the atria's contraction
    const Local l = stamp_local(m, 0, m.default_parameters(), ctx, y, ydot);
    const Vec yl = local_of(m, 0, y), ydl = local_of(m, 0, ydot);
    const Vec r = l.residual(yl, ydl);
    // A(t) and e(t) as the header defines them, written out: at t = 0.95 the atrial cosine that
    // began at T − Tsa·T + T/tpwave = 0.716 is on; e(t) summed mode by mode with cos and sin.
    const double Tsa = T * kHeart[H::kTsa], tp = T / kHeart[H::kTpwave], t = 0.95;
    REQUIRE(t >= T - Tsa + tp);
    const double A = 0.5 * (1.0 - std::cos(2.0 * std::numbers::pi * (t - tp - (T - Tsa)) / Tsa));
    double e = 0.0;
    int mode_k = 0;
    for (const auto& mode : fourier_modes()) {
      const double w = 2.0 * std::numbers::pi * mode_k++ * t / T;
      e += mode.a * std::cos(w) - mode.b * std::sin(w);
    }
    const Vec want = heart_equations(kHeart, yl, ydl, A, e, open);
    for (int i = 0; i < 14; ++i)
      CHECK(r[static_cast<std::size_t>(i)] ==
            doctest::Approx(want[static_cast<std::size_t>(i)]).epsilon(1e-12));
    check_solution_derivatives(m, 0, m.default_parameters(), y, ydot, ctx);
    int closed[8];
    const int n = heart.closed_flows(yl.data(), closed);
    int expected = 0;
    for (int k = 0; k < 4; ++k)
      if (!open[k]) CHECK(closed[expected++] == valves[k].Q);
    CHECK(n == expected);
  }
  CHECK(closed_seen >= 16);
}

TEST_CASE(
    "ClosedLoopCoronaryLeft and Right: the bed of their header, P_im from the heart's ventricle") {
  using H = ClosedLoopHeartPulmonary;
  for (const bool left : {true, false}) {
    CAPTURE(left);
    // PRESSURE → coronary → CLH → RESISTANCE: the coupled P_V and im are the heart's.
    Net n;
    const int a = n.node("IN:X"), b = n.node("X:CLH"), c = n.node("CLH:OUT");
    const double Ra = 9.3, Ram = 15.1, Rv = 33.3, Ca = 5.5e-4, Cim = 3.7e-3;
    std::vector<TimeFunction> bed;
    for (const double x : {Ra, Ram, Rv, Ca, Cim}) bed.emplace_back(x);
    n.d.blocks.push_back(
        {left ? "ClosedLoopCoronaryLeft" : "ClosedLoopCoronaryRight", "X", {a}, {b}, bed, ""});
    std::vector<TimeFunction> heart;
    for (const double x : kHeart) heart.emplace_back(x);
    n.d.blocks.push_back({"ClosedLoopHeartAndPulmonary", "CLH", {b}, {c}, heart, ""});
    n.block("PRESSURE", "IN", {}, {a}, constants(1));
    n.block("RESISTANCE", "OUT", {c}, {}, constants(2));
    const Model m(n.d);
    const Element& cor = m.element(0);
    const int P_V = m.element(1).variables()[left ? H::kPlv : H::kPrv];
    CHECK(cor.variables()[ClosedLoopCoronary::kPv] == P_V);
    CHECK(m.variable_names()[static_cast<std::size_t>(cor.variables()[kInternal])] ==
          "volume_im:X");
    Random rnd;
    const Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
    const Vec yl = local_of(m, 0, y), ydl = local_of(m, 0, ydot);
    const Vec r = stamp_local(m, 0, m.default_parameters(), kUnsteady, y, ydot).residual(yl, ydl);
    const double im = kHeart[left ? H::kIml : H::kImr];
    const double Pa = yl[kPin] - Ra * yl[kQin], Pb = yl[kPout] + Rv * yl[kQout];
    const double dPa = ydl[kPin] - Ra * ydl[kQin];
    // The circuit: Pa − Pb = Ram·(Q_in − Ca·Ṗa); Q_in − Q_out = Ca·Ṗa + V̇_im; V_im = Cim·(Pb −
    // P_im).
    CHECK(r[0] == doctest::Approx(-(Pa - Pb - Ram * (yl[kQin] - Ca * dPa))).epsilon(1e-12));
    CHECK(r[1] == doctest::Approx(yl[kQin] - yl[kQout] - Ca * dPa - ydl[kInternal]).epsilon(1e-12));
    CHECK(r[2] ==
          doctest::Approx(Cim * (Pb - im * y[static_cast<std::size_t>(P_V)]) - yl[kInternal])
              .epsilon(1e-12));
  }
}

TEST_CASE(
    "ChamberSphere: the equations of its header at random states, dc/dy and dc/dydot by central "
    "differences") {
  const Vec p{1e3, 0.01, 0.05, 1e4, 40.0, 10.0, 1.85e5, 30.0, -30.0, 0.17, 0.484, 0.005};
  const double rho = p[0], d0 = p[1], r0 = p[2], W1 = p[3], W2 = p[4], eta = p[5], smax = p[6];
  const Model m(two_port_network("ChamberSphere", p).d);
  const Vec all = with_element_params(m, 0, p);  // with the network's PRESSURE and RESISTANCE
  const auto& vars = m.element(0).variables();
  const std::vector<std::string> internal{"radius:X", "velo:X", "stress:X", "tau:X", "volume:X"};
  for (std::size_t k = 0; k < internal.size(); ++k)
    CHECK(m.variable_names()[static_cast<std::size_t>(vars[kInternal + k])] == internal[k]);
  Random rnd;
  for (const double t : {0.37, 0.6, 1.37}) {
    CAPTURE(t);
    const EvalContext ctx{t, false, 1.0, nullptr};
    // a(t) from the header: α_max inside [t_sys, t_dias] of the beat, α_min outside.
    const double tc = std::fmod(t, 1.0), f = 0.25 * (1.0 + std::tanh((tc - 0.17) / 0.005)) *
                                             (1.0 - std::tanh((tc - 0.484) / 0.005));
    const double a = 30.0 * f - 30.0 * (1.0 - f);
    for (int trial = 0; trial < 4; ++trial) {
      Vec y = rnd.state(m.num_variables()), ydot = rnd.state(m.num_variables());
      y[static_cast<std::size_t>(vars[4])] =
          rnd.uniform(-0.2, 0.3) * r0;  // the radius change: |r| < r₀
      const Vec yl = local_of(m, 0, y), ydl = local_of(m, 0, ydot);
      const Local l = stamp_local(m, 0, all, ctx, y, ydot);
      const Vec r = l.residual(yl, ydl);
      const double R = r0 + yl[4], v = yl[5], S = yl[6], tau = yl[7];
      const double C = R * R / (r0 * r0), Cdot = 2.0 * R * ydl[4] / (r0 * r0);
      CHECK(r[0] == doctest::Approx(rho * d0 * ydl[5] + d0 / r0 * (R / r0) * S - yl[kPout] * C)
                        .epsilon(1e-12));
      CHECK(r[1] == doctest::Approx(-S + tau + 4.0 * (1.0 - std::pow(C, -3)) * (W1 + C * W2) +
                                    eta * Cdot * (1.0 + 2.0 * std::pow(C, -6)))
                        .epsilon(1e-11));
      CHECK(r[2] == doctest::Approx(4.0 * M_PI * r0 * r0 * C * v - ydl[8]).epsilon(1e-12));
      CHECK(r[3] ==
            doctest::Approx(ydl[7] + std::fabs(a) * tau - smax * std::max(a, 0.0)).epsilon(1e-12));
      CHECK(r[4] == doctest::Approx(ydl[4] - v).epsilon(1e-12));
      CHECK(r[5] == doctest::Approx(yl[kQin] - yl[kQout] - ydl[8]).epsilon(1e-12));
      CHECK(r[6] == doctest::Approx(yl[kPin] - yl[kPout]).epsilon(1e-12));
      check_solution_derivatives(m, 0, all, y, ydot, ctx);
    }
  }
}

// Element::time_parameters is a promise the quietest phase's memory relies on: changing any
// other parameter of an RCR or RESISTANCE outlet leaves its c(t) the same bits, at any t.
TEST_CASE("RCR and RESISTANCE: stamp_time reads no parameter but those time_parameters names") {
  for (const char* file : {"/svzerod/vmr/reference/0104_0001_optimal_from_0d.json",
                           "/svzerod/vmr/reference/0080_0001_optimal_from_0d.json"}) {
    const kessel::io::LoadedModel lm =
        kessel::io::load_model_file(std::string(KESSEL_TEST_DATA) + file);
    const Model& model = *lm.model;
    const double T = lm.settings.cardiac_period;
    Workspace base(model), other(model);
    const Vec p = model.default_parameters();
    assemble_matrices(model, p.data(), {0.0, false, T, nullptr}, base);
    assemble_matrices(model, p.data(), {0.0, false, T, nullptr}, other);
    int checked = 0;
    for (const int e : model.time_dependent_elements()) {
      const Element& el = model.element(e);
      const auto kept = el.time_parameters();
      for (int k = 0; k < el.num_parameters(); ++k) {
        if (std::find(kept.begin(), kept.end(), k) != kept.end()) continue;
        Vec q = p;
        q[static_cast<std::size_t>(el.first_parameter() + k)] =
            3.7 * q[static_cast<std::size_t>(el.first_parameter() + k)] + 0.9;
        for (const double t : {0.0, 0.31 * T, 0.77 * T}) {
          assemble_time(model, p.data(), {t, false, T, nullptr}, base);
          assemble_time(model, q.data(), {t, false, T, nullptr}, other);
          CHECK(base.c_time == other.c_time);
        }
        ++checked;
      }
    }
    CHECK(checked > 0);  // RCR: Rp, C, Rd; RESISTANCE: R
  }
}
