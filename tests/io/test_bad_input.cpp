// Bad input: every kind of invalid svZeroDSolver file is refused with an InputError
// whose json_path() and problem() name the offending value, and end to end `kessel simulate`
// prints exactly one line naming the file, the JSON path and the problem, exits with 2, does
// not crash and leaves no output file. Inputs are generated from a small valid model by editing
// its nlohmann::json (or, for text-level errors, written as text).
#include <doctest/doctest.h>

#include "../support/cli.hpp"
#include <unistd.h>

#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <initializer_list>
#include <limits>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <tuple>

#include "app/cli.hpp"
#include "io/input_error.hpp"
#include "io/svzerod_model.hpp"

namespace {

using nlohmann::json;
namespace fs = std::filesystem;
using namespace kessel;
using test::cases_root;
using test::slurp;


// FLOW → V0 → J0 (NORMAL_JUNCTION) → V1 → RCR OUT1
//                                   → V2 → RESISTANCE OUT2
json good_model() {
  return json::parse(R"({
    "simulation_parameters": {"number_of_cardiac_cycles": 2,
                              "number_of_time_pts_per_cardiac_cycle": 11},
    "boundary_conditions": [
      {"bc_name": "INFLOW", "bc_type": "FLOW",
       "bc_values": {"Q": [5.0, 7.0, 5.0], "t": [0.0, 0.5, 1.0]}},
      {"bc_name": "OUT1", "bc_type": "RCR",
       "bc_values": {"Rp": 100.0, "C": 1e-4, "Rd": 1000.0, "Pd": 0.0}},
      {"bc_name": "OUT2", "bc_type": "RESISTANCE", "bc_values": {"R": 500.0, "Pd": 10.0}}
    ],
    "vessels": [
      {"vessel_id": 0, "vessel_name": "V0", "boundary_conditions": {"inlet": "INFLOW"},
       "zero_d_element_type": "BloodVessel",
       "zero_d_element_values": {"R_poiseuille": 10.0, "C": 1e-5, "L": 0.5}},
      {"vessel_id": 1, "vessel_name": "V1", "boundary_conditions": {"outlet": "OUT1"},
       "zero_d_element_values": {"R_poiseuille": 20.0}},
      {"vessel_id": 2, "vessel_name": "V2", "boundary_conditions": {"outlet": "OUT2"},
       "zero_d_element_values": {"R_poiseuille": 30.0, "stenosis_coefficient": 0.1}}
    ],
    "junctions": [
      {"junction_name": "J0", "junction_type": "NORMAL_JUNCTION",
       "inlet_vessels": [0], "outlet_vessels": [1, 2]}
    ]
  })");
}

// The same network with a BloodVesselJunction (per-outlet R, L, stenosis lists).
json good_bvj_model() {
  json doc = good_model();
  doc["junctions"][0]["junction_type"] = "BloodVesselJunction";
  doc["junctions"][0]["junction_values"] = {
      {"R_poiseuille", {1.0, 2.0}}, {"L", {0.1, 0.2}}, {"stenosis_coefficient", {0.0, 0.0}}};
  return doc;
}

std::optional<io::InputError> load_error(const json& doc) {
  try {
    io::load_model(doc, "model.json");
  } catch (const io::InputError& e) {
    return e;
  }
  return std::nullopt;
}


bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// A scratch directory per test process, removed at the end.
struct Scratch {
  explicit Scratch(const std::string& tag)
      : dir(fs::temp_directory_path() /
            ("kessel_test_" + tag + "_" + std::to_string(::getpid()))) {
    fs::create_directories(dir);
  }
  ~Scratch() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
  fs::path dir;
};

struct CliResult {
  int exit_code = -1;  // -1: did not exit normally (crash, signal)
  std::string err;
  bool output_exists = false;
};

// Runs `kessel simulate <stem>.json <stem>.csv` on the text, stderr captured.
CliResult run_cli(const std::string& text, const std::string& stem) {
  static const Scratch scratch("bad_input");
  const fs::path in = scratch.dir / (stem + ".json"), out = scratch.dir / (stem + ".csv"),
                 err = scratch.dir / (stem + ".err");
  std::ofstream(in, std::ios::binary) << text;
  fs::remove(out);
  const std::string cmd = std::string("'") + KESSEL_BINARY + "' simulate '" + in.string() +
                          "' '" + out.string() + "' >/dev/null 2>'" + err.string() + "'";
  const int status = std::system(cmd.c_str());
  CliResult r;
  if (status != -1 && WIFEXITED(status)) r.exit_code = WEXITSTATUS(status);
  r.err = slurp(err);
  r.output_exists = fs::exists(out) || kessel::test::temporary_left(out);
  return r;
}

// The CLI contract for bad input: exit 2, one line naming file, path and problem, no output.
void check_cli_refuses(const std::string& text, const std::string& stem,
                       const std::string& json_path, std::initializer_list<std::string> problem) {
  const CliResult r = run_cli(text, stem);
  INFO("stderr: " << r.err);
  CHECK(r.exit_code == app::kExitBadInput);
  CHECK_FALSE(r.output_exists);
  REQUIRE_FALSE(r.err.empty());
  CHECK(r.err.back() == '\n');
  CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
  CHECK(contains(r.err, "kessel: "));
  CHECK(contains(r.err, stem + ".json"));
  if (!json_path.empty()) CHECK(contains(r.err, ": " + json_path + ": "));
  for (const auto& p : problem) CHECK(contains(r.err, p));
}

// Library and CLI on one edited model: the InputError's path is exactly json_path and its
// problem contains every string of `problem`.
void check_refused(const json& doc, const std::string& stem, const std::string& json_path,
                   std::initializer_list<std::string> problem) {
  CAPTURE(stem);
  const auto e = load_error(doc);
  REQUIRE_MESSAGE(e.has_value(), "accepted: " << doc.dump());
  CHECK(e->file() == "model.json");
  CHECK(e->json_path() == json_path);
  for (const auto& p : problem) {
    INFO("problem: " << e->problem());
    CHECK(contains(e->problem(), p));
  }
  check_cli_refuses(doc.dump(2), stem, json_path, problem);
}

json edited(const std::function<void(json&)>& edit, json doc = good_model()) {
  edit(doc);
  return doc;
}

// A boundary_conditions entry.
json bc_entry(const std::string& name, const std::string& type, json values) {
  return {{"bc_name", name}, {"bc_type", type}, {"bc_values", std::move(values)}};
}

// A resistive vessel with the given boundary_conditions object.
json vessel_entry(int id, const std::string& name, json bcs = json::object()) {
  return {{"vessel_id", id}, {"vessel_name", name}, {"boundary_conditions", std::move(bcs)},
          {"zero_d_element_values", {{"R_poiseuille", 10.0}}}};
}

