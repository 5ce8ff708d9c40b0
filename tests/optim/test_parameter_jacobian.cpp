// Finite-difference checks of the analytic parameter Jacobians (paper appendices B.2.2, B.3.2):
// every registered element type that offers parameter_jacobian, built standalone with random
// parameters and states, against central differences of its own residual E·ẏ + F·y + c; and
// the assembled LPN residual/Jacobian (pattern, free-parameter map, row scaling) of a small
// network against central differences of its residual.
#include <doctest/doctest.h>

#include <cmath>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "app/lpn_least_squares.hpp"
#include "io/svzerod_model.hpp"
#include "lpn/registry.hpp"

namespace {

using namespace kessel;

// r = E·ẏ + F·y + c(t, y, ẏ) of one element at local (y, ẏ), from its stamps.
std::vector<double> element_residual(const lpn::Element& el, const std::vector<double>& p,
                                     const std::vector<double>& y,
                                     const std::vector<double>& ydot) {
  const auto structure = el.structure();
  const int n_vars = static_cast<int>(el.variables().size()), n_eq = el.num_equations();
  std::vector<int> slots(static_cast<std::size_t>(n_eq * n_vars), -1);
  for (std::size_t s = 0; s < structure.size(); ++s)
    slots[structure[s].first * n_vars + structure[s].second] = static_cast<int>(s);
  const std::size_t ns = structure.size();
  std::vector<double> E(ns, 0.0), F(ns, 0.0), dcdy(ns, 0.0), dcdydot(ns, 0.0), c(n_eq, 0.0);
  const lpn::Stamp stamp(slots.data(), n_vars, 0, E.data(), F.data(), dcdy.data(), dcdydot.data(),
                         c.data());
  lpn::EvalContext ctx;
  ctx.t = 0.3;
  el.stamp_matrices(p.data(), ctx, stamp);
  std::vector<double> r(n_eq, 0.0);
  el.stamp_time(p.data(), ctx, stamp);
  for (int k = 0; k < n_eq; ++k) r[k] += c[k];
  std::fill(c.begin(), c.end(), 0.0);
  el.stamp_solution(p.data(), y.data(), ydot.data(), ctx, stamp);
  for (int k = 0; k < n_eq; ++k) r[k] += c[k];
  for (std::size_t s = 0; s < ns; ++s)
    r[structure[s].first] += E[s] * ydot[structure[s].second] + F[s] * y[structure[s].second];
  return r;
}

// Builds one element of `type` standalone: 1 inlet + 1 outlet for vessels, 1 inlet + 3 outlets
// for junctions, 1 node for boundary conditions.
std::unique_ptr<lpn::Element> make_element(const lpn::ElementSpec& spec, std::mt19937& rng,
                                           std::vector<double>& params) {
  std::uniform_real_distribution<double> u(0.1, 2.0);
  std::vector<int> in, out;
  if (spec.category == lpn::Category::kVessel) in = {0}, out = {1};
  if (spec.category == lpn::Category::kJunction) in = {0}, out = {1, 2, 3};
  if (spec.category == lpn::Category::kBoundaryCondition) out = {0};
  const std::size_t n_nodes = in.size() + out.size();
  params.clear();
  std::vector<lpn::TimeFunction> fns;
  for (const auto& p : spec.parameters) {
    const std::size_t n = p.multiplicity == lpn::Multiplicity::kPerOutlet ? out.size()
                          : p.multiplicity == lpn::Multiplicity::kPerPort ? n_nodes
                                                                          : 1;
    for (std::size_t k = 0; k < n; ++k) {
      params.push_back(u(rng));
      fns.emplace_back(params.back());
    }
  }
  auto el = spec.make({"e", in, out}, fns);
  std::vector<std::pair<int, int>> node_pq;
  for (std::size_t j = 0; j < n_nodes; ++j)
    node_pq.emplace_back(static_cast<int>(2 * j), static_cast<int>(2 * j + 1));
  el->set_node_variables(node_pq);
  std::vector<int> internals;
  for (std::size_t k = 0; k < el->internal_variable_names().size(); ++k)
    internals.push_back(static_cast<int>(2 * n_nodes + k));
  el->bind(0, internals, 0);
  return el;
}

}  // namespace

