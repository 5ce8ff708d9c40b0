#include "lpn/workspace.hpp"

namespace kessel::lpn {

const char* to_string(SolveStatus status) {
  switch (status) {
    case SolveStatus::kOk: return "ok";
    case SolveStatus::kNewtonDidNotConverge: return "Newton iteration did not converge";
    case SolveStatus::kSingularMatrix: return "singular system matrix";
    case SolveStatus::kNonFinite: return "non-finite value in the solution";
    case SolveStatus::kNoPeriodicState: return "no periodic state within the cycle limit";
    case SolveStatus::kTooManySteps: return "the cycle-to-cycle rule asks for more than 1e9 time steps";
    case SolveStatus::kStopped: return "stopped on request";
  }
  return "unknown";
}

Workspace::Workspace(const Model& model) {
  const auto nnz = static_cast<std::size_t>(model.pattern().nnz());
  const auto n = static_cast<std::size_t>(model.num_variables());
  for (auto* v : {&E, &F, &dc_dy, &dc_dydot, &K}) v->assign(nnz, 0.0);
  for (auto* v : {&c_time, &c_solution, &r, &correction, &y, &ydot, &y_next, &ydot_next})
    v->assign(n, 0.0);
  z.assign(2 * n, 0.0);
  // At most two entries per element: refactor() never allocates within a step.
  stenosis_k.reserve(2 * static_cast<std::size_t>(model.num_elements()));
  M_rows.ptr.assign(n + 1, 0);
  M_rows.col.reserve(2 * nnz);
  M_rows.val.reserve(2 * nnz);
  int offset = 0, time_offset_end = 0;
  std::size_t max_local = 0;
  for (int i = 0; i < model.num_elements(); ++i) {
    state_offset.push_back(offset);
    offset += model.element(i).num_state_constants();
    time_offset.push_back(time_offset_end);
    time_offset_end += model.element(i).num_time_values();
    max_local = std::max(max_local, model.element(i).variables().size());
  }
  state_constants.assign(static_cast<std::size_t>(offset), 0.0);
  time_values.assign(static_cast<std::size_t>(time_offset_end), 0.0);
  local_y.assign(max_local, 0.0);
  local_ydot.assign(max_local, 0.0);
  nonlinear.reserve(static_cast<std::size_t>(model.num_elements()));
  stenosis.reserve(static_cast<std::size_t>(model.num_elements()));
  nonlinear_other.reserve(static_cast<std::size_t>(model.num_elements()));
  nonlinear_rows.reserve(n);
  nonlinear_entries.reserve(nnz);
  row_flag.assign(n, 0);
  M_pos.assign(2 * nnz, -1);
  time_slot_flag.assign(nnz, 0);
  for (int i = 0; i < model.num_elements(); ++i) {
    const Element& e = model.element(i);
    if (!e.time_varying_matrix()) continue;
    const int n_vars = static_cast<int>(e.variables().size());
    for (const auto& [eq, var] : e.time_structure()) {
      const int k = model.element_slots(i)[eq * n_vars + var];
      if (time_slot_flag[static_cast<std::size_t>(k)] == 0) time_slots.push_back(k);
      time_slot_flag[static_cast<std::size_t>(k)] = 1;
    }
  }
  // On the peer's Newton path K is refactored at every iterate and the hard valves' entries move
  // between iterates: a base rarely serves two updates, and each new base costs one solve per
  // slot (closedLoopHeart_singleVessel: 35 % of the run in those solves).
  if (!model.peer_newton_path()) lu.allow_updates(model.pattern(), time_slots);
}

}  // namespace kessel::lpn