// good_model()'s junction J0, listing its ports by block name.
void list_ports_by_name(json& d) {
  json& j = d["junctions"][0];
  j.erase("inlet_vessels");
  j.erase("outlet_vessels");
  j["inlet_blocks"] = {"V0"};
  j["outlet_blocks"] = {"V1", "V2"};
}

// good_model() with V2 ending in a second junction J1 instead of OUT2.
json with_second_junction(json j1_inlets, json j1_outlets) {
  json d = good_model();
  d["boundary_conditions"].erase(2);
  d["vessels"][2].erase("boundary_conditions");
  d["junctions"].push_back({{"junction_name", "J1"}, {"junction_type", "NORMAL_JUNCTION"},
                            {"inlet_vessels", std::move(j1_inlets)},
                            {"outlet_vessels", std::move(j1_outlets)}});
  return d;
}

}  // namespace

TEST_CASE("bad input: an unknown simulation parameter is a warning naming it, the peer's descriptive ones are not") {
  json doc = good_model();
  doc["simulation_parameters"]["output_all_cycle"] = true;  // a typo of output_all_cycles
  doc["simulation_parameters"]["model_name"] = "test";
  doc["simulation_parameters"]["density"] = 1.06;
  const io::LoadedModel m = io::load_model(doc, "model.json");
  REQUIRE(m.warnings.size() == 1);
  CHECK(contains(m.warnings[0], "model.json: simulation_parameters.output_all_cycle: not a simulation parameter"));
  const CliResult r = run_cli(doc.dump(), "typo");
  CHECK(r.exit_code == app::kExitOk);
  CHECK(contains(r.err, "output_all_cycle"));
}

TEST_CASE("bad input: the base models are valid (so each refusal below is due to its edit)") {
  for (const json& doc : {good_model(), good_bvj_model()}) {
    const io::LoadedModel m = io::load_model(doc, "model.json");
    CHECK(m.warnings.empty());
    CHECK(m.model->num_elements() == 7);
    const CliResult r = run_cli(doc.dump(), "good");
    INFO("stderr: " << r.err);
    CHECK(r.exit_code == app::kExitOk);
    CHECK(r.err.empty());
    CHECK(r.output_exists);
  }
}

TEST_CASE("bad input: malformed JSON, empty file, missing file, non-object top level") {
  const std::string text = good_model().dump(2);
  SUBCASE("syntax error inside a value: path of the value, line and column") {
    std::string bad = text;
    const auto at = bad.find("\"Rp\": 100.0");
    REQUIRE(at != std::string::npos);
    bad.replace(at, 11, "\"Rp\": tru");
    check_cli_refuses(bad, "syntax", "boundary_conditions[1].bc_values.Rp",
                      {"malformed JSON", "line"});
  }
  SUBCASE("truncated file") {
    check_cli_refuses(text.substr(0, text.size() / 2), "truncated", "",
                      {"malformed JSON", "unexpected end of input"});
  }
  SUBCASE("empty file") { check_cli_refuses("", "empty", "", {"malformed JSON"}); }
  SUBCASE("NaN is not JSON") {
    std::string bad = text;
    const auto at = bad.find("10.0");
    bad.replace(at, 4, "NaN");
    check_cli_refuses(bad, "nan", "", {"malformed JSON"});
  }
  SUBCASE("library: read_json_file names the file") {
    const fs::path p = fs::temp_directory_path() / ("kessel_truncated_" + std::to_string(::getpid()) + ".json");
    std::ofstream(p) << "{\"simulation_parameters\": {\"number_of_cardiac_cycles\": 2,, }}";
    try {
      io::load_model_file(p.string());
      FAIL("accepted");
    } catch (const io::InputError& e) {
      CHECK(e.file() == p.string());
      CHECK(e.json_path() == "simulation_parameters");
      CHECK(contains(e.problem(), "malformed JSON"));
      CHECK(contains(e.problem(), "line 1"));
    }
    fs::remove(p);
  }
  SUBCASE("missing input file") {
    const std::string missing = "/nonexistent/kessel/model.json";
    try {
      io::load_model_file(missing);
      FAIL("accepted");
    } catch (const io::InputError& e) {
      CHECK(e.file() == missing);
      CHECK(contains(e.problem(), "cannot open"));
    }
    const std::string cmd = std::string("'") + KESSEL_BINARY + "' simulate " + missing +
                            " /nonexistent/out.csv 2>/dev/null";
    const int status = std::system(cmd.c_str());
    CHECK(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == app::kExitBadInput);
  }
  SUBCASE("top level is not an object") {
    check_cli_refuses("[1, 2, 3]", "array_top", "", {"top level must be a JSON object"});
  }
}

TEST_CASE("bad input: missing required fields") {
  check_refused(edited([](json& d) { d["simulation_parameters"].erase("number_of_cardiac_cycles"); }),
                "no_cycles", "simulation_parameters", {"number_of_cardiac_cycles", "missing"});
  check_refused(edited([](json& d) {
                  d["simulation_parameters"].erase("number_of_time_pts_per_cardiac_cycle");
                }),
                "no_points", "simulation_parameters", {"number_of_time_pts_per_cardiac_cycle"});
  check_refused(edited([](json& d) { d.erase("simulation_parameters"); }), "no_sim", "",
                {"simulation_parameters"});
  check_refused(edited([](json& d) { d.erase("boundary_conditions"); }), "no_bcs", "",
                {"boundary_conditions"});
  check_refused(edited([](json& d) { d["vessels"][1].erase("vessel_name"); }), "no_vessel_name",
                "vessels[1]", {"vessel_name", "missing"});
  check_refused(edited([](json& d) { d["vessels"][0].erase("zero_d_element_values"); }),
                "no_values", "vessels[0]", {"zero_d_element_values"});
  check_refused(edited([](json& d) { d["vessels"][2]["zero_d_element_values"].erase("R_poiseuille"); }),
                "no_R", "vessels[2].zero_d_element_values", {"R_poiseuille", "missing"});
  check_refused(edited([](json& d) { d["boundary_conditions"][1]["bc_values"].erase("Rd"); }),
                "no_Rd", "boundary_conditions[1].bc_values", {"'Rd'"});
  check_refused(edited([](json& d) { d["boundary_conditions"][2]["bc_values"].erase("Pd"); }),
                "no_Pd", "boundary_conditions[2].bc_values", {"'Pd'"});
  check_refused(edited([](json& d) { d["boundary_conditions"][0]["bc_values"].erase("t"); }),
                "no_t", "boundary_conditions[0].bc_values", {"'t'"});
  check_refused(edited([](json& d) { d["boundary_conditions"][1].erase("bc_type"); }), "no_bc_type",
                "boundary_conditions[1]", {"bc_type"});
  check_refused(edited([](json& d) { d["junctions"][0].erase("junction_type"); }),
                "no_junction_type", "junctions[0]", {"junction_type"});
  check_refused(edited([](json& d) { d["junctions"][0].erase("outlet_vessels"); }),
                "no_outlets", "junctions[0]", {"outlet_vessels"});
  check_refused(edited([](json& d) { d["junctions"][0]["junction_values"].erase("R_poiseuille"); },
                       good_bvj_model()),
                "no_bvj_R", "junctions[0].junction_values", {"R_poiseuille"});
}

