// The general calibration problem (app/calibration_problem.hpp, app/parameter_map.hpp): θ at the
// file's values reproduces the model file for every transform and kind of block, models written
// for θ read back to θ, synthetic truths are recovered by SMC on CORONARY, stenosis, junction and
// tied-block parameters with waveform data and normal priors, measurements files are read as
// written, and bad configs are refused naming the JSON path.
#include <doctest/doctest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <string>

#include "../support/cli.hpp"
#include "app/calibration_problem.hpp"
#include "app/windkessel_calibration.hpp"
#include "calibration_support.hpp"
#include "io/hash.hpp"
#include "io/input_error.hpp"
#include "io/memory_limit.hpp"
#include "io/svzerod_model.hpp"
#include "lpn/periodic.hpp"
#include "smc/sampler.hpp"

namespace {

using namespace kessel;
using kessel::test::case_file;
using kessel::test::check_recovers;
using kessel::test::config_for;
using kessel::test::entry;
using kessel::test::normal;
using kessel::test::sample;
using kessel::test::scratch_dir;
using kessel::test::uniform;
using nlohmann::json;
namespace fs = std::filesystem;

// The bifurcation case (inflow, junction, two RCR outlets) on a usable grid, its junction a
// BloodVesselJunction with a resistance per outlet: every kind of block in one small model.
fs::path bifurcation_model(const fs::path& dir) {
  json m = json::parse(
      kessel::test::slurp(case_file("pulsatileFlow_bifurcationR_RCR_cycle_error.json")));
  m["simulation_parameters"] = {{"number_of_cardiac_cycles", 10},
                                {"number_of_time_pts_per_cardiac_cycle", 201},
                                {"absolute_tolerance", 1e-9}};
  m["junctions"][0]["junction_type"] = "BloodVesselJunction";
  m["junctions"][0]["junction_values"] = {{"R_poiseuille", {200.0, 800.0}}};
  const fs::path file = dir / "bifurcation.json";
  std::ofstream(file) << m.dump(2);
  return file;
}

// The InputError's JSON path for a config, or "accepted".
std::string refusal(const json& cfg, std::string* message = nullptr) {
  try {
    (void)app::WindkesselCalibration(cfg, "test.json", 1);
  } catch (const io::InputError& e) {
    if (message != nullptr) *message = e.what();
    return e.json_path();
  }
  return "accepted";
}

// θ at the file's values gives the file's parameter vector; a model written for θ reads back to θ.
void check_round_trip(const app::WindkesselCalibration& problem, const std::vector<double>& theta) {
  const auto& defaults = problem.model().model->default_parameters();
  std::vector<double> params = defaults;
  problem.apply(problem.file_theta().data(), params);
  for (std::size_t i = 0; i < params.size(); ++i) {
    CAPTURE(problem.model().model->parameter_names()[i]);
    CHECK(params[i] == doctest::Approx(defaults[i]).epsilon(1e-14));
  }
  problem.apply(theta.data(), params);
  const io::LoadedModel written = io::load_model(problem.model_json(theta.data()), "written");
  for (std::size_t i = 0; i < params.size(); ++i)
    CHECK(written.model->default_parameters()[i] == doctest::Approx(params[i]).epsilon(1e-14));
  std::vector<double> back;
  REQUIRE(problem.parameter_map().theta_in(*written.model, back, nullptr));
  for (std::size_t k = 0; k < theta.size(); ++k)
    CHECK(back[k] == doctest::Approx(theta[k]).epsilon(1e-12));
}

}  // namespace

TEST_CASE(
    "calibration problem: every transform and kind of block maps the file's values to themselves") {
  const fs::path dir = scratch_dir("problem_map");
  const json parameters = {entry("OUT1", "Rp", "log", uniform(5.0, 9.0)),
                           entry("OUT1", "C", "identity", uniform(1e-5, 1e-3)),
                           entry("J0", "R_poiseuille[1]", "log_scale", uniform(-1.0, 1.0)),
                           entry("branch0_seg0", "R_poiseuille", "identity", uniform(0.0, 1000.0)),
                           {{"blocks", {"OUT1", "OUT2"}},
                            {"name", "Rd"},
                            {"transform", "log_scale"},
                            {"prior", uniform(-1, 1)}},
                           entry("OUT2", "Rp", "log", normal(7.0, 1.0))};
  const app::WindkesselCalibration problem(
      config_for(bifurcation_model(dir), parameters, {{"from_model", true}}), "t.json", 1);
  CHECK(problem.parameter_names() ==
        std::vector<std::string>{"OUT1.Rp", "OUT1.C", "J0.R_poiseuille[1]",
                                 "branch0_seg0.R_poiseuille", "OUT1+OUT2.Rd", "OUT2.Rp"});
  const std::vector<double> file = problem.file_theta();
  CHECK(file[0] == doctest::Approx(std::log(1000.0)));
  CHECK(file[1] == doctest::Approx(1e-4));
  CHECK(file[2] == 0.0);
  CHECK(file[4] == 0.0);
  check_round_trip(problem, {6.5, 2e-4, 0.3, 250.0, -0.4, 7.2});
  // Tied log_scale: each block's own file value times the same e^θ.
  std::vector<double> params = problem.model().model->default_parameters();
  const std::vector<double> theta = {6.5, 2e-4, 0.3, 250.0, -0.4, 7.2};
  problem.apply(theta.data(), params);
  const auto& names = problem.model().model->parameter_names();
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (names[i] == "OUT1.Rd") CHECK(params[i] == doctest::Approx(70000.0 * std::exp(-0.4)));
    if (names[i] == "OUT2.Rd") CHECK(params[i] == doctest::Approx(10000.0 * std::exp(-0.4)));
    if (names[i] == "J0.R_poiseuille[1]")
      CHECK(params[i] == doctest::Approx(800.0 * std::exp(0.3)));
    if (names[i] == "J0.R_poiseuille[0]") CHECK(params[i] == 200.0);
  }
}

