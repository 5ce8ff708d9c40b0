// Calibrating a closed-loop heart (app/calibration_problem.hpp on lpn::simulate_periodic's
// closed-loop solve): the synthetic truth of the left ventricle's Emax and Emin and the aortic
// valve's Rmin, from the ventricle's max and min pressure, the aortic max pressure, stroke volume
// and cardiac output (σ = 0.3 % of each: the valve's resistance shows only in the 2.6 mmHg
// systolic gradient), is recovered within the posterior sd (measured: sd 0.017, 0.010, 0.12 of
// priors 0.23, 0.23, 0.58); the posterior is bit-identical on 1 and 2 threads.
#include <doctest/doctest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "../../support/cli.hpp"
#include "../calibration_support.hpp"
#include "app/windkessel_calibration.hpp"
#include "smc/sampler.hpp"

namespace {

using namespace kessel;
using namespace kessel::test;
using nlohmann::json;

}  // namespace

TEST_CASE(
    "calibration problem: a closed-loop heart's LV Emax, Emin and aortic valve Rmin from "
    "pressures, stroke volume and cardiac output") {
  // closedLoopHeart_singleVessel in kessel's blocks: four chambers, four tanh valves, a
  // pulmonary RC and a systemic vessel chain, no boundary condition.
  const auto model = case_file("closedLoopHeart_singleVessel_decomposed.json");
  const json parameters = json::array({entry("LV", "Emax", "log_scale", uniform(-0.4, 0.4)),
                                       entry("LV", "Emin", "log_scale", uniform(-0.4, 0.4)),
                                       entry("AV", "Rmin", "log_scale", uniform(-1.0, 1.0))});
  const json observations = {{"quantities",
                              {{{"variable", "pressure:LV:AV"}, {"stat", "max"}},
                               {{"variable", "pressure:LV:AV"}, {"stat", "min"}},
                               {{"variable", "pressure:AV:aortic_cap"}, {"stat", "max"}},
                               {{"variable", "Vc:LV"}, {"stat", "amplitude"}},
                               {{"variable", "flow:AV:aortic_cap"}, {"stat", "mean"}}}},
                             {"from_model", true},
                             {"snr", 1e5}};  // σ = 0.3 % of each value (SNR is a power ratio)
  json one = config_for(model, parameters, observations);
  one["smc"]["particles"] = 200;
  const app::WindkesselCalibration problem(one, "t.json", 1);
  CHECK(problem.parameter_names() == std::vector<std::string>{"LV.Emax", "LV.Emin", "AV.Rmin"});
  const smc::SmcResult a =
      smc::run(app::make_prior(problem.config()), problem, problem.config().smc);
  check_recovers(problem, posterior_of(problem, a),
                 {0.8 / std::sqrt(12.0), 0.8 / std::sqrt(12.0), 2.0 / std::sqrt(12.0)});
  check_same_on_two_threads(one, a);
}

// The same on the peer's own closedLoopHeart_singleVessel (the monolithic heart with its hard
// valves): the LV's elastance scaling Elv_s, the RV's Erv_s and the aortic valve's resistance
// Rlv_ao, from the LV's max and min pressure, the aortic max pressure, the LV's stroke volume
// and the cardiac output at σ = 1 % of each: recovered within the posterior sd (measured: sd
// 0.036, 0.095, 0.10 of priors 0.23, 0.23, 0.58), bit-identical on 1 and 2 threads.
TEST_CASE(
    "calibration problem: the monolithic closed-loop heart's Elv_s, Erv_s and Rlv_ao from "
    "pressures, stroke volume and cardiac output") {
  const auto model = case_file("closedLoopHeart_singleVessel.json");
  const json parameters = json::array({entry("CLH", "Elv_s", "log_scale", uniform(-0.4, 0.4)),
                                       entry("CLH", "Erv_s", "log_scale", uniform(-0.4, 0.4)),
                                       entry("CLH", "Rlv_ao", "log_scale", uniform(-1.0, 1.0))});
  const json observations = {{"quantities",
                              {{{"variable", "P_LV:CLH"}, {"stat", "max"}},
                               {{"variable", "P_LV:CLH"}, {"stat", "min"}},
                               {{"variable", "pressure:CLH:J_heart_outlet"}, {"stat", "max"}},
                               {{"variable", "V_LV:CLH"}, {"stat", "amplitude"}},
                               {{"variable", "flow:CLH:J_heart_outlet"}, {"stat", "mean"}}}},
                             {"from_model", true},
                             {"snr", 1e4}};
  json one = config_for(model, parameters, observations);
  one["smc"]["particles"] = 200;
  const app::WindkesselCalibration problem(one, "t.json", 1);
  CHECK(problem.parameter_names() ==
        std::vector<std::string>{"CLH.Elv_s", "CLH.Erv_s", "CLH.Rlv_ao"});
  const smc::SmcResult a =
      smc::run(app::make_prior(problem.config()), problem, problem.config().smc);
  check_recovers(problem, posterior_of(problem, a),
                 {0.8 / std::sqrt(12.0), 0.8 / std::sqrt(12.0), 2.0 / std::sqrt(12.0)});
  check_same_on_two_threads(one, a);
}
