#pragma once
// W runs of one model through one generalized-α time loop ("lanes"). Each array holds the W
// runs' values of an entry side by side, so that every operation of a step (residual, stenosis
// terms, refactorization, triangular solves, update) works on W independent values: the
// solves' chains of dependent loads overlap and the rest vectorizes. Each lane does exactly
// the operations GeneralizedAlpha::step does on its own Workspace, in the same order, and takes
// its own Newton decisions (chord or refactorization, convergence): a run's states are those of
// the run alone, to the bit, whichever runs share its loop.
// For models whose only nonlinear terms are stenoses (assemble_stenosis_residual), without hard
// valves or a time-varying matrix, off the peer's Newton path, without partial replays (which
// serve hard valves) and above the dense-inverse size.
// The lanes share one pivot order: each lane's own, from its first factorization (load()
// refuses lanes whose orders differ). A step that needs what lanes do not do (a fresh pivot
// order, half steps, a non-finite value) is handed back: store() gives the state before it, and
// GeneralizedAlpha::step takes it lane by lane.
#include <cstdint>
#include <vector>

#include "lpn/integrator.hpp"

namespace kessel::lpn {

class Lanes {
 public:
  static constexpr int W = 4;
  using Spaces = Workspace* const (&)[W];
  // Whether lanes can integrate this model (ws after GeneralizedAlpha::begin).
  static bool supports(const Model& model, const Workspace& ws);
  // A hash of what load() needs the lanes to share (the pivot order and the factors' pattern,
  // ws after a factorization): runs with different keys never share lanes.
  static std::uint64_t order_key(const Workspace& ws);
  Lanes(const Model& model, IntegratorSettings settings);
  // Takes the W workspaces' states, each after begin() and a factorization (a step); false if
  // the lanes do not share one structure (pattern of [E F], stenosis terms, pivot order).
  bool load(Spaces ws);
  // Advances every lane l from t_n[l] by one step; false: some lane's step is one lanes do not
  // take (above), and store() then gives every lane's state before it.
  bool step(const double* const (&params)[W], const double (&t_n)[W], const EvalContext& ctx);
  // Writes the lanes' states back into the workspaces given to load().
  void store() const;
  // Lane l's y after the last step, length num_variables().
  void y(int l, double* out) const;
  void ydot(int l, double* out) const;

 private:
  // A lane-interleaved factorization: L, Ũ, diag(U)⁻¹ (NumericLu's) and GeneralizedAlpha's
  // K − K_lin at the stenosis terms.
  struct Factor {
    std::vector<double> L, Us, inv_diag, stenosis_k;
  };
  struct Lane {  // per-lane scalars of GeneralizedAlpha's Workspace
    bool factor_current = false, factor_fresh = false;
    double chord_rate = 0.0;
    SolveCounters counters;
  };
  bool same_structure(const Workspace& a, const Workspace& b) const;
  void gather(Spaces ws);
  bool newton();
  void full_residual(double* res);
  void stenosis_residual(const bool* finite, double* res);
  typedef double v4 __attribute__((vector_size(32)));
  typedef long long v4i __attribute__((vector_size(32)));
  void stenosis_terms(const double* d, v4* max_abs, v4i* nan);
  static void finish(const v4& max_abs, const v4i& nan, const bool* finite, double* res);
  bool refactor(const bool* need);
  void replay(const double* K, Factor& out);
  bool checks(int l, const Factor& f) const;
  void merge(const bool* need);
  void solve(double* rhs);
  void correct(const bool* active, bool* finite);

  const Model& model_;
  IntegratorSettings settings_;
  GeneralizedAlpha alpha_;
  Workspace* ws_[W] = {};
  int n_ = 0, nnz_ = 0, n_l_ = 0, n_u_ = 0;
  // Shared structure (lane 0's, equal in all lanes): [E F] rows, stenosis terms, LU schedule.
  std::vector<int> m_ptr_, m_col_, st_q_, st_row_, st_dy0_, st_dy1_, st_dydot1_;
  std::vector<int> time_rows_, stenosis_slots_;
  const NumericLu* lu_ = nullptr;  // lane 0's factorization: every lane's pivot order and schedule
  // Lane-interleaved values: entry i of lane l at [i·W + l].
  std::vector<double> y_, yd_, y1_, yd1_, z_, r_, corr_, c_time_, c_sol_, E_, F_, dc_dy_, dc_dydot_,
      K_, m_val_, st_C_, st_S_, work_;
  Factor cur_, prev_, new_;
  std::vector<double> V_;  // the replay's [L̂ | U | diag(U)] (scratch)
  bool swapped_ = false;  // cur_ and prev_ swapped in this step: prev_ is the step's start
  bool failed_ = false;   // the last step was handed back
  Lane lane_[W], lane_start_[W];
};

// What run_lanes asks of the runs it steps, lane l each.
class LaneClient {
 public:
  virtual ~LaneClient() = default;
  virtual double next_time(int l) = 0;                  // t_n of lane l's next step
  virtual bool alone_only(int /*l*/) { return false; }  // the next step must be taken alone
  virtual SolveStatus step_alone(int l) = 0;            // takes the next step alone
  virtual bool wants_states(int l) = 0;                 // after_step reads y and ẏ
  // After step i of lane l with status st and the state it reached (null where the client does
  // not want it, in lanes); false: the lane's run ends.
  virtual bool after_step(int l, int i, SolveStatus st, const double* y, const double* ydot) = 0;
};

struct LaneSteps {
  int in_lanes = 0;     // steps taken in lanes
  int handed_back = 0;  // lane steps handed back and taken lane by lane
};

// Steps i0 … i1 of the W runs still alive (each workspace in its run's phase), in lanes where
// they can (Lanes::load, after any step alone), else lane by lane through the client, with the
// same states either way. alive[l] becomes false where the client ends a run.
LaneSteps run_lanes(const Model& model, const IntegratorSettings& settings,
                    const double* const (&params)[Lanes::W], const EvalContext& ctx,
                    Lanes::Spaces ws, int i0, int i1, LaneClient& client, bool (&alive)[Lanes::W]);

// Receives each lane's state after each step of step_lanes; false stops that lane's run
// (SolveStatus::kStopped).
class LaneObserver {
 public:
  virtual ~LaneObserver() = default;
  virtual bool after_step(int lane, int i, const double* y, const double* ydot) = 0;
};

// Steps 1 … steps of W runs of one model from t = 0 (step i from (i − 1)·Δt), each workspace
// after begin() at its run's start, with run_lanes. status[l]: kOk, or lane l's first failure,
// after which its run takes no more steps.
LaneSteps step_lanes(const Model& model, const IntegratorSettings& settings,
                     const double* const (&params)[Lanes::W], const EvalContext& ctx,
                     Lanes::Spaces ws, int steps, SolveStatus (&status)[Lanes::W],
                     LaneObserver* observer);

}  // namespace kessel::lpn