// Junction values the file gives as one number for all ports, or not at all (optional, default 0):
// a written model carries the whole list, the calibrated entry and every other at its value.
TEST_CASE("calibration problem: junction values are written back as whole lists") {
  const fs::path dir = scratch_dir("problem_junction");
  json m = json::parse(kessel::test::slurp(bifurcation_model(dir)));
  m["junctions"][0]["junction_values"] = {{"R_poiseuille", {200.0, 800.0}}};  // no L
  std::ofstream(dir / "no_l.json") << m.dump(2);
  m["junctions"][0]["junction_type"] = "resistive_junction";
  m["junctions"][0]["junction_values"] = {{"R", 50.0}};  // one value for all three ports
  std::ofstream(dir / "one_r.json") << m.dump(2);
  const app::WindkesselCalibration no_l(
      config_for(dir / "no_l.json",
                 json::array({entry("J0", "L[1]", "identity", uniform(0.0, 10.0))}),
                 {{"from_model", true}}),
      "t.json", 1);
  check_round_trip(no_l, {3.0});
  const json written = no_l.model_json(std::vector<double>{3.0}.data());
  CHECK(written["junctions"][0]["junction_values"]["L"] == json::array({0.0, 3.0}));
  const app::WindkesselCalibration one_r(
      config_for(dir / "one_r.json", json::array({entry("J0", "R[2]", "log", uniform(2.0, 6.0))}),
                 {{"from_model", true}}),
      "t.json", 1);
  check_round_trip(one_r, {4.5});
  const json r =
      one_r.model_json(std::vector<double>{4.5}.data())["junctions"][0]["junction_values"]["R"];
  REQUIRE(r.size() == 3);
  CHECK(r[0] == 50.0);
  CHECK(r[1] == 50.0);
  CHECK(r[2].get<double>() == doctest::Approx(std::exp(4.5)));
}

TEST_CASE("calibration problem: the paper's object form is the Rp+Rd list form") {
  const fs::path dir = scratch_dir("problem_object");
  const fs::path model = bifurcation_model(dir);
  json object = config_for(model, json::object(), {{"from_model", true}});
  object.erase("parameters");
  json list = config_for(model,
                         {entry("OUT1", "Rp+Rd", "log", uniform(7, 13)),
                          entry("OUT2", "Rp+Rd", "log", uniform(7, 13))},
                         {{"from_model", true}});
  const app::WindkesselCalibration a(object, "a.json", 1), b(list, "b.json", 1);
  CHECK(a.parameter_names() == std::vector<std::string>{"OUT1", "OUT2"});
  // The list form's default observables also take every outlet's flow: here the same two RCRs.
  CHECK(a.config().observable_names == b.config().observable_names);
  for (const std::vector<double>& theta : {std::vector<double>{9.0, 10.5}, {11.3, 8.2}}) {
    std::vector<double> pa = a.model().model->default_parameters(), pb = pa;
    a.apply(theta.data(), pa);
    b.apply(theta.data(), pb);
    CHECK(pa == pb);
    // Rd/Rp and Rd·C at the file's values (section 3.2.1).
    const auto& names = a.model().model->parameter_names();
    const auto& file = a.model().model->default_parameters();
    auto value = [&](const std::vector<double>& p, const std::string& n) {
      return p[static_cast<std::size_t>(std::find(names.begin(), names.end(), n) - names.begin())];
    };
    CHECK(value(pa, "OUT1.Rp") + value(pa, "OUT1.Rd") == doctest::Approx(std::exp(theta[0])));
    CHECK(value(pa, "OUT1.Rd") / value(pa, "OUT1.Rp") ==
          doctest::Approx(value(file, "OUT1.Rd") / value(file, "OUT1.Rp")));
    CHECK(value(pa, "OUT1.Rd") * value(pa, "OUT1.C") ==
          doctest::Approx(value(file, "OUT1.Rd") * value(file, "OUT1.C")));
  }
}

