// Identifiability (paper section 3.1.1): simulate each VMR reference model, sample y and ẏ at
// 100 points of the last cycle at every node, start the optimization from all parameters = 0
// and recover every vessel's R, L, C with coefficient of determination 1.0 (to 4 digits) and
// the stenosis coefficients with R² ≥ 0.95.
//
// The samples are the generalized-α stage values y_n + α_f(y_{n+1} − y_n), ẏ_n + α_m(ẏ_{n+1} −
// ẏ_n) of 100 equally spaced steps: the integrator solves the model's equations there (to its
// Newton tolerance). The end-of-step values it outputs satisfy them only to O(Δt), since
// α_m ≠ α_f (5/6 and 2/3 for ρ∞ = 0.5); with those, R comes out with R² ≈ 0.9997 (0104_0001)
// and the stenosis coefficients of 0080_0001 are not identifiable (R² ≈ 0.4).
#include <doctest/doctest.h>

#include <cmath>
#include <string>

#include "app/optimize_command.hpp"
#include "support.hpp"

namespace {

using namespace kessel;
using nlohmann::json;

void check_identifiable(const std::string& name, const json& options = json::object()) {
  const json ref = test::read_case("vmr/reference/" + name + "_optimal_from_0d.json");
  const io::LoadedModel truth = io::load_model(ref, name);
  const io::StateRecorder states = test::simulate(truth);
  const int n_stored = states.size();
  REQUIRE(n_stored >= 100);
  const double rho = truth.settings.rho_infty;
  const double alpha_m = (3.0 - rho) / (2.0 * (1.0 + rho)), alpha_f = 1.0 / (1.0 + rho);
  json y = json::object(), dy = json::object();
  for (const auto& [var, v] : truth.model->named_variables()) {  // a merged node's under both names
    json a = json::array(), b = json::array();
    for (int k = 0; k < 100; ++k) {
      const int s = static_cast<int>(std::lround(k * (n_stored - 2) / 99.0));
      a.push_back(states.y(s)[v] + alpha_f * (states.y(s + 1)[v] - states.y(s)[v]));
      b.push_back(states.ydot(s)[v] + alpha_m * (states.ydot(s + 1)[v] - states.ydot(s)[v]));
    }
    y[var] = a;
    dy[var] = b;
  }
  json input = ref;
  for (auto& v : input["vessels"])
    for (auto& [key, value] : v["zero_d_element_values"].items()) value = 0.0;
  for (auto& j : input["junctions"])
    if (j.contains("junction_values"))
      for (auto& [key, list] : j["junction_values"].items())
        for (auto& value : list) value = 0.0;
  input["y"] = y;
  input["dy"] = dy;
  input["calibration_parameters"] = options;  // empty: the peer's defaults
  const app::OptimizeOutcome out = app::optimize_document(input, name);
  CAPTURE(out.summary.brief_report());
  REQUIRE(out.summary.usable());
  for (const char* key : {"R_poiseuille", "L", "C"}) {
    const double r2 =
        test::r_squared(test::vessel_values(out.output, key), test::vessel_values(ref, key));
    MESSAGE(name << ": 1 - R² of " << std::string(key) << " = " << 1.0 - r2);
    CHECK(r2 >= 0.99995);  // 1.0000 to four digits
  }
  const double r2_s = test::r_squared(test::vessel_values(out.output, "stenosis_coefficient"),
                                      test::vessel_values(ref, "stenosis_coefficient"));
  MESSAGE(name << ": 1 - R² of stenosis_coefficient = " << 1.0 - r2_s);
  CHECK(r2_s >= 0.95);
}

}  // namespace

TEST_CASE("identifiability: 0104_0001 parameters recovered from its own simulation") {
  check_identifiable("0104_0001");
}

TEST_CASE("identifiability: 0140_2001 parameters recovered from its own simulation") {
  check_identifiable("0140_2001");
}

TEST_CASE("identifiability: 0080_0001 parameters recovered from its own simulation") {
  check_identifiable("0080_0001");
}

TEST_CASE("identifiability: accept/reject with row and column scaling recovers them too") {
  // Consistent data have a zero-residual optimum, which no weighting of the rows moves.
  const json robust = {{"step_control", "accept_reject"},
                       {"column_scaling", true},
                       {"row_scaling", true},
                       {"maximum_iterations", 200}};
  check_identifiable("0104_0001", robust);
  check_identifiable("0080_0001", robust);
}