TEST_CASE("parameter jacobian: every element type that has one matches finite differences") {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> u(0.5, 2.0), s(-2.0, 2.0);
  std::set<std::string> checked;
  for (auto category :
       {lpn::Category::kVessel, lpn::Category::kJunction, lpn::Category::kBoundaryCondition})
    for (const std::string& type : lpn::registered_types(category)) {
      CAPTURE(type);
      const lpn::ElementSpec& spec = *lpn::find_element_spec(type);
      for (int trial = 0; trial < 5; ++trial) {
        std::vector<double> p;
        const auto el = make_element(spec, rng, p);
        const int n_vars = static_cast<int>(el->variables().size());
        const int n_eq = el->num_equations(), n_p = el->num_parameters();
        std::vector<double> y(n_vars), ydot(n_vars);
        for (int v = 0; v < n_vars; ++v) {
          y[v] = u(rng) * (s(rng) < 0 ? -1.0 : 1.0);  // |Q| away from its kink at 0
          ydot[v] = s(rng);
        }
        std::vector<double> J(static_cast<std::size_t>(std::max(1, n_eq * n_p)), -7.0);
        if (!el->parameter_jacobian(p.data(), y.data(), ydot.data(),
                                    lpn::ParameterJacobian{J.data(), n_p}))
          break;  // this type cannot be optimized
        checked.insert(type);
        for (int k = 0; k < n_p; ++k) {
          const double h = 1e-6 * std::max(1.0, std::fabs(p[k]));
          std::vector<double> plus = p, minus = p;
          plus[k] += h;
          minus[k] -= h;
          const auto rp = element_residual(*el, plus, y, ydot);
          const auto rm = element_residual(*el, minus, y, ydot);
          for (int eq = 0; eq < n_eq; ++eq) {
            CAPTURE(k);
            CAPTURE(eq);
            const double fd = (rp[eq] - rm[eq]) / (2 * h);
            CHECK(J[eq * n_p + k] == doctest::Approx(fd).epsilon(1e-7).scale(1.0));
          }
        }
      }
    }
  // The element types the calibrator optimizes are among them.
  CHECK(checked.count("BloodVessel"));
  CHECK(checked.count("BloodVesselJunction"));
  CHECK(checked.count("NORMAL_JUNCTION"));
  std::string names;
  for (const auto& t : checked) names += t + " ";
  MESSAGE("finite-difference checked: " << names);
}