TEST_CASE(
    "calibration problem: CORONARY outlet parameters with a normal prior recover the synthetic "
    "truth") {
  const json parameters = {
      entry("OUT", "Ra2", "log", uniform(std::log(100.0) - 1.5, std::log(100.0) + 1.5)),
      entry("OUT", "Ca", "log", normal(std::log(1e-4) + 0.3, 0.6))};
  const json observations = {{"quantities",
                              {{{"variable", "pressure:INFLOW:branch0_seg0"}, {"stat", "max"}},
                               {{"variable", "pressure:INFLOW:branch0_seg0"}, {"stat", "min"}},
                               {{"variable", "pressure:INFLOW:branch0_seg0"}, {"stat", "mean"}}}},
                             {"from_model", true},
                             {"snr", 2500}};
  const app::WindkesselCalibration problem(
      config_for(case_file("pulsatileFlow_R_coronary.json"), parameters, observations), "t.json",
      1);
  check_round_trip(problem, {5.0, std::log(2e-4)});
  check_recovers(problem, {3.0 / std::sqrt(12.0), 0.6});
}

TEST_CASE(
    "calibration problem: a stenosis coefficient on the identity transform recovers the synthetic "
    "truth") {
  const json parameters =
      json::array({entry("branch0_seg0", "stenosis_coefficient", "identity", uniform(0.0, 4.0))});
  const json observations = {{"quantities",
                              {{{"variable", "pressure:INFLOW:branch0_seg0"}, {"stat", "max"}},
                               {{"variable", "pressure:INFLOW:branch0_seg0"}, {"stat", "min"}}}},
                             {"from_model", true},
                             {"snr", 100}};
  const app::WindkesselCalibration problem(
      config_for(case_file("pulsatileFlow_CStenosis_steadyPressure.json"), parameters,
                 observations),
      "t.json", 1);
  CHECK(problem.truth() == std::vector<double>{1.0});
  check_round_trip(problem, {2.5});
  check_recovers(problem, {4.0 / std::sqrt(12.0)});
}

TEST_CASE(
    "calibration problem: a waveform with tied outlets and a junction resistance recovers the "
    "synthetic truth") {
  const fs::path dir = scratch_dir("problem_waveform");
  const json parameters = {
      {{"blocks", {"OUT1", "OUT2"}},
       {"name", "Rd"},
       {"transform", "log_scale"},
       {"prior", uniform(-1, 1)}},
      entry("OUT1", "C", "log", normal(std::log(1e-4) - 0.2, 0.5)),
      entry("J0", "R_poiseuille[0]", "log", uniform(std::log(200.0) - 2, std::log(200.0) + 2))};
  std::vector<double> times;
  for (int k = 0; k <= 20; ++k) times.push_back(0.05 * k * 0.99);  // not on the 201-point grid
  const json observations = {
      {"quantities",
       {{{"variable", "pressure:INFLOW:branch0_seg0"}, {"stat", "waveform"}, {"times", times}},
        {{"variable", "flow:branch1_seg0:OUT1"},
         {"stat", "waveform"},
         {"times", times},
         {"sigma", 0.05}}}},
      {"from_model", true},
      {"snr", 400}};
  const app::WindkesselCalibration problem(
      config_for(bifurcation_model(dir), parameters, observations), "t.json", 1);
  CHECK(problem.config().observables.size() == 2 * times.size());
  CHECK(problem.sigma()[times.size()] == 0.05);
  check_round_trip(problem, {0.2, std::log(3e-4), 5.0});
  check_recovers(problem, {2.0 / std::sqrt(12.0), 0.5, 4.0 / std::sqrt(12.0)});
}