TEST_CASE("bad input: unknown block, BC and junction types") {
  check_refused(edited([](json& d) { d["boundary_conditions"][1]["bc_type"] = "WINDKESSEL"; }),
                "unknown_bc", "boundary_conditions[1].bc_type",
                {"unknown block type 'WINDKESSEL'", "RCR", "RESISTANCE"});
  check_refused(edited([](json& d) { d["vessels"][0]["zero_d_element_type"] = "Pipe"; }),
                "unknown_vessel", "vessels[0].zero_d_element_type",
                {"unknown block type 'Pipe'", "BloodVessel"});
  // A type of another category is unknown here too.
  check_refused(edited([](json& d) { d["vessels"][0]["zero_d_element_type"] = "RCR"; }),
                "bc_as_vessel", "vessels[0].zero_d_element_type", {"unknown block type 'RCR'"});
  check_refused(edited([](json& d) { d["junctions"][0]["junction_type"] = "T_JUNCTION"; }),
                "unknown_junction", "junctions[0].junction_type",
                {"unknown block type 'T_JUNCTION'", "NORMAL_JUNCTION", "resistive_junction"});
}

// PRESSURE INLET → valve0 (ValveTanh) → ventricle (ChamberElastanceInductor, half_cosine)
//                → valve1 (PiecewiseValve) → V0 → RESISTANCE OUT
json heart_model() {
  return json::parse(R"({
    "simulation_parameters": {"number_of_cardiac_cycles": 2,
                              "number_of_time_pts_per_cardiac_cycle": 11, "cardiac_period": 1.0},
    "boundary_conditions": [
      {"bc_name": "INLET", "bc_type": "PRESSURE", "bc_values": {"P": 10.0}},
      {"bc_name": "OUT", "bc_type": "RESISTANCE", "bc_values": {"R": 1000.0, "Pd": 5.0}}
    ],
    "vessels": [
      {"vessel_id": 0, "vessel_name": "V0", "boundary_conditions": {"outlet": "OUT"},
       "zero_d_element_values": {"R_poiseuille": 100.0, "C": 1e-4}}
    ],
    "valves": [
      {"type": "ValveTanh", "name": "valve0",
       "params": {"Rmax": 1e5, "Rmin": 100.0, "Steepness": 100.0,
                  "upstream_block": "INLET", "downstream_block": "ventricle"}},
      {"type": "PiecewiseValve", "name": "valve1",
       "params": {"Rmax": 1e5, "Rmin": 100.0,
                  "upstream_block": "ventricle", "downstream_block": "V0"}}
    ],
    "chambers": [
      {"type": "ChamberElastanceInductor", "name": "ventricle",
       "values": {"Emax": 1.0, "Emin": 0.1, "Vrd": 26.0, "Vrs": 18.0, "Impedance": 1e-3},
       "activation_function": {"type": "half_cosine", "t_active": 0.2, "t_twitch": 0.3}}
    ],
    "initial_condition": {"Vc:ventricle": 96.0}
  })");
}

TEST_CASE("bad input: valves and chambers name the section, the block and the field") {
  REQUIRE_FALSE(load_error(heart_model()).has_value());
  auto heart = [](const std::function<void(json&)>& edit) { return edited(edit, heart_model()); };
  check_refused(heart([](json& d) { d["valves"][0]["type"] = "Diode"; }), "valve_type",
                "valves[0].type", {"unknown block type 'Diode'", "PiecewiseValve", "ValveTanh"});
  check_refused(heart([](json& d) { d["valves"][0].erase("params"); }), "valve_no_params",
                "valves[0]", {"params"});
  check_refused(heart([](json& d) { d["valves"][0]["params"].erase("upstream_block"); }),
                "valve_no_up", "valves[0].params", {"upstream_block"});
  check_refused(heart([](json& d) { d["valves"][1]["params"]["downstream_block"] = "NOPE"; }),
                "valve_nowhere", "valves[1].params.downstream_block", {"no block named 'NOPE'"});
  check_refused(heart([](json& d) { d["valves"][0]["params"]["Rmax"] = -1.0; }), "valve_neg",
                "valves[0].params.Rmax", {">= 0"});
  check_refused(heart([](json& d) { d["valves"][0]["params"].erase("Steepness"); }), "valve_no_k",
                "valves[0].params", {"missing required parameter 'Steepness'"});
  check_refused(heart([](json& d) { d["valves"][1]["params"]["Rmid"] = 3.0; }), "valve_key",
                "valves[1].params.Rmid", {"unknown parameter for block type PiecewiseValve"});
  check_refused(heart([](json& d) { d["valves"][1]["name"] = "valve:1"; }), "valve_colon",
                "valves[1].name", {"contains ':'"});
  check_refused(heart([](json& d) { d["valves"][1]["name"] = "V0"; }), "valve_dup", "valves[1]",
                {"duplicate block name 'V0'"});
  // V0's inlet is the valve already: a boundary condition cannot feed it too.
  check_refused(
      heart([](json& d) {
        d["boundary_conditions"].push_back(bc_entry("IN2", "FLOW", {{"Q", 1.0}}));
        d["vessels"][0]["boundary_conditions"]["inlet"] = "IN2";
      }),
      "vessel_two_inlets", "valves[1].params.downstream_block",
      {"vessel 'V0' already has its inlet connected at vessels[0].boundary_conditions.inlet"});
  check_refused(heart([](json& d) { d["valves"].erase(1); }), "valve_missing", "vessels[0]",
                {"vessel 'V0' has 0 inlet connections", "or a valve"});
  check_refused(heart([](json& d) { d["valves"][1]["params"]["upstream_block"] = "INLET"; }),
                "valve_bc_twice", "valves[1].params.upstream_block",
                {"boundary condition 'INLET' is already used at valves[0].params.upstream_block"});
  check_refused(heart([](json& d) { d["chambers"][0]["type"] = "Atrium"; }), "chamber_type",
                "chambers[0].type", {"unknown block type 'Atrium'", "LinearElastanceChamber"});
  check_refused(heart([](json& d) { d["chambers"][0].erase("activation_function"); }),
                "no_activation", "chambers[0]", {"activation_function"});
  check_refused(
      heart([](json& d) { d["chambers"][0]["activation_function"]["type"] = "sawtooth"; }),
      "activation_type", "chambers[0].activation_function.type",
      {"unknown activation function type 'sawtooth'", "half_cosine", "two_hill", "fourier"});
  check_refused(heart([](json& d) { d["chambers"][0]["activation_function"]["t_twitch"] = 0.0; }),
                "twitch_zero", "chambers[0].activation_function.t_twitch", {"> 0"});
  check_refused(heart([](json& d) { d["chambers"][0]["activation_function"].erase("t_active"); }),
                "no_t_active", "chambers[0].activation_function",
                {"missing required parameter 't_active'"});
  check_refused(heart([](json& d) { d["chambers"][0]["activation_function"]["tau_1"] = 0.1; }),
                "activation_key", "chambers[0].activation_function.tau_1",
                {"unknown parameter for activation function half_cosine"});
  check_refused(heart([](json& d) { d["chambers"][0]["values"]["Emax"] = -1.0; }), "emax_neg",
                "chambers[0].values.Emax", {">= 0"});
  check_refused(heart([](json& d) { d["chambers"][0]["values"].erase("Vrd"); }), "no_vrd",
                "chambers[0].values", {"missing required parameter 'Vrd'"});
  check_refused(heart([](json& d) {
                  d["chambers"][0]["values"]["Emax"] = json::array({1.0, 2.0});
                }),
                "emax_series", "chambers[0].values.Emax", {"number"});
  check_refused(heart([](json& d) {
                  d["chambers"][0]["activation_function"]["t_twitch"] = json::array({0.3});
                }),
                "twitch_series", "chambers[0].activation_function.t_twitch", {"number"});
  check_refused(heart([](json& d) { d["chambers"][0].erase("values"); }), "no_values",
                "chambers[0]", {"values"});
  check_refused(heart([](json& d) { d["valves"][0] = "valve0"; }), "valve_string", "valves[0]",
                {"must be an object"});
  check_refused(heart([](json& d) { d["valves"][0]["params"]["t"] = json::array({0.0, 1.0}); }),
                "valve_t", "valves[0].params.t", {"unknown parameter for block type ValveTanh"});
  // The heart beat needs its period, which no time series of this model gives.
  check_refused(heart([](json& d) { d["simulation_parameters"].erase("cardiac_period"); }),
                "no_period", "simulation_parameters",
                {"chamber 'ventricle' needs the heart beat's period"});
  auto two_hill = [&heart](double tau_1, double m1) {
    return heart([=](json& d) {
      d["chambers"][0]["activation_function"] = {{"type", "two_hill"}, {"t_shift", -0.1},
                                                 {"tau_1", tau_1}, {"tau_2", 0.3},
                                                 {"m1", m1}, {"m2", 20.0}};
    });
  };
  REQUIRE_FALSE(load_error(two_hill(0.2, 1.3)).has_value());  // a negative t_shift wraps
  check_refused(two_hill(0.0, 1.3), "tau_zero", "chambers[0].activation_function.tau_1", {"> 0"});
  REQUIRE_FALSE(load_error(two_hill(0.2, 1e6)).has_value());  // a power overflows: still finite
  check_refused(two_hill(10.0, 1e3), "two_hill_underflow", "chambers[0].activation_function",
                {"no finite peak"});
  check_refused(edited([](json& d) {
                  d["vessels"][1]["zero_d_element_type"] = "BloodVesselRC";
                  d["vessels"][1]["zero_d_element_values"] = {{"Rpd", 0.0}, {"Cp", 1.0}};
                }),
                "rpd_zero", "vessels[1].zero_d_element_values.Rpd", {"> 0"});
}