TEST_CASE("parameter jacobian: the assembled LPN residual and Jacobian match finite differences") {
  // INFLOW → v0 → J0 (BloodVesselJunction) → v1 → OUT1, → v2 → J1 (NORMAL) → v3 → OUT2.
  const nlohmann::json doc = nlohmann::json::parse(R"({
    "simulation_parameters": {"number_of_cardiac_cycles": 1, "number_of_time_pts_per_cardiac_cycle": 2},
    "boundary_conditions": [
      {"bc_name": "INFLOW", "bc_type": "FLOW", "bc_values": {"Q": [1.0, 2.0], "t": [0.0, 1.0]}},
      {"bc_name": "OUT1", "bc_type": "RESISTANCE", "bc_values": {"R": 100.0, "Pd": 0.0}},
      {"bc_name": "OUT2", "bc_type": "RESISTANCE", "bc_values": {"R": 100.0, "Pd": 0.0}}],
    "vessels": [
      {"vessel_id": 0, "vessel_name": "v0", "boundary_conditions": {"inlet": "INFLOW"},
       "zero_d_element_values": {"R_poiseuille": 1.5, "C": 0.3, "L": 0.7, "stenosis_coefficient": 0.2}},
      {"vessel_id": 1, "vessel_name": "v1", "boundary_conditions": {"outlet": "OUT1"},
       "zero_d_element_values": {"R_poiseuille": 2.5, "C": 0.1, "L": 0.4, "stenosis_coefficient": 0.05}},
      {"vessel_id": 2, "vessel_name": "v2",
       "zero_d_element_values": {"R_poiseuille": 0.5, "C": 0.2, "L": 1.1, "stenosis_coefficient": 0.3}},
      {"vessel_id": 3, "vessel_name": "v3", "boundary_conditions": {"outlet": "OUT2"},
       "zero_d_element_values": {"R_poiseuille": 3.0, "C": 0.6, "L": 0.2, "stenosis_coefficient": 0.1}}],
    "junctions": [
      {"junction_name": "J0", "junction_type": "BloodVesselJunction", "inlet_vessels": [0],
       "outlet_vessels": [1, 2],
       "junction_values": {"R_poiseuille": [0.3, 0.6], "L": [0.2, 0.1], "stenosis_coefficient": [0.4, 0.7]}},
      {"junction_name": "J1", "junction_type": "NORMAL_JUNCTION", "inlet_vessels": [2],
       "outlet_vessels": [3]}]})");
  const io::LoadedModel m =
      io::load_model(doc, "network.json", {.merge_connections = false});  // J1's equations too
  const lpn::Model& model = *m.model;
  std::vector<int> elements;
  for (int i = 0; i < model.num_elements(); ++i)
    if (model.category(i) != lpn::Category::kBoundaryCondition) elements.push_back(i);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  app::Trajectories data;
  data.n_obs = 4;
  data.n_vars = model.num_variables();
  for (int k = 0; k < data.n_obs * data.n_vars; ++k) {
    const double v = u(rng);
    data.y.push_back(v + (v < 0 ? -0.2 : 0.2));
    data.ydot.push_back(u(rng));
  }
  for (bool scale_rows : {false, true})
    for (bool skip_c : {false, true}) {
      CAPTURE(scale_rows);
      CAPTURE(skip_c);
      std::vector<app::FreeParameter> free;
      for (int i : elements)
        for (int k = 0; k < model.element(i).num_parameters(); ++k)
          if (!(skip_c && model.category(i) == lpn::Category::kVessel && k == 1))
            free.push_back({i, k});
      const app::LpnLeastSquares problem(model, elements, free, model.default_parameters(), data,
                                         scale_rows, 1.0);
      const auto& pat = problem.jacobian_pattern();
      CHECK(pat.rows == data.n_obs * 13);  // 4 vessels × 2 + J0 3 + J1 2 equations
      CHECK(pat.cols == static_cast<int>(free.size()));
      std::vector<double> x = problem.initial_x(), r(pat.rows), J(pat.nnz());
      REQUIRE(problem.evaluate(x.data(), r.data(), J.data()));
      // Dense J from the pattern, then central differences column by column.
      std::vector<double> dense(static_cast<std::size_t>(pat.rows) * pat.cols, 0.0);
      for (int i = 0; i < pat.rows; ++i)
        for (int k = pat.row_start[i]; k < pat.row_start[i + 1]; ++k)
          dense[static_cast<std::size_t>(i) * pat.cols + pat.col[k]] = J[k];
      for (int j = 0; j < pat.cols; ++j) {
        const double h = 1e-6 * std::max(1.0, std::fabs(x[j]));
        std::vector<double> xp = x, xm = x, rp(pat.rows), rm(pat.rows);
        xp[j] += h;
        xm[j] -= h;
        REQUIRE(problem.evaluate(xp.data(), rp.data(), nullptr));
        REQUIRE(problem.evaluate(xm.data(), rm.data(), nullptr));
        for (int i = 0; i < pat.rows; ++i) {
          CAPTURE(i);
          CAPTURE(j);
          const double fd = (rp[i] - rm[i]) / (2 * h);
          CHECK(dense[static_cast<std::size_t>(i) * pat.cols + j] ==
                doctest::Approx(fd).epsilon(1e-7).scale(1.0));
        }
      }
      // Rows are observation-major: the residual of sample o starts at o·n_eq.
      if (!scale_rows) {
        const int v0 = 0;  // vessel v0 eq 0 at sample 1: P_in − P_out − (R + S|Q|)Q − L·Q̇_out
        const auto& vars = model.element(v0).variables();
        const double* y1 = data.y.data() + data.n_vars;
        const double* yd1 = data.ydot.data() + data.n_vars;
        const double Q = y1[vars[1]];
        const double expect =
            y1[vars[0]] - y1[vars[2]] - (1.5 + 0.2 * std::fabs(Q)) * Q - 0.7 * yd1[vars[3]];
        CHECK(r[13] == doctest::Approx(expect).epsilon(1e-14));
      }
    }
}
