// svZeroDSolver's own test cases (../shared/cases/svzerod when present, else the copies in
// tests/data/svzerod): every pressure and flow value of the 28 core cases must match the peer's
// reference results within |y − y_ref| ≤ 1e-7·(1 + |y_ref|) (the peer's own acceptance rule).
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "../support/cli.hpp"
#include "io/csv_output.hpp"
#include "io/input_error.hpp"
#include "io/svzerod_model.hpp"
#include "lpn/elements/closed_loop_heart_pulmonary.hpp"
#include "lpn/periodic.hpp"
#include "lpn/workspace.hpp"

namespace {

using nlohmann::json;
namespace fs = std::filesystem;
using namespace kessel;
using test::cases_root;
using test::slurp;


std::vector<std::vector<std::string>> parse_csv(const std::string& text) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::string cell;
    std::istringstream ls(line);
    while (std::getline(ls, cell, ',')) cells.push_back(cell);
    if (!line.empty() && line.back() == ',') cells.emplace_back();
    rows.push_back(cells);
  }
  return rows;
}

std::string run_case(const fs::path& input) {
  const io::LoadedModel m = io::load_model_file(input.string());
  lpn::Workspace ws(*m.model);
  io::StateRecorder states(m.model->num_variables());
  const auto summary =
      lpn::simulate(*m.model, m.settings, m.model->default_parameters().data(), ws, states);
  REQUIRE_MESSAGE(summary.status == lpn::SolveStatus::kOk, summary.message());
  return io::format_csv(m, states);
}

// Compares kessel's CSV for one case with the pandas table of the peer's result.
void check_case(const std::string& name, double tolerance = 1e-7) {
  const fs::path root = cases_root();
  const std::string text = run_case(root / (name + ".json"));
  const json ref = io::read_json_file((root / "results" / ("result_" + name + ".json")).string());
  const auto rows = parse_csv(text);
  REQUIRE(rows.size() >= 2);
  const auto& header = rows[0];
  const std::size_t n = ref.at("name").size();
  REQUIRE(rows.size() - 1 == n);
  for (const auto& col : header) REQUIRE_MESSAGE(ref.contains(col), "column " << col);
  double worst = 0.0;
  for (std::size_t i = 0; i < n; ++i) {
    const std::string key = std::to_string(i);
    const auto& row = rows[i + 1];
    REQUIRE(row.size() == header.size());
    CHECK(row[0] == ref["name"][key].get<std::string>());
    if (ref["time"][key].is_null()) {
      CHECK(row[1].empty());
    } else {
      // The reference tables keep 10 decimals.
      CHECK(std::fabs(std::stod(row[1]) - ref["time"][key].get<double>()) <= 1e-9);
    }
    for (std::size_t c = 2; c < header.size(); ++c) {
      const double y = std::stod(row[c]), y_ref = ref[header[c]][key].get<double>();
      const double err = std::fabs(y - y_ref) / (1.0 + std::fabs(y_ref));
      worst = std::max(worst, err);
      if (err > tolerance)
        FAIL_CHECK(name << " row " << i << " " << header[c] << ": " << y << " vs " << y_ref);
    }
  }
  MESSAGE(name << ": worst scaled error " << worst);
}

}  // namespace