TEST_CASE(
    "calibration problem: a measurements file gives the quantities, values and sigmas as written") {
  const fs::path dir = scratch_dir("problem_data");
  const fs::path model = bifurcation_model(dir);
  std::ofstream(dir / "measurements.csv") << "variable,stat,time,value,sigma\n"
                                             "# a comment\n"
                                             "pressure:INFLOW:branch0_seg0,max,,15731.5,800\n"
                                             "flow:branch1_seg0:OUT1,waveform,0.0,1.5,0.2\n"
                                             "flow:branch1_seg0:OUT1,waveform,0.25,4.5,0.3\n"
                                             "pressure:INFLOW:branch0_seg0,mean,,9000,450\n"
                                             "flow:branch1_seg0:OUT1,waveform,0.5,2.5,0.2\n";
  json cfg = config_for(model, json::array({entry("OUT1", "Rd", "log", uniform(8, 13))}),
                        {{"data", "measurements.csv"}});
  const fs::path file = dir / "calibrate.json";
  const app::WindkesselCalibration problem(cfg, file.string(), 1);
  const auto& c = problem.config();
  REQUIRE(c.quantities.size() == 3);
  CHECK(c.quantities[1].stat == "waveform");
  CHECK(c.quantities[1].times == std::vector<double>{0.0, 0.25, 0.5});
  CHECK(c.values == std::vector<double>{15731.5, 1.5, 4.5, 2.5, 9000});
  CHECK(problem.sigma() == std::vector<double>{800, 0.2, 0.3, 0.2, 450});
  CHECK(problem.truth().empty());
  // The normalizing constant: ℓ at the observed values themselves is −Σ ln(σ√(2π)).
  double expected = 0.0;
  for (double s : problem.sigma()) expected -= std::log(s * std::sqrt(2.0 * std::numbers::pi));
  CHECK(problem.log_likelihood_of(c.values.data()) == doctest::Approx(expected).epsilon(1e-14));
  std::ofstream(dir / "bad.csv") << "variable,stat,time,value,sigma\nflow:nowhere,mean,,1,0.1\n";
  cfg["observations"]["data"] = (dir / "bad.csv").string();
  std::string message;
  CHECK(refusal(cfg, &message) == "line 2, column variable");
  CHECK(message.find("bad.csv") != std::string::npos);
  const struct {
    const char* text;
    const char* path;
  } bad_files[] = {
      {"variable,stat,time,value,sigma\npressure:INFLOW:branch0_seg0,max,,1,0\n",
       "line 2, column sigma"},
      {"pressure:INFLOW:branch0_seg0,max,,1,1\n", "line 1"},
      {"variable,stat,time,value,sigma\npressure:INFLOW:branch0_seg0,max,0.1,1,1\n",
       "line 2, column time"},
      {"variable,stat,time,value,sigma\nflow:branch1_seg0:OUT1,waveform,,1,1\n",
       "line 2, column time"},
      {"variable,stat,time,value,sigma\npressure:INFLOW:branch0_seg0,peak,,1,1\n",
       "line 2, column stat"},
      {"variable,stat,time,value,sigma\npressure:INFLOW:branch0_seg0,max,,1,1,\n", "line 2"},
      {"variable,stat,time,value,sigma\npressure:INFLOW:branch0_seg0,max,,abc,1\n",
       "line 2, column value"},
      {"variable,stat,time,value,sigma\nflow:branch1_seg0:OUT1,waveform,0.3,1,1\nflow:branch1_seg0:"
       "OUT1,waveform,0.2,1,1\n",
       "line 3, column time"},
      {"variable,stat,time,value,sigma\npressure:INFLOW:branch0_seg0,max,,1,1\npressure:INFLOW:"
       "branch0_seg0,max,,2,1\n",
       "line 3"},
      {"variable,stat,time,value,sigma\n", ""},
      // Decimal numbers only, read the same in any locale: no hex floats, inf or nan.
      {"variable,stat,time,value,sigma\npressure:INFLOW:branch0_seg0,max,,0x1p14,1\n", "line 2, column value"},
      {"variable,stat,time,value,sigma\npressure:INFLOW:branch0_seg0,max,,1,inf\n", "line 2, column sigma"},
      {"variable,stat,time,value,sigma\npressure:INFLOW:branch0_seg0,max,,nan,1\n", "line 2, column value"},
      {"variable,stat,time,value,sigma\npressure:INFLOW:branch0_seg0,max,,1e999,1\n", "line 2, column value"},
      {"variable,stat,time,value,sigma\npressure:INFLOW:branch0_seg0,max,,+-5,1\n", "line 2, column value"},
      {"variable,stat,time,value,sigma\npressure:INFLOW:branch0_seg0,max,,5,1e-400\n", "line 2, column sigma"},
      {"variable,stat,time,value,sigma\npressure:INFLOW:branch0_seg0,max,,1,1e-300\n", "line 2, column sigma"},
  };
  for (const auto& f : bad_files) {
    std::ofstream(dir / "edge.csv") << f.text;
    cfg["observations"]["data"] = (dir / "edge.csv").string();
    CAPTURE(f.text);
    CHECK(refusal(cfg) == f.path);
  }
  // A byte-order mark and CRLF line ends (a spreadsheet's export) are read as plain text.
  std::ofstream(dir / "excel.csv") << "\xEF\xBB\xBFvariable,stat,time,value,sigma\r\npressure:"
                                      "INFLOW:branch0_seg0,max,,+1.57315E4,800\r\n";
  cfg["observations"]["data"] = (dir / "excel.csv").string();
  CHECK(refusal(cfg) == "accepted");
}

