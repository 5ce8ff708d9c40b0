// The command itself: bad input gives a one-line error naming the variable or block, exit code
// 2 and no output file; a good run writes a model that the forward reader and `kessel
// simulate` accept. The CLI's error handling is reproduced by run() (cli.cpp turns
// io::InputError into the message and exit 2); the installed binary is checked too once
// `kessel optimize` is wired into it.
#include <doctest/doctest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "app/cli.hpp"
#include "app/optimize_command.hpp"
#include "io/input_error.hpp"
#include "../support/cli.hpp"
#include "support.hpp"

namespace {

using namespace kessel;
using nlohmann::json;
namespace fs = std::filesystem;

fs::path scratch() {
  const fs::path dir =
      fs::temp_directory_path() / ("kessel_test_optim_" + std::to_string(getpid()));
  fs::create_directories(dir);
  return dir;
}

void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

// optimize_command with the CLI's handling of bad input.
int run(const fs::path& in, const fs::path& out, std::string& message) {
  std::string a0 = "kessel", a1 = "optimize", a2 = in.string(), a3 = out.string();
  char* argv[] = {a0.data(), a1.data(), a2.data(), a3.data(), nullptr};
  try {
    return app::optimize_command(4, argv);
  } catch (const io::InputError& e) {
    message = e.what();
    return app::kExitBadInput;
  }
}

// Runs a bad input; returns the message after checking exit code, one line, nothing written.
std::string bad(const std::string& label, const std::string& text) {
  CAPTURE(label);
  const fs::path dir = scratch(), in = dir / (label + ".json"), out = dir / (label + ".out.json");
  write(in, text);
  fs::remove(out);
  std::string message;
  CHECK(run(in, out, message) == app::kExitBadInput);
  CHECK(!message.empty());
  CHECK(message.find('\n') == std::string::npos);
  CHECK(!fs::exists(out));
  CHECK(!test::temporary_left(out));
  MESSAGE(label << ": " << message);
  return message;
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

json steady() { return test::read_case("steadyFlow_calibration.json"); }

}  // namespace

TEST_CASE("optimize command: a missing y or dy series names the variable and its block") {
  json doc = steady();
  doc["y"].erase("flow:branch0_seg0:OUT");
  std::string m = bad("missing_y", doc.dump());
  CHECK(contains(m, "y"));
  CHECK(contains(m, "'flow:branch0_seg0:OUT'"));
  CHECK(contains(m, "'branch0_seg0'"));

  doc = steady();
  doc["dy"].erase("pressure:INFLOW:branch0_seg0");
  m = bad("missing_dy", doc.dump());
  CHECK(contains(m, ": dy: "));
  CHECK(contains(m, "'pressure:INFLOW:branch0_seg0'"));

  doc = steady();
  doc.erase("y");
  CHECK(contains(bad("no_y", doc.dump()), "'y'"));

  // A series under a name the model does not have (a typo) is refused, not ignored.
  doc = steady();
  doc["y"]["flow:branch0_seg0:OUTT"] = doc["y"]["flow:branch0_seg0:OUT"];
  m = bad("unknown_y", doc.dump());
  CHECK(contains(m, "y.flow:branch0_seg0:OUTT: no variable of the model has this name"));
  doc = steady();
  doc["dy"]["pressure:nowhere"] = doc["dy"]["pressure:INFLOW:branch0_seg0"];
  CHECK(contains(bad("unknown_dy", doc.dump()), "dy.pressure:nowhere: no variable of the model has this name"));
}

TEST_CASE("optimize command: unequal lengths and non-finite samples name the series") {
  json doc = steady();
  doc["y"]["pressure:branch0_seg0:OUT"].erase(0);
  std::string m = bad("short_y", doc.dump());
  CHECK(contains(m, "y.pressure:branch0_seg0:OUT"));
  CHECK(contains(m, "has 100 samples"));
  CHECK(contains(m, "101"));

  doc = steady();
  doc["dy"]["flow:INFLOW:branch0_seg0"].push_back(0.0);
  m = bad("long_dy", doc.dump());
  CHECK(contains(m, "dy.flow:INFLOW:branch0_seg0"));

  // 1e999 parses as infinity; null is not a number.
  doc = steady();
  doc["y"]["flow:INFLOW:branch0_seg0"][7] = 123456.0;
  std::string text = doc.dump();
  text.replace(text.find("123456.0"), 8, "1e999");
  m = bad("infinite", text);
  CHECK(contains(m, "y.flow:INFLOW:branch0_seg0[7]"));
  CHECK(contains(m, "finite"));
  doc = steady();
  doc["dy"]["pressure:branch0_seg0:OUT"][3] = nullptr;
  m = bad("null", doc.dump());
  CHECK(contains(m, "dy.pressure:branch0_seg0:OUT[3]"));
}

TEST_CASE("optimize command: a block type that cannot be optimized is named") {
  json doc = steady();
  doc["vessels"][0]["zero_d_element_type"] = "BloodVesselCRL";
  std::string m = bad("crl", doc.dump());
  CHECK(contains(m, "vessels[0].zero_d_element_type"));
  CHECK(contains(m, "'branch0_seg0'"));
  CHECK(contains(m, "BloodVesselCRL"));
  CHECK(contains(m, "cannot be optimized"));

  // A junction with two inlets and two outlets has no BloodVesselJunction form.
  json net = test::read_case("vmr/input/0104_0001_calibrate_from_0d.json");
  json& j0 = net["junctions"][0];
  const int first_out = j0["outlet_vessels"][0].get<int>();
  j0["inlet_vessels"].push_back(first_out);
  j0["outlet_vessels"].erase(0);
  m = bad("two_inlets", net.dump());
  CHECK(contains(m, "junctions[0]"));
  CHECK(contains(m, "'J0'"));
  CHECK(contains(m, "cannot be optimized"));

  net = test::read_case("vmr/input/0104_0001_calibrate_from_0d.json");
  net["junctions"][0]["junction_type"] = "resistive_junction";
  net["junctions"][0]["junction_values"] = {{"R", 1.0}};
  m = bad("resistive", net.dump());
  CHECK(contains(m, "junctions[0].junction_type"));
  CHECK(contains(m, "resistive_junction"));

  // A BloodVesselRC (no R_poiseuille to add) is named as such, valves and chambers before the fit.
  doc = steady();
  doc["vessels"][0]["zero_d_element_type"] = "BloodVesselRC";
  doc["vessels"][0]["zero_d_element_values"] = {{"Rpd", 1.0}, {"Cp", 1e-3}};
  m = bad("rc", doc.dump());
  CHECK(contains(m, "vessels[0].zero_d_element_type"));
  CHECK(contains(m, "BloodVesselRC cannot be optimized"));
  doc = steady();
  doc["valves"] = json::array({{{"type", "PiecewiseValve"}, {"name", "v"}, {"params", json::object()}}});
  m = bad("valves", doc.dump());
  CHECK(contains(m, "valves[0]: a model with valves cannot be optimized"));
  // The closed-loop heart and the coupling blocks, refused the same way (not an abort on the
  // junctions' places in the file, which the coupling blocks would shift).
  for (const char* key : {"closed_loop_blocks", "external_solver_coupling_blocks"}) {
    CAPTURE(key);
    doc = steady();
    doc[key] = json::array({json::object()});
    m = bad(key, doc.dump());
    CHECK(contains(m, std::string(key) + "[0]: a model with " + key + " cannot be optimized"));
  }
}

TEST_CASE("optimize command: bad calibration_parameters name the field") {
  json doc = steady();
  doc["calibration_parameters"]["maximum_iteration"] = 5;  // typo
  CHECK(contains(bad("typo", doc.dump()), "calibration_parameters.maximum_iteration"));
  doc = steady();
  doc["calibration_parameters"]["tolerance_gradient"] = -1.0;
  CHECK(contains(bad("negative_tol", doc.dump()), "calibration_parameters.tolerance_gradient"));
  doc = steady();
  doc["calibration_parameters"]["calibrate"] = json::array();
  CHECK(contains(bad("calibrate_nothing", doc.dump()), "calibration_parameters.calibrate: an empty list fits nothing"));
  doc = steady();
  doc["calibration_parameters"]["nonnegative"] = {"Q"};
  CHECK(contains(bad("bound_name", doc.dump()), "calibration_parameters.nonnegative[0]"));
  doc = steady();
  doc["calibration_parameters"]["step_control"] = "trust_region";
  CHECK(contains(bad("control", doc.dump()), "accept_reject"));
  CHECK(contains(bad("malformed", "{\"y\": [1, 2"), "malformed JSON"));
  // Counts are bounded before anything is allocated or iterated.
  doc = steady();
  doc["calibration_parameters"]["maximum_iterations"] = 1e8;
  CHECK(contains(bad("iterations", doc.dump()), "calibration_parameters.maximum_iterations: must be at most 1000000"));
  doc = steady();
  doc["calibration_parameters"]["number_of_samples"] = 2e9;
  CHECK(contains(bad("samples", doc.dump()), "calibration_parameters.number_of_samples: must be at most 1000000"));
  doc = steady();
  doc["calibration_parameters"]["initial_damping_factor"] = 1e308;  // at or above λ's cap
  CHECK(contains(bad("damping", doc.dump()), "calibration_parameters.initial_damping_factor: must be < 1e+32"));
  doc = steady();
  doc["calibration_parameters"]["number_of_samples"] = 50.5;
  CHECK(contains(bad("samples_fraction", doc.dump()), "calibration_parameters.number_of_samples: must be an integer"));
}

TEST_CASE("optimize command: the written model runs in the forward solver and kessel simulate") {
  const fs::path dir = scratch(), out = dir / "0104_optimized.json";
  fs::remove(out);
  std::string message;
  REQUIRE(run(test::case_path("vmr/input/0104_0001_calibrate_from_0d.json"), out, message) ==
          app::kExitOk);
  REQUIRE(fs::exists(out));
  const io::LoadedModel loaded = io::load_model_file(out.string());  // ignores the summary key
  CHECK(loaded.json.at(app::kOptimizationSummaryKey).at("termination") == "converged");
  // Written as svZeroDCalibrator does: pretty, indent 4, keys sorted.
  std::ifstream f(out);
  std::stringstream text;
  text << f.rdbuf();
  CHECK(text.str().rfind("{\n    \"", 0) == 0);
  // Through the binary.
  const std::string csv = (dir / "0104_optimized.csv").string();
  const std::string cmd =
      std::string(KESSEL_BINARY) + " simulate " + out.string() + " " + csv + " 2>/dev/null";
  CHECK(WEXITSTATUS(std::system(cmd.c_str())) == 0);
  CHECK(fs::exists(csv));
}

TEST_CASE("optimize command: the kessel binary exits 2 with one line on bad input") {
  const fs::path dir = scratch(), in = dir / "binary_bad.json", out = dir / "binary_bad.out.json",
                 err = dir / "binary_bad.err";
  json doc = steady();
  doc["y"].erase("flow:branch0_seg0:OUT");
  write(in, doc.dump());
  fs::remove(out);
  const std::string cmd = std::string(KESSEL_BINARY) + " optimize " + in.string() + " " +
                          out.string() + " > /dev/null 2> " + err.string();
  const int status = WEXITSTATUS(std::system(cmd.c_str()));
  std::ifstream f(err);
  std::stringstream buffer;
  buffer << f.rdbuf();
  const std::string text = buffer.str();
  CHECK(!contains(text, "unknown command"));
  CHECK(status == app::kExitBadInput);
  CHECK(contains(text, "'flow:branch0_seg0:OUT'"));
  CHECK(std::count(text.begin(), text.end(), '\n') == 1);
  CHECK(!fs::exists(out));
}

TEST_CASE("optimize command: a numerical failure exits 1 and writes nothing") {
  // Samples of 1e200 are finite, but their squared residuals overflow: S(x₀) = inf.
  json doc = steady();
  for (auto& [name, series] : doc["y"].items())
    for (auto& v : series) v = v.get<double>() * 1e198;
  const fs::path dir = scratch(), in = dir / "overflow.json", out = dir / "overflow.out.json";
  write(in, doc.dump());
  fs::remove(out);
  std::string message;
  CHECK(run(in, out, message) == app::kExitNumerical);
  CHECK(message.empty());
  CHECK(!fs::exists(out));
  const app::OptimizeOutcome o = app::optimize_document(doc, "overflow.json");
  CHECK(o.summary.termination == optim::Termination::kNonFinite);
  CHECK(o.output.is_null());
}