#define PEER_CASE(name) \
  TEST_CASE("peer case " #name) { check_case(#name); }

PEER_CASE(pulsatileFlow_CRL)
PEER_CASE(pulsatileFlow_CStenosis_steadyPressure)
PEER_CASE(pulsatileFlow_CStenosis_steadyPressure_definedPeriod)
PEER_CASE(pulsatileFlow_R_RCR)
PEER_CASE(pulsatileFlow_R_RCR_derivative)
PEER_CASE(pulsatileFlow_R_RCR_derivative_variable)
PEER_CASE(pulsatileFlow_R_RCR_mean)
PEER_CASE(pulsatileFlow_R_RCR_mean_derivative)
PEER_CASE(pulsatileFlow_R_RCR_mean_derivative_variable)
PEER_CASE(pulsatileFlow_R_RCR_mean_variable)
PEER_CASE(pulsatileFlow_R_RCR_variable)
PEER_CASE(pulsatileFlow_R_coronary)
PEER_CASE(pulsatileFlow_R_coronary_cycle_error)
PEER_CASE(pulsatileFlow_R_coronary_varres)
PEER_CASE(pulsatileFlow_bifurcationR_RCR_cycle_error)
PEER_CASE(steadyFlow_RC_R)
PEER_CASE(steadyFlow_RLC_R)
PEER_CASE(steadyFlow_RL_R)
PEER_CASE(steadyFlow_R_R)
PEER_CASE(steadyFlow_R_RCR)
PEER_CASE(steadyFlow_R_coronary)
PEER_CASE(steadyFlow_R_steadyPressure)
PEER_CASE(steadyFlow_bifurcationR_R1)
PEER_CASE(steadyFlow_bifurcationR_R1_blockNames)
PEER_CASE(steadyFlow_bifurcationR_R2)
PEER_CASE(steadyFlow_blood_vessel_junction)
PEER_CASE(steadyFlow_confluenceR_R)
PEER_CASE(steadyFlow_stenosis_R)

// Valves, chambers and closed loops of the manifest's heart list.
PEER_CASE(valve_tanh)
PEER_CASE(chamber_elastance_inductor)
PEER_CASE(piecewise_Chamber_and_Valve)
PEER_CASE(closed_loop_two_hill)
PEER_CASE(closedLoopHeart_singleVessel_decomposed)
PEER_CASE(chamber_sphere)
PEER_CASE(closedLoopHeart_singleVessel)
PEER_CASE(closedLoopHeart_withCoronaries)
PEER_CASE(coupledBlock_closedLoopHeart_singleVessel)
// With four FLOW conditions driving the hard-valved heart for 100 beats, the valves' opening
// steps, and with them the states, depend on the round-off of each Newton solve: the peer built
// with Debian 12's compiler (scripts/build_peer.sh) misses its own reference by 0.037·(1 + |y|)
// (Q_LA), kessel by 0.086 (Q_LV). The
// peer's test suite compares this case at 0.2; so does this test.
TEST_CASE("peer case coupledBlock_closedLoopHeart_withCoronaries (at the peer's tolerance 0.2)") {
  check_case("coupledBlock_closedLoopHeart_withCoronaries", 0.2);
}

TEST_CASE("every core case of the manifest has a test") {
  const json manifest = io::read_json_file((cases_root() / "manifest.json").string());
  CHECK(manifest.at("core").size() == 28);
}

TEST_CASE("must_fail inputs are refused naming both conflicting periods") {
  const fs::path root = cases_root();
  struct Expect {
    const char* file;
    const char* a;
    const char* b;
  };
  for (const Expect& e : {Expect{"pulsatileFlow_R_RCR_mismatchPeriod.json", "1.2", "period 1"},
                          Expect{"closedLoopHeart_singleVessel_mistmatchPeriod.json", "0.67",
                                 "1.0169"}}) {
    CAPTURE(e.file);
    try {
      io::load_model_file((root / e.file).string());
      FAIL("accepted");
    } catch (const io::InputError& err) {
      const std::string what = err.what();
      CHECK(what.find("inconsistent cardiac periods") != std::string::npos);
      CHECK(what.find(e.a) != std::string::npos);
      CHECK(what.find(e.b) != std::string::npos);
      CHECK(what.find(e.file) != std::string::npos);
    }
  }
}

// The calibrator's answers are complete forward models: they must run, and their periodic
// solution must conserve mass: mean inflow = Σ mean outflow over the last cycle.
TEST_CASE("VMR optimized models run as forward models and conserve mass") {
  for (const char* name : {"0104_0001", "0140_2001", "0080_0001"}) {
    CAPTURE(name);
    const fs::path file = cases_root() / "vmr" / "reference" / (std::string(name) + "_optimal_from_0d.json");
    const io::LoadedModel m = io::load_model_file(file.string());
    lpn::Workspace ws(*m.model);
    io::StateRecorder states(m.model->num_variables());
    const auto summary =
        lpn::simulate(*m.model, m.settings, m.model->default_parameters().data(), ws, states);
    REQUIRE_MESSAGE(summary.status == lpn::SolveStatus::kOk, summary.message());
    REQUIRE(states.size() == m.settings.number_of_time_pts_per_cardiac_cycle);
    // Flows through nodes that touch a boundary condition: inlet positive, outlets negative.
    double in = 0.0, out = 0.0, scale = 0.0;
    for (int node = 0; node < static_cast<int>(m.model->node_names().size()); ++node) {
      const int up = m.model->node_upstream(node), down = m.model->node_downstream(node);
      const bool inlet = m.model->category(up) == lpn::Category::kBoundaryCondition;
      const bool outlet = m.model->category(down) == lpn::Category::kBoundaryCondition;
      if (!inlet && !outlet) continue;
      double mean = 0.0;  // trapezoid over the stored cycle
      for (int k = 1; k < states.size(); ++k)
        mean += 0.5 * (states.y(k)[m.model->node_flow(node)] + states.y(k - 1)[m.model->node_flow(node)]);
      mean /= states.size() - 1;
      (inlet ? in : out) += mean;
      scale = std::max(scale, std::fabs(mean));
    }
    CHECK(std::fabs(in - out) <= 1e-3 * scale);
  }
}

namespace {

// Blood held in the model at state y: the chambers' V_c plus each vessel's C times its
// capacitor's pressure (BloodVessel: P_in − R·Q_in without stenosis; BloodVesselCRL: P_in); of
// a closed-loop coronary Ca·P_a + V_im; of a ClosedLoopHeartAndPulmonary its four volumes and
// Cpa·P_out, plus Cp·P_pul if `pulmonary`
// (its header: the peer's equations keep no blood in the pulmonary compliance).
double blood_volume(const io::LoadedModel& m, const double* y, bool pulmonary = false) {
  const lpn::Model& model = *m.model;
  const double* p = model.default_parameters().data();
  double v = 0.0;
  for (int i = 0; i < model.num_elements(); ++i) {
    const lpn::Element& e = model.element(i);
    const auto& vars = e.variables();
    const double* pe = p + e.first_parameter();
    const std::string type = e.type();
    if (model.category(i) == lpn::Category::kChamber) v += y[vars[4]];
    if (type == "BloodVessel") v += pe[1] * (y[vars[0]] - pe[0] * y[vars[1]]);
    if (type == "BloodVesselCRL") v += pe[1] * y[vars[0]];
    if (type == "ClosedLoopRCR") v += pe[1] * y[vars[4]];
    if (type.starts_with("ClosedLoopCoronary"))  // Ca·(P_in − Ra·Q_in) + V_im
      v += pe[3] * (y[vars[0]] - pe[0] * y[vars[1]]) + y[vars[4]];
    if (type == "ClosedLoopHeartAndPulmonary") {
      using H = lpn::ClosedLoopHeartPulmonary;
      v += y[vars[H::kVra]] + y[vars[H::kVrv]] + y[vars[H::kVla]] + y[vars[H::kVlv]];
      v += pe[H::kCpa] * y[vars[H::kPout]] + (pulmonary ? pe[H::kCp] * y[vars[H::kPpul]] : 0.0);
    }
  }
  return v;
}

}  // namespace

// svZeroDSolver's pressure_all also sets ClosedLoopRCR's P_c, and its cycle-to-cycle rule checks
// the vessel capped by a closed-loop outlet (the peer, run on this file, takes 8 cycles).
TEST_CASE(
    "the monolithic heart: pressure_all sets P_c, and the cycle-to-cycle rule runs the peer's 8 "
    "cycles") {
  json doc = io::read_json_file((cases_root() / "closedLoopHeart_singleVessel.json").string());
  doc["initial_condition"]["pressure_all"] = 7.5;
  const io::LoadedModel a = io::load_model(doc, "heart.json");
  CHECK(a.settings.initial_y[static_cast<std::size_t>(a.model->variable_index("P_c:RCR_aorta"))] ==
        7.5);
  CHECK(a.settings.initial_y[static_cast<std::size_t>(a.model->variable_index("P_pul:CLH"))] ==
        8.0);  // its own key
  doc = io::read_json_file((cases_root() / "closedLoopHeart_singleVessel.json").string());
  doc["simulation_parameters"]["use_cycle_to_cycle_error"] = true;
  doc["simulation_parameters"]["sim_cycle_to_cycle_percent_error"] = 0.01;
  doc["simulation_parameters"]["number_of_cardiac_cycles"] = 2;
  const io::LoadedModel m = io::load_model(doc, "heart.json");
  lpn::Workspace ws(*m.model);
  io::StateRecorder states(m.model->num_variables());
  const auto summary =
      lpn::simulate(*m.model, m.settings, m.model->default_parameters().data(), ws, states);
  REQUIRE(summary.status == lpn::SolveStatus::kOk);
  CHECK(summary.cycles == 8);
}

// A calibration writes its answer where the file keeps each block's values: the heart's in its
// closed_loop_blocks entry, a coupling block's in its own values. The model read back has them.
TEST_CASE("set_block_value writes the closed-loop heart's and a coupling block's parameters") {
  json doc = io::read_json_file(
      (cases_root() / "coupledBlock_closedLoopHeart_singleVessel.json").string());
  io::set_block_value(doc, "CLH", "Elv_s", 2.5, "c.json");
  io::set_block_value(doc, "RCR_aorta", "Rd", 1.25, "c.json");
  CHECK(doc["closed_loop_blocks"][0]["parameters"]["Elv_s"] == 2.5);
  const io::LoadedModel m = io::load_model(doc, "c.json");
  const auto& names = m.model->parameter_names();
  auto value = [&](const char* name) {
    const auto k =
        static_cast<std::size_t>(std::find(names.begin(), names.end(), name) - names.begin());
    REQUIRE(k < names.size());
    return m.model->default_parameters()[k];
  };
  CHECK(value("CLH.Elv_s") == 2.5);
  CHECK(value("RCR_aorta.Rd") == 1.25);
  json flow = doc;
  flow["external_solver_coupling_blocks"][0]["values"] = {{"Q", 3.0}};
  io::set_block_value(flow, "external_inlet", "Q", 4.0, "c.json");
  CHECK(flow["external_solver_coupling_blocks"][0]["values"]["Q"] == 4.0);
}

TEST_CASE("closed loops through chambers conserve their blood volume at every output step") {
  for (const std::string name :
       {"piecewise_Chamber_and_Valve", "closed_loop_two_hill", "closedLoopHeart_singleVessel",
        "closedLoopHeart_withCoronaries"}) {
    CAPTURE(name);
    const io::LoadedModel m =
        io::load_model_file((cases_root() / (std::string(name) + ".json")).string());
    lpn::Workspace ws(*m.model);
    io::StateRecorder states(m.model->num_variables());
    const auto summary =
        lpn::simulate(*m.model, m.settings, m.model->default_parameters().data(), ws, states);
    REQUIRE(summary.status == lpn::SolveStatus::kOk);
    const double v0 = blood_volume(m, m.settings.initial_y.data());
    REQUIRE(v0 > 0.0);
    double worst = 0.0;
    for (int k = 0; k < states.size(); ++k)
      worst = std::max(worst, std::fabs(blood_volume(m, states.y(k)) - v0) / v0);
    MESSAGE(name << ": largest relative volume change " << worst << " over " << summary.cycles
                 << " cycles");
    CHECK(worst < 1e-9);
    if (!name.starts_with("closedLoopHeart")) continue;
    double with_cp = 0.0;  // the pulmonary compliance's blood comes and goes
    const double w0 = blood_volume(m, m.settings.initial_y.data(), true);
    for (int k = 0; k < states.size(); ++k)
      with_cp = std::max(with_cp, std::fabs(blood_volume(m, states.y(k), true) - w0) / w0);
    MESSAGE("with Cp·P_pul: largest relative change " << with_cp);
    CHECK(with_cp > 1e-3);
  }
}

// The decomposed heart's valves switch within ~1e-4 mmHg (Steepness 1e4/mmHg): cycling it to its
// periodic state at LV Emax·e^0.5, Newton from the predictor cycles between two iterates at
// t = 0.75 s and the run failed. The step is taken as two half steps; a half step that left a
// mass balance unsolved, or a step counted twice, would show here.
TEST_CASE("a step where Newton cycles at a steep valve is taken as two half steps, conserving the blood volume") {
  const io::LoadedModel m = io::load_model_file((cases_root() / "closedLoopHeart_singleVessel_decomposed.json").string());
  const auto& names = m.model->parameter_names();
  const auto emax = static_cast<std::size_t>(std::find(names.begin(), names.end(), "LV.Emax") - names.begin());
  REQUIRE(emax < names.size());
  std::vector<double> p = m.model->default_parameters();
  p[emax] *= std::exp(0.5);
  const std::vector<lpn::Observable> obs{{m.model->variable_index("Vc:LV"), lpn::Statistic::kMax, 0.0}};
  lpn::PeriodicOptions plain;
  plain.tolerance = 1e-11;
  plain.shooting = false;
  lpn::Workspace ws(*m.model);
  double v_max = 0.0;
  const auto summary = lpn::simulate_periodic(*m.model, m.settings, p.data(), plain, obs, ws, &v_max);
  REQUIRE_MESSAGE(summary.simulation.status == lpn::SolveStatus::kOk, summary.simulation.message());
  CHECK(ws.counters.halved_steps > 0);
  const int steps = m.settings.number_of_time_pts_per_cardiac_cycle - 1;
  CHECK(ws.counters.steps == static_cast<long>(summary.cycles) * steps);
  const double v0 = blood_volume(m, m.settings.initial_y.data()), v_end = blood_volume(m, ws.y.data());
  MESSAGE(summary.cycles << " cycles, " << ws.counters.halved_steps << " halved steps, relative volume change "
                         << std::fabs(v_end - v0) / v0);
  CHECK(std::fabs(v_end - v0) <= 1e-9 * v0);
}
