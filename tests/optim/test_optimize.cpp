// `kessel optimize` against svZeroDCalibrator's answers: steadyFlow_calibration (exact answer
// R = 100, C = 1e-4, L = 1, S = 0) and the three VMR models (the peer's optimal models, and the
// forward simulation of the optimized model against that of the peer's), plus what kessel adds
// (accept/reject, scaling, bounds, held parameters, ẏ from a spline) on 0104_0001.
#include <doctest/doctest.h>

#include <cmath>
#include <string>

#include "app/optimize_command.hpp"
#include "io/input_error.hpp"
#include "io/memory_limit.hpp"
#include "io/svzerod_model.hpp"
#include "support.hpp"

namespace {

using namespace kessel;
using nlohmann::json;

json input_of(const std::string& name) {
  return test::read_case("vmr/input/" + name + "_calibrate_from_0d.json");
}
json reference_of(const std::string& name) {
  return test::read_case("vmr/reference/" + name + "_optimal_from_0d.json");
}

app::OptimizeOutcome optimize(const json& doc, const std::string& name = "input.json") {
  app::OptimizeOutcome out = app::optimize_document(doc, name);
  CAPTURE(out.summary.brief_report());
  REQUIRE(out.summary.usable());
  return out;
}

// The accuracy rule: R and L within 1e-6 relative (1e-9 absolute where the reference is ~0), C
// and S within 1e-6 of the largest reference value of their kind; junctions as the reference.
void check_parameters(const json& out, const json& ref, double rel = 1e-6) {
  REQUIRE(out.at("vessels").size() == ref.at("vessels").size());
  for (const char* key : {"R_poiseuille", "L", "C", "stenosis_coefficient"}) {
    CAPTURE(key);
    const auto x = test::vessel_values(out, key), r = test::vessel_values(ref, key);
    const bool relative = std::string(key) == "R_poiseuille" || std::string(key) == "L";
    const double scale = test::max_abs(r);
    for (std::size_t i = 0; i < r.size(); ++i) {
      CAPTURE(i);
      const double tol = relative ? std::max(rel * std::fabs(r[i]), 1e-9) : rel * scale;
      CHECK(std::fabs(x[i] - r[i]) <= tol);
    }
  }
  REQUIRE(out.at("junctions").size() == ref.at("junctions").size());
  for (std::size_t i = 0; i < ref.at("junctions").size(); ++i) {
    CAPTURE(i);
    const json& a = out["junctions"][i];
    const json& b = ref["junctions"][i];
    CHECK(a.at("junction_type") == b.at("junction_type"));
    CHECK(a.contains("junction_values") == b.contains("junction_values"));
    if (!b.contains("junction_values")) continue;
    for (const auto& [key, list] : b.at("junction_values").items()) {
      REQUIRE(a["junction_values"][key].size() == list.size());
      for (std::size_t k = 0; k < list.size(); ++k)
        CHECK(std::fabs(a["junction_values"][key][k].get<double>() - list[k].get<double>()) <=
              std::max(rel * std::fabs(list[k].get<double>()), 1e-9));
    }
  }
}

// Forward runs of both models, every stored value within 1e-6·(1 + |y_ref|).
void check_same_simulation(const json& optimized, const json& reference) {
  const io::LoadedModel a = io::load_model(optimized, "optimized.json");
  const io::LoadedModel b = io::load_model(reference, "reference.json");
  REQUIRE(a.model->variable_names() == b.model->variable_names());
  const io::StateRecorder sa = test::simulate(a), sb = test::simulate(b);
  REQUIRE(sa.size() == sb.size());
  double worst = 0.0;
  for (std::size_t k = 0; k < sb.ys.size(); ++k)
    worst = std::max(worst, std::fabs(sa.ys[k] - sb.ys[k]) / (1.0 + std::fabs(sb.ys[k])));
  MESSAGE("worst |y - y_ref| / (1 + |y_ref|) = " << worst);
  CHECK(worst <= 1e-6);
}

void check_vmr(const std::string& name, int peer_iterations) {
  const json input = input_of(name), ref = reference_of(name);
  const app::OptimizeOutcome out = optimize(input, name);
  CHECK(out.summary.termination == optim::Termination::kConverged);
  CHECK(out.summary.iterations == peer_iterations);  // the peer's count (peer_facts §12.6)
  check_parameters(out.output, ref);
  // A complete forward model: the calibrator's keys gone, the summary under its own key.
  for (const char* key : {"y", "dy", "calibration_parameters"}) CHECK(!out.output.contains(key));
  CHECK(out.output.at("simulation_parameters") == ref.at("simulation_parameters"));
  CHECK(out.output.at("boundary_conditions") == ref.at("boundary_conditions"));
  const json& summary = out.output.at(app::kOptimizationSummaryKey);
  CHECK(summary.at("termination") == "converged");
  CHECK(summary.at("iterations") == peer_iterations);
  CHECK(summary.at("final_cost").get<double>() < summary.at("initial_cost").get<double>());
  check_same_simulation(out.output, ref);
}

const json& vessel0(const json& out) { return out.at("vessels").at(0).at("zero_d_element_values"); }

}  // namespace