TEST_CASE("bad input: BloodVesselRCR names the unsupported type") {
  check_refused(edited([](json& d) { d["vessels"][1]["zero_d_element_type"] = "BloodVesselRCR"; }),
                "rcr_vessel", "vessels[1].zero_d_element_type",
                {"unsupported block type 'BloodVesselRCR'"});
}

TEST_CASE("bad input: dangling references (BC, vessel id, block name)") {
  check_refused(edited([](json& d) { d["vessels"][2]["boundary_conditions"]["outlet"] = "NOPE"; }),
                "missing_bc", "vessels[2].boundary_conditions.outlet",
                {"no boundary condition named 'NOPE'"});
  // A vessel's name is not a boundary condition.
  check_refused(edited([](json& d) { d["vessels"][2]["boundary_conditions"]["outlet"] = "V1"; }),
                "vessel_as_bc", "vessels[2].boundary_conditions.outlet",
                {"no boundary condition named 'V1'"});
  check_refused(edited([](json& d) { d["junctions"][0]["outlet_vessels"] = {1, 7}; }),
                "missing_vessel_id", "junctions[0].outlet_vessels[1]", {"no vessel with vessel_id 7"});
  check_refused(edited([](json& d) {
                  auto& j = d["junctions"][0];
                  j.erase("inlet_vessels");
                  j.erase("outlet_vessels");
                  j["inlet_blocks"] = {"V0"};
                  j["outlet_blocks"] = {"V1", "V9"};
                }),
                "missing_block", "junctions[0].outlet_blocks[1]", {"no block named 'V9'"});
}

TEST_CASE("bad input: disconnected or incompletely connected networks") {
  // A second, separate chain FLOW → V3 → RESISTANCE.
  check_refused(edited([](json& d) {
                  d["boundary_conditions"].push_back(
                      {{"bc_name", "IN2"}, {"bc_type", "FLOW"},
                       {"bc_values", {{"Q", {1.0, 1.0}}, {"t", {0.0, 1.0}}}}});
                  d["boundary_conditions"].push_back(
                      {{"bc_name", "OUT3"}, {"bc_type", "RESISTANCE"},
                       {"bc_values", {{"R", 100.0}, {"Pd", 0.0}}}});
                  d["vessels"].push_back({{"vessel_id", 3}, {"vessel_name", "V3"},
                                          {"boundary_conditions", {{"inlet", "IN2"}, {"outlet", "OUT3"}}},
                                          {"zero_d_element_values", {{"R_poiseuille", 1.0}}}});
                }),
                "disconnected", "vessels[3]", {"disconnected", "'V3'"});
  check_refused(edited([](json& d) { d["vessels"][1].erase("boundary_conditions"); }),
                "open_end", "vessels[1]", {"'V1'", "0 outlet connections"});
  check_refused(edited([](json& d) {
                  d["boundary_conditions"].push_back(
                      {{"bc_name", "SPARE"}, {"bc_type", "RESISTANCE"},
                       {"bc_values", {{"R", 100.0}, {"Pd", 0.0}}}});
                }),
                "unused_bc", "boundary_conditions[3]", {"'SPARE'", "used by 0"});
  check_refused(edited([](json& d) {
                  d["vessels"][2]["boundary_conditions"]["outlet"] = "OUT1";
                  d["boundary_conditions"].erase(2);
                }),
                "shared_bc", "vessels[2].boundary_conditions.outlet",
                {"boundary condition 'OUT1' is already used at",
                 "vessels[1].boundary_conditions.outlet"});
  check_refused(edited([](json& d) { d["vessels"][2]["vessel_name"] = "V1"; }), "duplicate_name",
                "vessels[2]", {"duplicate block name 'V1'"});
}

