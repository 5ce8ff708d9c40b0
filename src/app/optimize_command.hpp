#pragma once
// `kessel optimize INPUT.json OUTPUT.json`: 0D model optimization from trajectories (paper
// section 2.4, appendix B), reading svZeroDSolver's calibrator input unchanged and writing the
// optimized model as a complete svZeroDSolver input, with the optimizer's summary under the
// top-level key "_kessel_optimization" (which the forward reader ignores).
//
// Input: a model (vessels, junctions, boundary_conditions, simulation_parameters), `y` and
// optionally `dy` (variable name → samples), and `calibration_parameters`:
//   svZeroDCalibrator's keys   tolerance_gradient 1e-5, tolerance_increment 1e-10,
//                              maximum_iterations 100, calibrate_stenosis_coefficient true,
//                              set_capacitance_to_zero false, initial_damping_factor 1,
//                              calibrate (list of R_poiseuille, C, L, stenosis_coefficient; all)
//   kessel's additions         step_control "gradient_ratio" | "accept_reject",
//                              column_scaling false, row_scaling false,
//                              nonnegative (parameter names bounded below by 0; default
//                              R_poiseuille, C, L: [] fits freely as svZeroDCalibrator does),
//                              number_of_samples 100, sample_layout "closed" | "open"
// Junctions with ≥ 2 outlets become BloodVesselJunction (starting from zero unless already
// one); every vessel and junction must be of a type that has a parameter Jacobian.
// Bad input throws io::InputError naming the JSON path (the CLI prints it, exit 2).
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "optim/levenberg_marquardt.hpp"

namespace kessel::app {

inline constexpr const char* kOptimizationSummaryKey = "_kessel_optimization";
// Names the defaults that decide an optimization's result beyond its calibration_parameters
// (part of the pipeline's stage-3 identity: a change of them redoes the stage).
inline constexpr const char* kOptimizerDefaults = "nonnegative: the registry's nonnegative parameters";

// The keys of calibration_parameters (the one list; keys starting with '_' are ignored).
inline const std::set<std::string> kCalibrationParameterKeys = {
    "tolerance_gradient", "tolerance_increment", "maximum_iterations", "initial_damping_factor",
    "calibrate_stenosis_coefficient", "set_capacitance_to_zero", "calibrate", "step_control",
    "column_scaling", "row_scaling", "nonnegative", "number_of_samples", "sample_layout"};

struct OptimizeOutcome {
  optim::LmSummary summary;
  nlohmann::json output;              // the optimized model; null unless summary.usable()
  std::vector<std::string> warnings;  // loader warnings and notes on the written values
  int samples = 0;                    // observations used (after resampling)
  bool resampled = false;             // ẏ from the periodic spline (no `dy` given)
};

// The whole optimization of one parsed input document (`file` names it in messages).
// Throws io::InputError on bad input; numerical failure is summary.termination.
OptimizeOutcome optimize_document(const nlohmann::json& input, const std::string& file,
                                  const optim::IterationCallback& progress = {});

// Parses and checks an input as optimize_document does, building the least-squares problem,
// without running the optimizer (throws io::InputError).
void check_optimization_input(const nlohmann::json& input, const std::string& file);

// Checks a calibration_parameters object (found at `path` of `file`) as optimize_document
// would; throws io::InputError naming the offending key.
void validate_calibration_parameters(const nlohmann::json& parameters, const std::string& file,
                                     const std::string& path);

// argv[1] == "optimize", argv[2] = INPUT, argv[3] = OUTPUT. Returns kExitOk, kExitNumerical
// (nothing written) or kExitBadInput (usage); throws io::InputError for bad input.
int optimize_command(int argc, char** argv);
std::string optimize_help();  // the text of `kessel optimize --help`

}  // namespace kessel::app