TEST_CASE("calibration problem: bad parameters and observations are refused naming the JSON path") {
  const fs::path dir = scratch_dir("problem_bad");
  const fs::path model = bifurcation_model(dir);
  const json ok_obs = {{"from_model", true}};
  const json rp = entry("OUT1", "Rp", "log", uniform(5, 9));
  const auto with = [&](const json& parameters, const json& observations = json()) {
    return config_for(model, parameters, observations.is_null() ? ok_obs : observations);
  };
  CHECK(refusal(with(json::array({rp}))) == "accepted");
  CHECK(refusal(with(json::array({entry("NOPE", "Rp", "log", uniform(5, 9))}))) ==
        "parameters[0].block");
  CHECK(refusal(with(json::array({entry("OUT1", "Rq", "log", uniform(5, 9))}))) ==
        "parameters[0].name");
  CHECK(refusal(with({rp, entry("OUT1", "Rp", "identity", uniform(5, 900))})) == "parameters[1]");
  CHECK(refusal(with({rp, entry("OUT1", "Rp+Rd", "log", uniform(7, 13))})) == "parameters[1]");
  CHECK(refusal(with(json::array({entry("INFLOW", "Q", "identity", uniform(0, 9))}))) ==
        "parameters[0].name");  // a time series
  CHECK(refusal(with(json::array({entry("OUT1", "Rp", "log", normal(7, 0))}))) ==
        "parameters[0].prior");
  CHECK(refusal(with(json::array({entry("OUT1", "Rp", "log", uniform(9, 5))}))) ==
        "parameters[0].prior");
  CHECK(refusal(with(json::array({entry("OUT1", "C", "identity", uniform(-1e-4, 1e-3))}))) ==
        "parameters[0].prior");
  CHECK(refusal(with(json::array({entry("OUT1", "Rp", "identity", normal(1000, 100))}))) ==
        "parameters[0].prior");
  CHECK(refusal(with(json::array({entry("OUT1", "Rp", "exp", uniform(5, 9))}))) ==
        "parameters[0].transform");
  CHECK(refusal(with(json::array({entry("OUT1", "Pd", "log_scale", uniform(-1, 1))}))) ==
        "parameters[0].transform");  // Pd = 0
  CHECK(refusal(with(json::array({entry("branch0_seg0", "Rp+Rd", "log", uniform(7, 13))}))) ==
        "parameters[0].name");
  CHECK(refusal(with(json::array({{{"block", "OUT1"}, {"name", "Rp"}, {"transform", "log"}}}))) ==
        "parameters[0]");
  CHECK(refusal(with(json::array({{{"blocks", {"OUT1", "OUT1"}},
                                   {"name", "Rp"},
                                   {"transform", "log"},
                                   {"prior", uniform(5, 9)}}}))) == "parameters[0].blocks[1]");
  CHECK(refusal(with(json::array())) == "parameters");
  CHECK(refusal(with(json::array(
            {{{"block", 5}, {"name", "Rp"}, {"transform", "log"}, {"prior", uniform(5, 9)}}}))) ==
        "parameters[0].block");
  CHECK(
      refusal(with(json::array(
          {{{"blocks", {1}}, {"name", "Rp"}, {"transform", "log"}, {"prior", uniform(5, 9)}}}))) ==
      "parameters[0].blocks[0]");
  CHECK(refusal(with(json::array({entry("OUT1", "Rp", "log", "wide")}))) == "parameters[0].prior");
  CHECK(refusal(with(json::array({7}))) == "parameters[0]");
  CHECK(refusal(with(json::array({entry(
            "OUT1", "Rp", "log", {{"type", "truncated_normal"}, {"mean", 7}, {"sd", 1}})}))) ==
        "parameters[0].prior");
  CHECK(refusal(with(json::array({entry("J0", "R_poiseuille[9]", "log", uniform(2, 6))}))) ==
        "parameters[0].name");
  CHECK(refusal(with(json::array({entry("OUT1", "Rp+Rd", "identity", uniform(0, 9000))}))) ==
        "parameters[0].prior");
  CHECK(refusal(with(json::array({entry("OUT1", "Rp+Rd", "identity", uniform(100, 90000))}))) ==
        "accepted");
  const std::string p = "pressure:INFLOW:branch0_seg0";
  const auto waveform = [&](const json& times, const json& extra = json::object()) {
    json q = {{"variable", p}, {"stat", "waveform"}, {"times", times}};
    q.merge_patch(extra);
    return json{{"quantities", {q}}, {"from_model", true}};
  };
  CHECK(refusal(with(json::array({rp}), waveform({0.0, 0.5}))) == "accepted");
  CHECK(refusal(with(json::array({rp}), waveform({0.0, 1.5}))) ==
        "observations.quantities[0].times[1]");
  CHECK(refusal(with(json::array({rp}), waveform({0.3, 0.2}))) ==
        "observations.quantities[0].times[1]");
  CHECK(refusal(with(json::array({rp}), waveform({0.1, 0.2}, {{"sigma", {1.0}}}))) ==
        "observations.quantities[0].sigma");
  CHECK(refusal(with(json::array({rp}), waveform({0.1, 0.2}, {{"sigma", -1.0}}))) ==
        "observations.quantities[0].sigma");
  const json given = {
      {"quantities", {{{"variable", p}, {"stat", "max"}, {"value", 100.0}, {"sigma", 0.0}}}}};
  CHECK(refusal(with(json::array({rp}), given)) == "observations.quantities[0].sigma");
  const json missing = {
      {"quantities",
       {{{"variable", p}, {"stat", "max"}, {"value", 1.0}}, {{"variable", p}, {"stat", "min"}}}}};
  CHECK(refusal(with(json::array({rp}), missing)) == "observations.quantities[1].value");
  const json both = {{"quantities", {{{"variable", p}, {"stat", "max"}, {"value", 1.0}}}},
                     {"from_model", true}};
  CHECK(refusal(with(json::array({rp}), both)) == "observations");
  const json unknown = {{"quantities", {{{"variable", "pressure:X:Y"}, {"stat", "max"}}}},
                        {"from_model", true}};
  CHECK(refusal(with(json::array({rp}), unknown)) == "observations.quantities[0].variable");
  const json twice = {
      {"quantities", {{{"variable", p}, {"stat", "max"}}, {{"variable", p}, {"stat", "max"}}}},
      {"from_model", true}};
  CHECK(refusal(with(json::array({rp}), twice)) == "observations.quantities[1]");
  const json short_values = {
      {"quantities",
       {{{"variable", p}, {"stat", "waveform"}, {"times", {0.1, 0.2}}, {"values", {1.0}}}}}};
  CHECK(refusal(with(json::array({rp}), short_values)) == "observations.quantities[0].values");
  const json no_values = {
      {"quantities", {{{"variable", p}, {"stat", "waveform"}, {"times", {0.1, 0.2}}}}}};
  CHECK(refusal(with(json::array({rp}), no_values)) == "observations.quantities[0].values");
  const json both_sources = {{"quantities", {{{"variable", p}, {"stat", "max"}}}},
                             {"data", "x.csv"}};
  CHECK(refusal(with(json::array({rp}), both_sources)) == "observations.data");
  const json zero = {{"quantities", {{{"variable", p}, {"stat", "max"}, {"value", 0.0}}}}};
  CHECK(refusal(with(json::array({rp}), zero)) == "observations.quantities[0]");
  // A data model of another cardiac period would shift every waveform phase.
  json other = json::parse(kessel::test::slurp(model));
  for (auto& bc : other["boundary_conditions"])
    if (bc["bc_name"] == "INFLOW")
      for (auto& t : bc["bc_values"]["t"]) t = t.get<double>() * 1.1;
  std::ofstream(dir / "slower.json") << other.dump();
  json slower = waveform({0.1, 0.2});
  slower["from_model"] = (dir / "slower.json").string();
  CHECK(refusal(with(json::array({rp}), slower)) == "observations.from_model");
}