TEST_CASE("bad input: a boundary condition in a role it cannot take, or closing two ends") {
  const json resistance = {{"R", 100.0}, {"Pd", 1000.0}};
  check_refused(edited([&](json& d) {
                  d["boundary_conditions"][0] = bc_entry("INFLOW", "RESISTANCE", resistance);
                }),
                "resistance_inlet", "vessels[0].boundary_conditions.inlet",
                {"boundary condition 'INFLOW' of type RESISTANCE cannot close an inlet",
                 "an inlet takes FLOW or PRESSURE"});
  check_refused(edited([](json& d) { d["vessels"][0]["boundary_conditions"]["inlet"] = "OUT1"; }),
                "rcr_inlet", "vessels[0].boundary_conditions.inlet",
                {"'OUT1' of type RCR cannot close an inlet"});
  check_refused(edited([](json& d) {
                  d["boundary_conditions"][0] = bc_entry(
                      "INFLOW", "CORONARY",
                      {{"Ra1", 1.0}, {"Ra2", 1.0}, {"Rv1", 1.0}, {"Ca", 1e-4}, {"Cc", 1e-4},
                       {"Pim", 0.0}, {"P_v", 0.0}});
                }),
                "coronary_inlet", "vessels[0].boundary_conditions.inlet",
                {"'INFLOW' of type CORONARY cannot close an inlet"});
  // A junction's inlet list names an outlet condition.
  check_refused(edited([&](json& d) {
                  list_ports_by_name(d);
                  d["boundary_conditions"].push_back(bc_entry("OUT3", "RESISTANCE", resistance));
                  d["junctions"][0]["inlet_blocks"] = {"V0", "OUT3"};
                }),
                "junction_resistance_inlet", "junctions[0].inlet_blocks[1]",
                {"'OUT3' of type RESISTANCE cannot close an inlet"});
  // One condition at two vessel ends: V0's inlet and V1's outlet, both ends of V3, a vessel's
  // outlet and a junction's outlet list.
  check_refused(edited([](json& d) {
                  d["vessels"][1]["boundary_conditions"]["outlet"] = "INFLOW";
                }),
                "bc_two_vessels", "vessels[1].boundary_conditions.outlet",
                {"'INFLOW' is already used at vessels[0].boundary_conditions.inlet"});
  check_refused(edited([](json& d) {
                  d["boundary_conditions"].push_back(bc_entry("IN2", "FLOW", {{"Q", 1.0}}));
                  d["vessels"].push_back(
                      vessel_entry(3, "V3", {{"inlet", "IN2"}, {"outlet", "IN2"}}));
                }),
                "bc_both_ends", "vessels[3].boundary_conditions.outlet",
                {"boundary condition 'IN2' is both an inlet and an outlet of vessel 'V3'",
                 "vessels[3].boundary_conditions.inlet"});
  check_refused(edited([](json& d) {
                  list_ports_by_name(d);
                  d["junctions"][0]["outlet_blocks"].push_back("OUT2");
                }),
                "bc_vessel_and_junction", "junctions[0].outlet_blocks[2]",
                {"'OUT2' is already used at vessels[2].boundary_conditions.outlet"});
  check_refused(edited([](json& d) { d["vessels"][1]["boundary_conditions"]["Outlet"] = "OUT1"; }),
                "bc_end_typo", "vessels[1].boundary_conditions.Outlet", {"unknown key 'Outlet'"});
}

TEST_CASE("bad input: a junction listing itself, one vessel twice or on both sides") {
  check_refused(edited([](json& d) {
                  list_ports_by_name(d);
                  d["junctions"][0]["outlet_blocks"].push_back("J0");
                }),
                "junction_self", "junctions[0].outlet_blocks[2]", {"junction 'J0' lists itself"});
  check_refused(edited([](json& d) { d["junctions"][0]["outlet_vessels"] = {1, 2, 1}; }),
                "junction_twice", "junctions[0].outlet_vessels[2]",
                {"vessel 'V1' is listed twice by junction 'J0'",
                 "(also at junctions[0].outlet_vessels[0])"});
  check_refused(edited([](json& d) { d["junctions"][0]["outlet_vessels"] = {1, 2, 0}; }),
                "junction_both_sides", "junctions[0].outlet_vessels[2]",
                {"vessel 'V0' is both an inlet and an outlet of junction 'J0'",
                 "junctions[0].inlet_vessels[0]"});
  // V1 fed both by its own inlet condition and by J0.
  check_refused(edited([](json& d) {
                  d["boundary_conditions"].push_back(bc_entry("IN2", "FLOW", {{"Q", 1.0}}));
                  d["vessels"][1]["boundary_conditions"]["inlet"] = "IN2";
                }),
                "vessel_two_inlets", "junctions[0].outlet_vessels[0]",
                {"vessel 'V1' already has its inlet connected at",
                 "vessels[1].boundary_conditions.inlet"});
  check_refused(edited([](json& d) { d["junctions"][0]["outlet_blocks"] = {"V1", "V2"}; }),
                "junction_ids_and_names", "junctions[0].outlet_blocks",
                {"either by vessel_id", "not both"});
}

TEST_CASE("bad input: closed loops, blocks no inlet feeds, a vessel connected nowhere") {
  // J0 → V2 → J1 → V3 → J0.
  json loop = with_second_junction(json::array({2}), json::array({3}));
  loop["vessels"].push_back(vessel_entry(3, "V3"));
  loop["junctions"][0]["inlet_vessels"] = {0, 3};
  check_refused(loop, "closed_loop", "junctions[0].inlet_vessels[1]",
                {"a closed loop without a heart chamber: J0 -> V2 -> J1 -> V3 -> J0"});
  // A ring J1 → V4 → J2 → V3 → J1 that no inlet feeds, draining through V5 into J0.
  check_refused(edited([](json& d) {
                  for (const auto& [id, name] :
                       {std::pair{3, "V3"}, std::pair{4, "V4"}, std::pair{5, "V5"}})
                    d["vessels"].push_back(vessel_entry(id, name));
                  d["junctions"][0]["inlet_vessels"] = {0, 5};
                  for (const auto& [name, in, out] :
                       {std::tuple{"J1", json::array({3}), json::array({4, 5})},
                        std::tuple{"J2", json::array({4}), json::array({3})}})
                    d["junctions"].push_back({{"junction_name", name},
                                              {"junction_type", "NORMAL_JUNCTION"},
                                              {"inlet_vessels", in},
                                              {"outlet_vessels", out}});
                }),
                "unfed_ring", "junctions[2].outlet_vessels[0]",
                {"a closed loop without a heart chamber: V3 -> J1 -> V4 -> J2 -> V3"});
  check_refused(edited([](json& d) { d["vessels"].push_back(vessel_entry(3, "V3")); }),
                "vessel_nowhere", "vessels[3]", {"'V3' has 0 inlet connections"});
}

