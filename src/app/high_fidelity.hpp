#pragma once
// The high-fidelity side of the pipeline (paper Figure 2, bottom; section 3.1.2): what a 3D job
// needs (svSolver's rcrt.dat and a Windkessel table), the trajectories it returns (the
// calibrator's {"y": {variable: samples}, "dy": {...}} over one cardiac cycle), a 0D model's
// periodic trajectories in the same format (the surrogate mode and the error metrics), and the
// error metrics ε_P,max and ε_Q,max of a 0D model against high-fidelity results.
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "io/svzerod_model.hpp"

namespace kessel::app {

// svSolver's rcrt.dat for the RCR outlets of a model document, in file order: the largest
// number of distal-pressure points, then per outlet that number, Rp, C, Rd and the (t, P_d)
// pairs (constant P_d over [0, T]).
std::string rcrt_dat(const nlohmann::json& model_doc, double cardiac_period);
// The same values as a JSON table (names, Rp, C, Rd, Pd, in rcrt.dat's order).
nlohmann::json windkessel_table(const nlohmann::json& model_doc);

// Every flow and pressure variable of the model over its last cardiac cycle at the periodic
// state (from the steady pre-run, 40 cycles or more until the last one repeats itself), all time steps, both ends included ("closed"
// layout): {"y": {...}, "dy": {...}}. Throws io::InputError naming `file` if the solve fails,
// StopRequest (app/signals.hpp) at the end of the cycle during which a stop was asked for.
nlohmann::json periodic_trajectories(const io::LoadedModel& model, const std::string& file);

// Checks a high-fidelity results document: "y" an object of arrays of finite numbers, all of one
// length ≥ 2, "dy" (optional) the same shape; throws io::InputError naming file and JSON path.
void validate_results(const nlohmann::json& results, const std::string& file);

// Throws io::InputError naming file if the results lack a cap's pressure or flow.
void require_cap_variables(const io::LoadedModel& model, const nlohmann::json& results, const std::string& file);

// ε_P,max over the caps (inlet and outlets) and ε_Q,max over the outlets (section 3.1.2,
// Pfaller et al. 2022) of a 0D model's periodic trajectories against high-fidelity samples, the
// 0D trajectory interpolated linearly at the samples' instants (closed layout: t_j = j·T/(n−1);
// open: j·T/n).
struct ErrorMetrics {
  double pressure = 0.0;  // ε_P,max
  double flow = 0.0;      // ε_Q,max
  int caps = 0, outlets = 0;
};
ErrorMetrics error_metrics(const io::LoadedModel& model, const nlohmann::json& zero_d,
                           const nlohmann::json& high_fidelity, bool closed_layout,
                           const std::string& results_file);

}  // namespace kessel::app