// Through the binary: exit code 2, one line naming the file and the path, nothing written.
TEST_CASE(
    "calibration problem: kessel calibrate refuses a bad parameter list with exit code 2 and "
    "writes nothing") {
  const fs::path dir = scratch_dir("problem_cli");
  json cfg = config_for(bifurcation_model(dir),
                        json::array({entry("OUT1", "C", "identity", uniform(-1, 1))}),
                        {{"from_model", true}});
  cfg["output"] = (dir / "posterior.h5").string();
  const fs::path file = dir / "calibrate.json";
  std::ofstream(file) << cfg.dump(2);
  const std::string cmd = std::string(KESSEL_BINARY) + " calibrate " + file.string() + " > " +
                          (dir / "out").string() + " 2> " + (dir / "err").string();
  const int status = std::system(cmd.c_str());
  CHECK(WEXITSTATUS(status) == 2);
  const std::string err = kessel::test::slurp(dir / "err");
  CHECK(err.find("calibrate.json: parameters[0].prior:") != std::string::npos);
  CHECK(!fs::exists(dir / "posterior.h5"));
}

// The general problem keeps the engine's reproducibility: a list of parameters with a normal
// prior and waveform data gives the same bytes on 1 and 2 threads.
TEST_CASE(
    "calibration problem: a parameter list with waveform data writes the same bytes on 1 and 2 "
    "threads") {
  const fs::path dir = scratch_dir("problem_threads");
  const json parameters = {
      entry("OUT1", "Rd", "log", uniform(std::log(70000.0) - 1, std::log(70000.0) + 1)),
      entry("OUT2", "C", "log", normal(std::log(1e-4), 0.5))};
  const json observations = {{"quantities",
                              {{{"variable", "pressure:INFLOW:branch0_seg0"},
                                {"stat", "waveform"},
                                {"times", {0.0, 0.2, 0.4, 0.6}},
                                {"sigma", 200.0}},
                               {{"variable", "flow:branch1_seg0:OUT1"}, {"stat", "mean"}}}},
                             {"from_model", true}};
  std::string bytes[2];
  const fs::path model = bifurcation_model(dir);
  for (int threads : {1, 2}) {
    json cfg = config_for(model, parameters, observations);
    cfg["smc"]["particles"] = 200;
    cfg["smc"].erase("threads");
    cfg["output"] = "posterior.h5";  // relative: the recorded config is the same in both folders
    const fs::path run = dir / ("t" + std::to_string(threads));
    fs::create_directories(run);
    std::ofstream(run / "calibrate.json") << cfg.dump(2);
    const std::string cmd = std::string(KESSEL_BINARY) + " calibrate " +
                            (run / "calibrate.json").string() + " --threads " +
                            std::to_string(threads) + " > " + (run / "out").string() + " 2>&1";
    REQUIRE(WEXITSTATUS(std::system(cmd.c_str())) == 0);
    bytes[threads - 1] =
        kessel::test::slurp(run / "posterior.h5") + kessel::test::slurp(run / "posterior_map.json");
  }
  CHECK(bytes[0].size() > 1000);
  CHECK(bytes[0] == bytes[1]);
}