TEST_CASE("bad input: block names that would merge variable names or break the CSV output") {
  check_refused(edited([](json& d) { d["vessels"][1]["vessel_name"] = "J0:V1"; }), "name_colon",
                "vessels[1].vessel_name", {"name 'J0:V1' contains ':'", "flow:V0:J0"});
  check_refused(edited([](json& d) {
                  d["boundary_conditions"][1]["bc_name"] = "OUT:1";
                  d["vessels"][1]["boundary_conditions"]["outlet"] = "OUT:1";
                }),
                "bc_name_colon", "boundary_conditions[1].bc_name", {"'OUT:1' contains ':'"});
  check_refused(edited([](json& d) { d["junctions"][0]["junction_name"] = "J,0"; }), "name_comma",
                "junctions[0].junction_name", {"'J,0' contains a comma", "CSV"});
  check_refused(edited([](json& d) { d["boundary_conditions"][2]["bc_name"] = "OUT\"2"; }),
                "name_quote", "boundary_conditions[2].bc_name", {"contains a double quote"});
  check_refused(edited([](json& d) { d["junctions"][0]["junction_name"] = ""; }), "name_empty",
                "junctions[0].junction_name", {"must not be empty"});
  for (const auto& [c, code] : {std::pair{'\n', "0x0a"}, std::pair{'\r', "0x0d"},
                                std::pair{'\0', "0x00"}, std::pair{'\t', "0x09"},
                                std::pair{'\x7f', "0x7f"}}) {
    check_refused(edited([&, c = c](json& d) {
                    d["vessels"][2]["vessel_name"] = std::string{'V', c, '2'};
                  }),
                  std::string("name_control_") + code, "vessels[2].vessel_name",
                  {std::string("control character ") + code});
  }
  // A reference that names nothing is refused on one line even when it holds a line break.
  check_refused(edited([](json& d) {
                  d["vessels"][2]["boundary_conditions"]["outlet"] = "OUT\n2";
                }),
                "reference_newline", "vessels[2].boundary_conditions.outlet",
                {"no boundary condition named 'OUT"});
}

// Loads and simulates (CLI exit 0) each topology that the checks above must not refuse.
TEST_CASE("model topology: FLOW or PRESSURE at either end, conditions in junction lists, a split "
          "that merges again, a junction feeding a junction") {
  const json pressure_in_flow_out = edited([](json& d) {
    d["boundary_conditions"][0] = bc_entry("INFLOW", "PRESSURE", {{"P", 1000.0}});
    d["boundary_conditions"][2] = bc_entry("OUT2", "FLOW", {{"Q", 1.0}});
  });
  json diamond = with_second_junction(json::array({1, 2}), json::array({3}));
  diamond["vessels"][1].erase("boundary_conditions");
  diamond["vessels"].push_back(vessel_entry(3, "V3", {{"outlet", "OUT1"}}));
  const json junction_chain = edited([](json& d) {
    list_ports_by_name(d);
    d["junctions"][0]["outlet_blocks"] = {"V1"};
    d["boundary_conditions"].push_back(bc_entry("OUT3", "RESISTANCE", {{"R", 100.0}, {"Pd", 0.0}}));
    d["junctions"].push_back({{"junction_name", "J1"}, {"junction_type", "NORMAL_JUNCTION"},
                              {"inlet_blocks", {"J0"}}, {"outlet_blocks", {"V2", "OUT3"}}});
  });
  int k = 0;
  for (const json& doc : {pressure_in_flow_out, diamond, junction_chain}) {
    CAPTURE(doc.dump());
    const auto e = load_error(doc);
    CHECK_MESSAGE(!e.has_value(), (e ? e->what() : ""));
    const CliResult r = run_cli(doc.dump(), "accepted_" + std::to_string(k++));
    INFO("stderr: " << r.err);
    CHECK(r.exit_code == app::kExitOk);
    CHECK(r.output_exists);
  }
}

TEST_CASE("bad input: negative R, C, L are refused, a negative stenosis coefficient is a warning") {
  check_refused(edited([](json& d) { d["vessels"][0]["zero_d_element_values"]["R_poiseuille"] = -1.0; }),
                "neg_R", "vessels[0].zero_d_element_values.R_poiseuille", {">= 0", "-1"});
  check_refused(edited([](json& d) { d["vessels"][0]["zero_d_element_values"]["C"] = -1e-6; }),
                "neg_C", "vessels[0].zero_d_element_values.C", {">= 0", "-1e-06"});
  check_refused(edited([](json& d) { d["vessels"][0]["zero_d_element_values"]["L"] = -0.5; }),
                "neg_L", "vessels[0].zero_d_element_values.L", {">= 0", "-0.5"});
  check_refused(edited([](json& d) { d["boundary_conditions"][1]["bc_values"]["Rd"] = -1000.0; }),
                "neg_Rd", "boundary_conditions[1].bc_values.Rd", {">= 0"});
  check_refused(edited([](json& d) { d["boundary_conditions"][1]["bc_values"]["C"] = -1e-4; }),
                "neg_rcr_C", "boundary_conditions[1].bc_values.C", {">= 0"});
  check_refused(edited([](json& d) { d["boundary_conditions"][2]["bc_values"]["R"] = -5.0; }),
                "neg_res_R", "boundary_conditions[2].bc_values.R", {">= 0"});
  check_refused(edited([](json& d) { d["junctions"][0]["junction_values"]["R_poiseuille"][1] = -2.0; },
                       good_bvj_model()),
                "neg_bvj_R", "junctions[0].junction_values.R_poiseuille[1]", {">= 0"});
  check_refused(edited([](json& d) { d["junctions"][0]["junction_values"]["L"][0] = -0.1; },
                       good_bvj_model()),
                "neg_bvj_L", "junctions[0].junction_values.L[0]", {">= 0"});

  SUBCASE("negative stenosis coefficient: accepted, one warning naming it, exit 0") {
    const json doc = edited(
        [](json& d) { d["vessels"][2]["zero_d_element_values"]["stenosis_coefficient"] = -0.25; });
    const io::LoadedModel m = io::load_model(doc, "model.json");
    REQUIRE(m.warnings.size() == 1);
    CHECK(contains(m.warnings[0], "vessels[2].zero_d_element_values.stenosis_coefficient"));
    CHECK(contains(m.warnings[0], "-0.25"));
    const int k = m.model->element(m.model->element_index("V2")).first_parameter() + 3;
    CHECK(m.model->default_parameters()[k] == -0.25);  // used as given
    const CliResult r = run_cli(doc.dump(), "neg_stenosis");
    INFO("stderr: " << r.err);
    CHECK(r.exit_code == app::kExitOk);
    CHECK(r.output_exists);
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
    CHECK(contains(r.err, "warning"));
    CHECK(contains(r.err, "stenosis_coefficient"));
  }
  SUBCASE("negative junction stenosis coefficients warn too") {
    const json doc = edited(
        [](json& d) { d["junctions"][0]["junction_values"]["stenosis_coefficient"] = {-0.1, 0.2}; },
        good_bvj_model());
    const io::LoadedModel m = io::load_model(doc, "model.json");
    REQUIRE(m.warnings.size() == 1);
    CHECK(contains(m.warnings[0], "junctions[0].junction_values.stenosis_coefficient[0]"));
  }
}