TEST_CASE("optimize: steadyFlow_calibration recovers R = 100, C = 1e-4, L = 1, S = 0") {
  const json doc = test::read_case("steadyFlow_calibration.json");
  for (const char* control : {"gradient_ratio", "accept_reject"}) {
    CAPTURE(control);
    json in = doc;
    in["calibration_parameters"]["step_control"] = control;
    const app::OptimizeOutcome out = optimize(in);
    const json& v = vessel0(out.output);
    CHECK(v.at("R_poiseuille").get<double>() == doctest::Approx(100.0).epsilon(1e-7));
    CHECK(v.at("C").get<double>() == doctest::Approx(1e-4).epsilon(1e-7));
    CHECK(v.at("L").get<double>() == doctest::Approx(1.0).epsilon(1e-7));
    CHECK(std::fabs(v.at("stenosis_coefficient").get<double>()) <= 1e-7);
    CHECK(out.summary.termination == optim::Termination::kConverged);
  }
  // With dy ≡ 0 the C and L columns are empty: the peer's LLT stops at C's pivot and keeps
  // C and L exactly (peer_facts §12.5).
  const app::OptimizeOutcome peer = optimize(doc);
  CHECK(peer.summary.eigen_llt_pivot_failures > 0);
  CHECK(vessel0(peer.output).at("C").get<double>() == 1e-4);
  CHECK(vessel0(peer.output).at("L").get<double>() == 1.0);
}

TEST_CASE("optimize: VMR 0104_0001 reproduces the peer's optimal model and its simulation") {
  check_vmr("0104_0001", 9);
}

TEST_CASE("optimize: VMR 0140_2001 reproduces the peer's optimal model and its simulation") {
  check_vmr("0140_2001", 8);
}

TEST_CASE("optimize: VMR 0080_0001 reproduces the peer's optimal model and its simulation") {
  check_vmr("0080_0001", 9);
}

TEST_CASE("optimize: robust variants reach the peer's optimum on 0104_0001") {
  const json input = input_of("0104_0001"), ref = reference_of("0104_0001");
  for (const bool columns : {false, true}) {
    CAPTURE(columns);
    json in = input;
    in["calibration_parameters"]["step_control"] = "accept_reject";
    in["calibration_parameters"]["column_scaling"] = columns;
    in["calibration_parameters"]["maximum_iterations"] = 100;
    const app::OptimizeOutcome out = optimize(in);
    CHECK(out.summary.termination == optim::Termination::kConverged);
    check_parameters(out.output, ref, 1e-6);  // the same objective, the same minimizer
    for (std::size_t k = 1; k < out.summary.history.size(); ++k)
      CHECK(out.summary.history[k].cost <= out.summary.history[k - 1].cost * (1.0 + 1e-12));
  }
  // Row scaling changes the objective: these data (end-of-step values of a 0D run) are not
  // exactly consistent, so the weighted optimum differs slightly from the peer's; both step
  // controls find the same weighted optimum.
  json in = input;
  in["calibration_parameters"]["row_scaling"] = true;
  const app::OptimizeOutcome rows = optimize(in);
  CHECK(rows.output[app::kOptimizationSummaryKey]["cost_definition"] ==
        "sum of squared row-scaled residuals");
  in["calibration_parameters"]["step_control"] = "accept_reject";
  in["calibration_parameters"]["column_scaling"] = true;
  in["calibration_parameters"]["maximum_iterations"] = 100;
  const app::OptimizeOutcome rows_robust = optimize(in);
  check_parameters(rows_robust.output, rows.output, 1e-6);
  const auto r = test::vessel_values(rows.output, "R_poiseuille");
  const auto r_ref = test::vessel_values(ref, "R_poiseuille");
  double worst = 0.0;
  for (std::size_t i = 0; i < r.size(); ++i)
    worst = std::max(worst, std::fabs(r[i] / r_ref[i] - 1));
  MESSAGE("row-scaled R vs the peer's: worst relative difference " << worst);
  CHECK(worst > 1e-4);
  CHECK(worst < 5e-2);
  for (const char* key : {"R_poiseuille", "L", "C"}) {
    CAPTURE(std::string(key));
    CHECK(test::r_squared(test::vessel_values(rows.output, key), test::vessel_values(ref, key)) >
          0.999);
  }
}