// The paper's object form is pinned: the posterior file, MAP and mean models of two small runs
// (per-outlet ln(Rp + Rd), and a log-scale group of one outlet) hash to fixed values, those of
// the object form's own code path before the list form shared it. Only a deliberate change of
// the file's layout, of the sampler's draws or of the surrogate may change them (the last two:
// the mixture kernel's Student-t independent proposal; the coarse grid's Newton tolerance).
TEST_CASE("calibration problem: the object form writes pinned bytes") {
  const fs::path dir = scratch_dir("problem_golden");
  json m = json::parse(
      kessel::test::slurp(case_file("pulsatileFlow_bifurcationR_RCR_cycle_error.json")));
  m["simulation_parameters"] = {{"number_of_cardiac_cycles", 10},
                                {"number_of_time_pts_per_cardiac_cycle", 201},
                                {"absolute_tolerance", 1e-9}};
  std::ofstream(dir / "model.json") << m.dump(2);
  const json base = {{"model", "model.json"},
                     {"observations", {{"from_model", true}, {"snr", 100}}},
                     {"smc", {{"particles", 300}, {"seed", 9}}},
                     {"output", "posterior.h5"}};
  json grouped = base;
  grouped["parameters"] = {
      {"kind", "log_scale"}, {"groups", {{"OUT2"}}}, {"prior", {{"lower", -0.7}, {"upper", 0.8}}}};
  const std::pair<json, const char*> runs[] = {{base, "0c82d20eb3e49065"},
                                               {grouped, "58cc4cff57d34e76"}};
  for (const auto& [cfg, expected] : runs) {
    std::ofstream(dir / "calibrate.json") << cfg.dump(2);
    const std::string cmd = std::string(KESSEL_BINARY) + " calibrate " +
                            (dir / "calibrate.json").string() + " --threads 2 > " +
                            (dir / "out").string() + " 2>&1";
    REQUIRE(WEXITSTATUS(std::system(cmd.c_str())) == 0);
    const std::string bytes = kessel::test::slurp(dir / "posterior.h5") +
                              kessel::test::slurp(dir / "posterior_map.json") +
                              kessel::test::slurp(dir / "posterior_mean.json");
    CHECK(io::hex(io::fnv1a(bytes)) == expected);
  }
}

// A batch's full likelihoods from the surrogate's handoffs (evaluate_batch: the fine solves of a
// chunk together, in lanes where they can) are each column's evaluate_with_payload, ℓ and payload
// to the bit, on 0104_0001 (stenosed vessels: the lanes' model).
TEST_CASE(
    "calibration problem: a batch's full likelihoods from handoffs are each column's own to the "
    "bit") {
  const json cfg = {{"model", case_file("vmr/reference/0104_0001_optimal_from_0d.json").string()},
                    {"observations", {{"from_model", true}, {"snr", 100}}},
                    {"smc", {{"particles", 100}, {"seed", 1}}}};
  const app::WindkesselCalibration problem(cfg, "test.json", 2);
  const smc::LogLikelihood* coarse = problem.surrogate();
  REQUIRE(coarse != nullptr);
  const int d = problem.dimension();
  constexpr int n = 10;
  const std::vector<double> file = problem.file_theta();
  Eigen::MatrixXd theta(d, n);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < d; ++i)
      theta(i, j) = file[static_cast<std::size_t>(i)] + 0.05 * std::sin(1.7 * j + i);
  Eigen::MatrixXd handoff(coarse->handoff_size(), n), payload(problem.payload_size(), n),
      alone(problem.payload_size(), n);
  Eigen::VectorXd screened(n), full(n);
  coarse->evaluate_batch(theta, screened, {0, 0, 2, {&handoff, nullptr}});
  problem.evaluate_batch(theta, full, {0, 0, 2, {&payload, &handoff}});
  const auto ws = problem.make_workspace();
  for (int j = 0; j < n; ++j) {
    const double a = problem.evaluate_with_payload(theta.col(j).data(), d, ws.get(),
                                                   alone.col(j).data(), handoff.col(j).data());
    CHECK(std::isfinite(a));
    CHECK(a == full[j]);
  }
  CHECK((payload.array() == alone.array()).all());
  CHECK(problem.transfer_fallbacks() == 0);
  CHECK(problem.lane_steps() > 0);  // the batch went through lanes, not column by column
}

TEST_CASE("calibration problem: particles whose clouds outgrow the machine's memory are refused before anything is allocated") {
  // 4 runs of 2.5·10^8 particles of 2 parameters: at least 8 bytes × 10^9 × (2 + 3) of clouds
  // alone, 40 GB, beyond 3/4 of the memory this process may use (checked below); 10^5 fit.
  const double memory = io::usable_memory_bytes();
  REQUIRE(memory > 0);
  json cfg = config_for(case_file("pulsatileFlow_R_RCR.json"), {{"kind", "log_total_resistance"}}, {{"from_model", true}});
  cfg["smc"] = {{"particles_per_run", 250000000}, {"runs", 4}, {"threads", 1}};
  std::string message;
  if (8.0 * 1e9 * 5 > io::kMemoryShare * memory) {
    CHECK(refusal(cfg, &message) == "smc.particles_per_run");
    CHECK(message.find("GiB") != std::string::npos);
  }
  cfg["smc"] = {{"particles", 1e12}, {"threads", 1}};
  CHECK(refusal(cfg) == "smc.particles");  // beyond the 1e9 bound of any integer count
  cfg["smc"] = {{"particles", 100000}, {"threads", 1}};
  CHECK(refusal(cfg) == "accepted");
}

TEST_CASE("calibration problem: a fixed number of MCMC moves beyond 10^4 per stage is refused") {
  json cfg = config_for(case_file("pulsatileFlow_R_RCR.json"), {{"kind", "log_total_resistance"}}, {{"from_model", true}});
  cfg["smc"]["mcmc_steps"] = 1e9;
  CHECK(refusal(cfg) == "smc.mcmc_steps");
  cfg["smc"]["mcmc_steps"] = 10000;
  CHECK(refusal(cfg) == "accepted");
}