TEST_CASE("bad input: non-finite and non-numeric values") {
  const double inf = std::numeric_limits<double>::infinity();
  // In a parsed document (a caller building JSON in memory) inf and NaN are refused by value.
  for (const double bad : {inf, -inf, std::nan("")}) {
    CAPTURE(bad);
    const auto e = load_error(edited([&](json& d) { d["vessels"][0]["zero_d_element_values"]["R_poiseuille"] = bad; }));
    REQUIRE(e.has_value());
    CHECK(e->json_path() == "vessels[0].zero_d_element_values.R_poiseuille");
    CHECK(contains(e->problem(), "finite"));
    const auto f = load_error(edited([&](json& d) { d["boundary_conditions"][0]["bc_values"]["Q"][1] = bad; }));
    REQUIRE(f.has_value());
    CHECK(f->json_path() == "boundary_conditions[0].bc_values.Q[1]");
  }
  // In a file, 1e999 does not fit a double: nlohmann refuses it while parsing; kessel reports
  // it at its JSON path.
  for (const char* literal : {"1e999", "-1e999"}) {
    CAPTURE(literal);
    std::string text = good_model().dump(2);
    const std::string key = "\"R_poiseuille\": 20.0";
    const auto at = text.find(key);
    REQUIRE(at != std::string::npos);
    text.replace(at, key.size(), std::string("\"R_poiseuille\": ") + literal);
    check_cli_refuses(text, std::string("overflow") + (literal[0] == '-' ? "_neg" : ""),
                      "vessels[1].zero_d_element_values.R_poiseuille", {"out of range", literal});
  }
  SUBCASE("1e999 inside an array") {
    std::string text = good_model().dump();
    const auto at = text.find("[5.0,7.0,5.0]");
    REQUIRE(at != std::string::npos);
    text.replace(at, 13, "[5.0,1e999,5.0]");
    check_cli_refuses(text, "overflow_array", "boundary_conditions[0].bc_values.Q[1]",
                      {"out of range"});
  }
  check_refused(edited([](json& d) { d["vessels"][0]["zero_d_element_values"]["R_poiseuille"] = "100"; }),
                "string_R", "vessels[0].zero_d_element_values.R_poiseuille", {"must be a number"});
  check_refused(edited([](json& d) { d["vessels"][0]["zero_d_element_values"]["C"] = nullptr; }),
                "null_C", "vessels[0].zero_d_element_values.C", {"must be a number"});
  check_refused(edited([](json& d) { d["boundary_conditions"][0]["bc_values"]["Q"][2] = "x"; }),
                "string_Q", "boundary_conditions[0].bc_values.Q[2]", {"must be a number"});
}

TEST_CASE("bad input: time-varying arrays (t/Q length, order, shape)") {
  check_refused(edited([](json& d) { d["boundary_conditions"][0]["bc_values"]["Q"] = {5.0, 7.0, 6.0, 5.0}; }),
                "t_q_lengths", "boundary_conditions[0].bc_values.Q",
                {"has 4 values", "boundary_conditions[0].bc_values.t has 3"});
  check_refused(edited([](json& d) { d["boundary_conditions"][0]["bc_values"]["t"] = {0.0, 1.0}; }),
                "t_short", "boundary_conditions[0].bc_values.Q", {"has 3 values", "has 2"});
  check_refused(edited([](json& d) { d["boundary_conditions"][0]["bc_values"]["t"] = {0.0, 0.7, 0.5}; }),
                "t_order", "boundary_conditions[0].bc_values.t", {"strictly increasing"});
  check_refused(edited([](json& d) { d["boundary_conditions"][0]["bc_values"]["Q"] = json::array(); }),
                "empty_Q", "boundary_conditions[0].bc_values.Q", {"non-empty array"});
  check_refused(edited([](json& d) { d["junctions"][0]["junction_values"]["L"] = {0.1, 0.2, 0.3}; },
                       good_bvj_model()),
                "bvj_list_length", "junctions[0].junction_values.L", {"needs 2 values", "got 3"});
  // resistive_junction: R is a scalar or one value per port.
  check_refused(edited([](json& d) {
                  d["junctions"][0]["junction_type"] = "resistive_junction";
                  d["junctions"][0]["junction_values"] = {{"R", {1.0, 2.0}}};
                }),
                "rj_ports", "junctions[0].junction_values.R", {"needs 3 values", "port"});
}

TEST_CASE("bad input: unknown parameter keys ('_' keys are comments)") {
  check_refused(edited([](json& d) { d["vessels"][0]["zero_d_element_values"]["R"] = 1.0; }),
                "unknown_key", "vessels[0].zero_d_element_values.R",
                {"unknown parameter", "BloodVessel"});
  check_refused(edited([](json& d) { d["boundary_conditions"][1]["bc_values"]["Cp"] = 1.0; }),
                "unknown_bc_key", "boundary_conditions[1].bc_values.Cp", {"unknown parameter", "RCR"});
  check_refused(edited([](json& d) { d["junctions"][0]["junction_values"] = {{"R_poiseuille", {1.0, 1.0}}}; }),
                "normal_junction_values", "junctions[0].junction_values.R_poiseuille",
                {"unknown parameter", "NORMAL_JUNCTION"});
  const json commented = edited([](json& d) {
    d["vessels"][0]["zero_d_element_values"]["_note"] = "from the 3D model";
  });
  CHECK_FALSE(load_error(commented).has_value());
}

TEST_CASE("bad input: invalid simulation parameters") {
  auto sim = [](const char* key, json value) {
    return edited([&](json& d) { d["simulation_parameters"][key] = value; });
  };
  check_refused(sim("number_of_cardiac_cycles", 0), "zero_cycles",
                "simulation_parameters.number_of_cardiac_cycles", {">= 1"});
  check_refused(sim("number_of_cardiac_cycles", 2.5), "frac_cycles",
                "simulation_parameters.number_of_cardiac_cycles", {"integer"});
  check_refused(sim("number_of_cardiac_cycles", "two"), "string_cycles",
                "simulation_parameters.number_of_cardiac_cycles", {"integer"});
  check_refused(sim("number_of_time_pts_per_cardiac_cycle", 1), "one_point",
                "simulation_parameters.number_of_time_pts_per_cardiac_cycle", {">= 2"});
  check_refused(sim("rho_infty", 1.5), "rho", "simulation_parameters.rho_infty", {"[0, 1]"});
  check_refused(sim("absolute_tolerance", 0.0), "tol", "simulation_parameters.absolute_tolerance",
                {"> 0"});
  check_refused(sim("absolute_tolerance", 1e308), "huge_tol", "simulation_parameters.absolute_tolerance",
                {"at most 1e-3"});
  check_refused(sim("steady_initial", "yes"), "steady", "simulation_parameters.steady_initial",
                {"true or false"});
  check_refused(sim("cardiac_period", -2.0), "neg_period", "simulation_parameters.cardiac_period",
                {"> 0"});
}