TEST_CASE("optimize: set_capacitance_to_zero holds C = 0 during the fit") {
  json in = input_of("0104_0001");
  const app::OptimizeOutcome free_c = optimize(in);
  in["calibration_parameters"]["set_capacitance_to_zero"] = true;
  const app::OptimizeOutcome zero_c = optimize(in);
  for (double c : test::vessel_values(zero_c.output, "C")) CHECK(c == 0.0);
  // 18 vessels × 4 + 7 junction outlets × 3 parameters, minus the 18 capacitances.
  CHECK(free_c.output[app::kOptimizationSummaryKey]["fitted_parameters"] == 93);
  CHECK(zero_c.output[app::kOptimizationSummaryKey]["fitted_parameters"] == 75);
  CHECK(zero_c.summary.final_cost > free_c.summary.final_cost);
  // svZeroDCalibrator fits C and then writes 0: its answer with C = 0 costs more than the
  // optimum with C held at 0. S of a parameter set = initial_cost of a run started there.
  json peer_style = free_c.output;
  for (auto& v : peer_style["vessels"]) v["zero_d_element_values"]["C"] = 0.0;
  peer_style["y"] = in["y"];
  peer_style["dy"] = in["dy"];
  peer_style["calibration_parameters"] = in["calibration_parameters"];
  peer_style["calibration_parameters"]["maximum_iterations"] = 1;
  const double peer_cost = app::optimize_document(peer_style, "peer.json").summary.initial_cost;
  MESSAGE("S(peer's answer, C := 0) = " << peer_cost
                                        << ", S(C held at 0) = " << zero_c.summary.final_cost);
  CHECK(zero_c.summary.final_cost < peer_cost);
}

TEST_CASE("optimize: calibrate, calibrate_stenosis_coefficient and nonnegative bounds") {
  const json input = input_of("0104_0001"), ref = reference_of("0104_0001");
  json in = input;
  in["calibration_parameters"]["calibrate"] = {"R_poiseuille"};
  app::OptimizeOutcome out = optimize(in);
  CHECK(out.output[app::kOptimizationSummaryKey]["fitted_parameters"] == 18 + 7);
  for (const char* held : {"C", "L", "stenosis_coefficient"})
    for (double x : test::vessel_values(out.output, held)) CHECK(x == 0.0);

  in = input;
  in["calibration_parameters"]["calibrate_stenosis_coefficient"] = false;
  out = optimize(in);
  CHECK(out.output[app::kOptimizationSummaryKey]["fitted_parameters"] == 93 - 18 - 7);
  for (double s : test::vessel_values(out.output, "stenosis_coefficient")) CHECK(s == 0.0);

  // The reference has negative stenosis coefficients; with S ≥ 0 they end on the bound.
  int negative = 0;
  for (double s : test::vessel_values(ref, "stenosis_coefficient")) negative += s < 0.0;
  REQUIRE(negative > 0);
  json free_input = input;
  free_input["calibration_parameters"]["nonnegative"] = json::array();
  const app::OptimizeOutcome unbounded = optimize(free_input);
  for (const char* control : {"gradient_ratio", "accept_reject"}) {
    CAPTURE(control);
    in = input;
    in["calibration_parameters"]["step_control"] = control;
    in["calibration_parameters"]["maximum_iterations"] = 100;
    in["calibration_parameters"]["nonnegative"] = {"C", "L", "stenosis_coefficient"};
    out = optimize(in);
    int on_bound = 0;
    for (double s : test::vessel_values(out.output, "stenosis_coefficient")) {
      CHECK(s >= 0.0);
      on_bound += s == 0.0;
    }
    CHECK(on_bound >= negative);
    CHECK(out.summary.final_cost >= unbounded.summary.final_cost);
    CHECK(out.summary.final_cost <= 1e-3 * out.summary.initial_cost);
  }
}