TEST_CASE(
    "calibration problem: an open chamber's Emax from stroke volume, pressures and flow, with Emin "
    "bit-identical on 2 threads") {
  const fs::path model = case_file("chamber_elastance_inductor.json");
  const json parameters = json::array({entry("ventricle", "Emax", "log_scale", uniform(-0.5, 0.5)),
                                       entry("ventricle", "Emin", "log_scale", uniform(-0.5, 0.5))});
  const json observations = {
      {"quantities",
       {{{"variable", "Vc:ventricle"}, {"stat", "amplitude"}},
        {{"variable", "pressure:ventricle:valve1"}, {"stat", "max"}},
        {{"variable", "pressure:ventricle:valve1"}, {"stat", "min"}},
        {{"variable", "flow:valve1:vessel"}, {"stat", "mean"}}}},
      {"from_model", true},
      {"snr", 100}};
  const app::WindkesselCalibration problem(config_for(model, parameters, observations), "t.json", 1);
  CHECK(problem.parameter_names() == std::vector<std::string>{"ventricle.Emax", "ventricle.Emin"});
  check_round_trip(problem, {0.2, -0.3});
  // The same particles and weights, bit for bit, on 2 threads.
  json two = config_for(model, parameters, observations);
  two["smc"]["threads"] = 2;
  const app::WindkesselCalibration on_two(two, "t.json", 2);
  const smc::SmcResult a = smc::run(app::make_prior(problem.config()), problem, problem.config().smc);
  // At the periodic state these data fix mostly the ratio Emax/Emin (the filled volume is set
  // by Emin, the systolic pressure by Emax times it): the posterior is a ridge (measured at SNR
  // 1e4: sd 0.024 of ln Emax − ln Emin against 0.18 and 0.20 of each). With Emin known, Emax
  // alone is recovered.
  const app::WindkesselCalibration emax_only(
      config_for(model, json::array({parameters[0]}), observations), "t.json", 1);
  check_recovers(emax_only, {1.0 / std::sqrt(12.0)});
  const smc::SmcResult b = smc::run(app::make_prior(on_two.config()), on_two, on_two.config().smc);
  REQUIRE(a.particles().theta.size() == b.particles().theta.size());
  CHECK(a.particles().theta == b.particles().theta);
  CHECK(a.particles().normalized_weights() == b.particles().normalized_weights());
  // An activation parameter is written back into the chamber's activation_function.
  const app::WindkesselCalibration timing(
      config_for(model, json::array({entry("ventricle", "t_twitch", "log_scale", uniform(-0.2, 0.2))}),
                 observations),
      "t.json", 1);
  check_round_trip(timing, {0.1});
  CHECK(timing.model_json(std::vector<double>{0.1}.data())["chambers"][0]["activation_function"]["t_twitch"] ==
        doctest::Approx(0.3 * std::exp(0.1)).epsilon(1e-14));
}

// Data from another model file are looked up there by the name the config observes. In 0104_0001
// the one-to-one junction J3's two nodes are one unknown; in a data model where J3 is a
// BloodVesselJunction with a resistance they differ, and the value synthesized for
// pressure:J3:branch2_seg1 is that node's, not its upstream neighbour pressure:branch2_seg0:J3.
TEST_CASE("calibration problem: data from another model are read under the observed name") {
  const fs::path dir = scratch_dir("problem_alias");
  const fs::path model = case_file("vmr/reference/0104_0001_optimal_from_0d.json");
  json data = json::parse(kessel::test::slurp(model));
  for (auto& j : data["junctions"])
    if (j["junction_name"] == "J3") {
      j["junction_type"] = "BloodVesselJunction";
      j["junction_values"] = {{"R_poiseuille", {400.0}}};
    }
  std::ofstream(dir / "data.json") << data.dump();
  const json observations = {
      {"quantities", {{{"variable", "pressure:J3:branch2_seg1"}, {"stat", "mean"}}}},
      {"from_model", (dir / "data.json").string()}};
  const app::WindkesselCalibration problem(
      config_for(model, json::array({entry("RCR_0", "Rd", "log_scale", uniform(-1, 1))}),
                 observations),
      "t.json", 1);
  // The reference: the data model's own mean pressures at the two nodes, by a periodic solve.
  const io::LoadedModel d = io::load_model_file((dir / "data.json").string());
  const std::vector<lpn::Observable> obs = {
      {d.model->variable_index("pressure:J3:branch2_seg1"), lpn::Statistic::kMean, 0.0},
      {d.model->variable_index("pressure:branch2_seg0:J3"), lpn::Statistic::kMean, 0.0}};
  std::vector<double> means(2);
  lpn::Workspace ws(*d.model);
  REQUIRE(lpn::simulate_periodic(*d.model, d.settings, d.model->default_parameters().data(), {},
                                 obs, ws, means.data())
              .converged);
  CHECK(std::fabs(means[1] - means[0]) > 1e-2 * means[0]);  // the two nodes differ by R·Q
  CHECK(problem.config().values[0] ==
        doctest::Approx(means[0]).epsilon(1e-4));  // periodic tolerances
}