TEST_CASE("an initial condition of no variable is warned and left out, as svZeroDSolver does") {
  const io::LoadedModel m = io::load_model(
      edited([](json& d) {
        d["initial_condition"] = {{"pressure:nowhere", 1.0}, {"flow:INFLOW:V0", 2.0}};
      }),
      "model.json");
  REQUIRE(m.warnings.size() == 1);
  CHECK(
      contains(m.warnings[0], "model.json: initial_condition.pressure:nowhere: no variable named"));
  CHECK(m.settings.initial_y[static_cast<std::size_t>(m.model->variable_index("flow:INFLOW:V0"))] ==
        2.0);
}

TEST_CASE("bad input: the two must_fail inputs are refused naming both conflicting periods") {
  struct Case {
    const char* file;
    const char* period_a;
    const char* period_b;
  };
  for (const Case& c : {Case{"pulsatileFlow_R_RCR_mismatchPeriod.json", "cardiac_period is 1.2",
                             "has period 1"},
                        Case{"closedLoopHeart_singleVessel_mistmatchPeriod.json",
                             "cardiac_period is 0.67", "1.0169"}}) {
    CAPTURE(c.file);
    const fs::path file = cases_root() / c.file;
    try {
      io::load_model_file(file.string());
      FAIL("accepted");
    } catch (const io::InputError& e) {
      CHECK(e.file() == file.string());
      CHECK(e.json_path() == "simulation_parameters.cardiac_period");
      CHECK(contains(e.problem(), "inconsistent cardiac periods"));
      CHECK(contains(e.problem(), c.period_a));
      CHECK(contains(e.problem(), c.period_b));
    }
    const std::string text = slurp(file);
    const std::string stem = fs::path(c.file).stem().string();
    check_cli_refuses(text, stem, "simulation_parameters.cardiac_period",
                      {"inconsistent cardiac periods", c.period_a, c.period_b});
  }
  // A signal whose period disagrees with another signal's.
  check_refused(edited([](json& d) {
                  d["boundary_conditions"][2]["bc_values"]["Pd"] = {10.0, 20.0, 10.0};
                  d["boundary_conditions"][2]["bc_values"]["t"] = {0.0, 0.6, 1.2};
                }),
                "signal_periods", "boundary_conditions[2].bc_values.Pd",
                {"inconsistent cardiac periods", "1.2", "has period 1"});
}

TEST_CASE("CLI: usage errors, an unwritable output and a numerical failure leave no output") {
  SUBCASE("wrong argument count: exit 2") {
    const int status = std::system((std::string("'") + KESSEL_BINARY + "' simulate only_one.json 2>/dev/null").c_str());
    CHECK(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == app::kExitBadInput);
  }
  SUBCASE("output directory does not exist: exit 2 naming the output file") {
    const Scratch s("unwritable");
    const fs::path in = s.dir / "model.json", err = s.dir / "err.txt";
    std::ofstream(in) << good_model().dump();
    const std::string out = (s.dir / "no_such_dir" / "out.csv").string();
    const int status = std::system((std::string("'") + KESSEL_BINARY + "' simulate '" + in.string() +
                                    "' '" + out + "' 2>'" + err.string() + "'")
                                       .c_str());
    CHECK(WIFEXITED(status));
    CHECK(WEXITSTATUS(status) == app::kExitBadInput);
    const std::string msg = slurp(err);
    CHECK(contains(msg, out));
    CHECK(std::count(msg.begin(), msg.end(), '\n') == 1);
    CHECK_FALSE(fs::exists(out));
  }
  SUBCASE("a singular network (pressure undetermined between two FLOW ends): exit 1") {
    json doc = good_model();
    doc["boundary_conditions"][1] = {{"bc_name", "OUT1"}, {"bc_type", "FLOW"},
                                     {"bc_values", {{"Q", {2.0, 2.0}}, {"t", {0.0, 1.0}}}}};
    doc["boundary_conditions"][2] = {{"bc_name", "OUT2"}, {"bc_type", "FLOW"},
                                     {"bc_values", {{"Q", {3.0, 3.0}}, {"t", {0.0, 1.0}}}}};
    for (auto& v : doc["vessels"]) v["zero_d_element_values"] = {{"R_poiseuille", 1.0}};
    CHECK_FALSE(load_error(doc).has_value());  // valid input, numerically impossible
    const CliResult r = run_cli(doc.dump(), "singular");
    INFO("stderr: " << r.err);
    CHECK(r.exit_code == app::kExitNumerical);
    CHECK_FALSE(r.output_exists);
    CHECK(std::count(r.err.begin(), r.err.end(), '\n') == 1);
    CHECK(contains(r.err, "singular.json"));
  }
}

// Deep nesting and huge files, anywhere in a document kessel reads (here in a '_' comment key,
// which the model reader otherwise ignores): refused while parsing, without recursion, with
// exit 2 and one line; a document within the bounds is read.
TEST_CASE("bad input: nesting deeper than the bound and files over the size bound") {
  const std::string text = good_model().dump();
  auto with_comment = [&](std::size_t depth) {
    return "{\"_deep\": " + std::string(depth, '[') + std::string(depth, ']') + ", " + text.substr(1);
  };
  check_cli_refuses(with_comment(1000000), "deep", "", {"nested deeper than 200 levels"});
  check_cli_refuses(with_comment(io::kMaxJsonDepth), "deep_limit", "", {"nested deeper than 200 levels"});
  CHECK(run_cli(with_comment(io::kMaxJsonDepth - 1), "deep_ok").exit_code == 0);
  try {
    io::parse_json_text("{\"a\": {\"b\": " + std::string(500, '[') + "}}", "text.json");
    FAIL("accepted");
  } catch (const io::InputError& e) {
    CHECK(e.file() == "text.json");
    CHECK(e.json_path().rfind("a.b[0][0]", 0) == 0);
  }
  // A sparse file past 256 MiB is refused from its size, before anything is read.
  const fs::path big = fs::temp_directory_path() / ("kessel_huge_" + std::to_string(::getpid()) + ".json");
  std::ofstream(big) << text;
  fs::resize_file(big, io::kMaxJsonBytes + 1);
  try {
    io::read_json_file(big.string());
    FAIL("accepted");
  } catch (const io::InputError& e) {
    CHECK(contains(e.problem(), "JSON files are read up to 256 MiB"));
  }
  fs::remove(big);
}
