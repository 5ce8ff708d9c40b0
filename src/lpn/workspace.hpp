#pragma once
// Everything one forward solve mutates, owned by one thread (move-only). Sized once from a
// Model; no allocation happens inside a time step.
#include <vector>

#include "lpn/elements/blood_vessel.hpp"
#include "lpn/model.hpp"
#include "lpn/sparse_lu.hpp"

namespace kessel::lpn {

enum class SolveStatus { kOk, kNewtonDidNotConverge, kSingularMatrix, kNonFinite, kNoPeriodicState, kTooManySteps,
                         kStopped };
const char* to_string(SolveStatus status);

struct SolveCounters {
  long steps = 0;
  long newton_iterations = 0;
  long factorizations = 0;  // full ones (NumericLu::factor not by a low-rank update)
  long updates = 0;         // low-rank updates of the last factorization (a chamber's E(t))
  long tangent_steps = 0;  // GeneralizedAlpha::tangent calls
  long halved_steps = 0;   // steps taken as two half steps (Newton did not converge)
};

class Workspace {
 public:
  explicit Workspace(const Model& model);
  Workspace(Workspace&&) noexcept = default;
  Workspace& operator=(Workspace&&) noexcept = default;
  Workspace(const Workspace&) = delete;
  Workspace& operator=(const Workspace&) = delete;

  // Value arrays on the model's pattern.
  std::vector<double> E, F, dc_dy, dc_dydot, K;
  // Length num_variables(): residual parts and the states of one generalized-α step.
  std::vector<double> c_time, c_solution, r, y, ydot, y_next, ydot_next;
  // The generalized-α iterate, stacked: z = [ẏ_{n+α_m}; y_{n+α_f}] (length 2n).
  std::vector<double> z;
  // The nonzeros of [E F] by rows (rebuilt by assemble_matrices; a time-varying element's
  // entries updated in place each step): residual = M·z + c.
  struct Rows {
    std::vector<int> ptr, col;
    std::vector<double> val;
  } M_rows;
  // Where E's slot k sits in M_rows.val (M_pos[k]) and F's (M_pos[nnz + k]); −1: not stored.
  std::vector<int> M_pos;
  // The slots the time-varying-matrix elements write (a chamber's E(t)): kept in M_rows even
  // when zero, so that each step updates their values in place instead of rebuilding M_rows.
  std::vector<int> time_slots;
  std::vector<unsigned char> time_slot_flag;
  std::vector<double> state_constants;  // per element, at state_offset[i]
  std::vector<int> state_offset;
  std::vector<double> time_values;  // per element, at time_offset[i] (Element::num_time_values)
  std::vector<int> time_offset;
  std::vector<int> nonlinear;  // elements with a solution-dependent part for the current α
  // Of those, the stenotic BloodVessels as flat terms and the others (stamped through Element).
  std::vector<StenosisTerm> stenosis;
  std::vector<int> nonlinear_other;
  // Per stenosis term, K − (α_m·E + α_f·γ·Δt·F) at its Q_in entries of rows 0 and 1 in the last
  // factorization (GeneralizedAlpha::refactor; assemble_stenosis_residual).
  std::vector<double> stenosis_k;
  // The last Newton correction, where the residual after it is formed from it (the two swap).
  std::vector<double> correction;
  std::vector<int> nonlinear_rows;  // the equations of the nonlinear elements, ascending
  // The pattern's entries in those rows (where ∂c/∂y, ∂c/∂ẏ can be nonzero): slot, row, column.
  struct Entry {
    int slot, row, col;
  };
  std::vector<Entry> nonlinear_entries;
  std::vector<unsigned char> row_flag;  // scratch, length num_variables()
  // Per-element local copies of (y, ẏ) for stamp_solution.
  std::vector<double> local_y, local_ydot;
  // Sensitivities for periodic shooting (lpn/periodic.hpp): δy, δẏ row-major n×m, and the
  // tangent's right-hand sides; sized on first use.
  std::vector<double> S_y, S_ydot, tangent_rhs, tangent_w;
  // The last answers of the periodic solve's quietest phase with their inputs
  // (lpn/periodic.cpp): the same inputs give it again without sweeping the cycle. Two grids ask
  // for two (the fine grid's transfer time, the coarse start).
  struct QuietestPhase {
    const Model* model;
    std::vector<double> inputs;
    int phase;
  };
  static constexpr std::size_t kQuietestKept = 4;
  std::vector<QuietestPhase> quietest;
  NumericLu lu;
  bool factor_current = false;  // lu holds a factorization of the current K
  bool factor_fresh = false;  // made during the last accepted step (not only chord corrections)
  double chord_rate = 0.0;  // last measured contraction of a chord correction; 0: none since
                            // the last factorization
  SolveCounters counters;
};

}  // namespace kessel::lpn