TEST_CASE("optimize: without dy, ẏ from a periodic spline of y recovers the parameters") {
  json in = input_of("0104_0001");
  const json ref = reference_of("0104_0001");
  in.erase("dy");
  const app::OptimizeOutcome out = optimize(in);
  CHECK(out.resampled);
  CHECK(out.samples == 100);
  CHECK(out.output[app::kOptimizationSummaryKey]["derivatives"] == "periodic cubic spline of y");
  // The spline's ẏ differs from the integrator's by O(h³): close, not identical.
  for (const char* key : {"R_poiseuille", "L"}) {
    CAPTURE(key);
    CHECK(test::r_squared(test::vessel_values(out.output, key), test::vessel_values(ref, key)) >
          0.999);
  }
  in["calibration_parameters"]["number_of_samples"] = 250;
  const app::OptimizeOutcome more = optimize(in);
  CHECK(more.samples == 250);
}

TEST_CASE("optimize: R, C and L stay physical by default, and the written model reads back") {
  // Pressures swapped: the flow runs against the pressure drop, so the unconstrained optimum
  // is R = −100 and the optimum with R ≥ 0 (a convex problem in R) is R = 0. (S held: with a
  // constant flow R·Q and S·Q² cannot be told apart.)
  json in = test::read_case("steadyFlow_calibration.json");
  for (const char* key : {"y", "dy"})
    std::swap(in[key]["pressure:INFLOW:branch0_seg0"], in[key]["pressure:branch0_seg0:OUT"]);
  in["calibration_parameters"]["step_control"] = "accept_reject";
  in["calibration_parameters"]["calibrate_stenosis_coefficient"] = false;
  in["simulation_parameters"] = {{"number_of_cardiac_cycles", 2}, {"number_of_time_pts_per_cardiac_cycle", 5}};
  const app::OptimizeOutcome physical = optimize(in);
  const json& v = vessel0(physical.output);
  CHECK(v.at("R_poiseuille").get<double>() == 0.0);
  CHECK(v.at("C").get<double>() >= 0.0);
  CHECK(v.at("L").get<double>() >= 0.0);
  CHECK(physical.output[app::kOptimizationSummaryKey]["options"]["nonnegative"] ==
        json::array({"C", "L", "R_poiseuille"}));
  CHECK_NOTHROW((void)io::load_model(physical.output, "optimized.json"));

  in["calibration_parameters"]["nonnegative"] = json::array();  // the peer's free fit
  const app::OptimizeOutcome free = optimize(in);
  CHECK(vessel0(free.output).at("R_poiseuille").get<double>() == doctest::Approx(-100.0).epsilon(1e-6));
  CHECK_THROWS_AS((void)io::load_model(free.output, "optimized.json"), io::InputError);
  bool warned = false;
  for (const auto& w : free.warnings) warned = warned || w.find("R_poiseuille values are negative") != std::string::npos;
  CHECK(warned);
}

TEST_CASE("optimize: a fit that would outgrow the memory is refused before it allocates, naming number_of_samples") {
  // 0080_0001 resampled at 10^6 points: y and ẏ of 860+ variables alone are 14 GB; with the
  // residuals and Jacobian rows well beyond 3/4 of a machine with less than 40 GB.
  if (io::usable_memory_bytes() > 40e9) {
    MESSAGE("this machine could hold it: not exercised");
    return;
  }
  json in = input_of("0080_0001");
  in.erase("dy");
  in["calibration_parameters"]["number_of_samples"] = 1000000;
  try {
    (void)app::optimize_document(in, "input.json");
    FAIL("a 10^6-sample fit of 0080_0001 was accepted");
  } catch (const io::InputError& e) {
    CHECK(e.json_path() == "calibration_parameters.number_of_samples");
    CHECK(std::string(e.what()).find("GiB") != std::string::npos);
  }
  in["calibration_parameters"]["number_of_samples"] = 1000;  // fits
  CHECK_NOTHROW((void)app::check_optimization_input(in, "input.json"));
}
