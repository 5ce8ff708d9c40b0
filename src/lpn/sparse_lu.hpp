#pragma once
// Sparse LU of the Newton matrix K, built for many refactorizations of one pattern.
//
// SymbolicLu (shared, read-only): KLU's fill-reducing analysis of the pattern (AMD ordering).
// NumericLu (one per thread): the first factorization is KLU's, with partial pivoting; its row
// and column permutations and the structure of L and U are then frozen into a flat elimination
// schedule, so every later refactorization replays only the multiply-adds of a left-looking
// (Gilbert–Peierls) LU on that structure, as one list of slot operations: no symbolic work,
// no allocation, no per-column loops. Where the symbolic analysis was given column levels (the
// columns where K changes ordered last), a refactorization replays only from the first column
// whose entries changed: the columns before it are the same to the bit. If a replayed pivot
// degrades (an L multiplier above 1e8, i.e. threshold partial pivoting's acceptance rule, or a
// pivot 0 or not finite), KLU pivots afresh and the schedule is rebuilt. Triangular solves are
// flat sweeps, their entries in level order (solve_order): the same result to the bit, with
// fewer consecutive entries waiting on one another. Where K changes from one factorization to
// the next only at a few given entries (a chamber's E(t), every step), the last full
// factorization is kept and updated by the Sherman–Morrison–Woodbury identity instead: one
// small dense system per solve. On systems of
// at most kMaxDenseInverse unknowns, a factorization that serves a second solve is turned into
// K⁻¹ and solves become one dense product (valve_tanh, 9 unknowns: 13 % faster per cycle).
#include <memory>
#include <vector>

#include "lpn/sparse.hpp"

namespace kessel::lpn {

class SymbolicLu {
 public:
  SymbolicLu() = default;
  // column_levels: per column, 0 where K is constant, higher where it changes more often (K
  // once per step, at every Newton iterate): CCOLAMD orders the levels one after the other, so
  // that a refactorization replays only from the first column that changed
  // (NumericLu::factor); empty: COLAMD alone.
  explicit SymbolicLu(const CscPattern& pattern, const std::vector<int>& column_levels = {});
  ~SymbolicLu();
  SymbolicLu(const SymbolicLu&) = delete;
  SymbolicLu& operator=(const SymbolicLu&) = delete;
  void* handle() const { return symbolic_; }
  bool ok() const { return symbolic_ != nullptr; }
  // Whether refactorizations replay from the first changed column (given column levels).
  bool partial_replay() const { return partial_; }

 private:
  void* symbolic_ = nullptr;
  bool partial_ = false;
};

class NumericLu {
 public:
  NumericLu() = default;
  // Factorizes K given by values on pattern; false if singular (a status, never throws).
  bool factor(const CscPattern& pattern, const SymbolicLu& symbolic, const double* values);
  // rhs <- K⁻¹·rhs with the last successful factorization.
  bool solve(double* rhs);
  // B <- K⁻¹·B for m right-hand sides, B row-major n×m (B[i·m + c]: row i, column c).
  bool solve(double* B, int m);
  bool has_factor() const { return ready_; }
  // The entries (slots of the pattern) where K may change between factorizations without a
  // new one. Once given (at most kMaxUpdateColumns, in distinct columns), factor() of a K that
  // differs from the last full factorization only there solves with that factorization and a
  // rank-k correction (K + ΔK)⁻¹ = K⁻¹ − K⁻¹U(I + VᵀK⁻¹U)⁻¹VᵀK⁻¹, ΔK = UVᵀ.
  void allow_updates(const CscPattern& pattern, const std::vector<int>& slots);
  bool last_was_update() const { return !last_full_; }
  static constexpr int kMaxUpdateColumns = 8;
  // Forgets the frozen pivot order: the next factor() pivots afresh with KLU. Called at the
  // start of every solve phase, so a result never depends on what a Workspace solved before
  // (which thread ran which particle), only on its own inputs.
  void reset() { ready_ = scheduled_ = based_ = updated_ = inverse_ready_ = valid_ = false; }
  // Systems up to this size solve with K⁻¹ once a factorization serves a second solve.
  static constexpr int kMaxDenseInverse = 16;
  // A replayed pivot smaller than 1e-8 of an entry below it in its (updated) column, i.e. an L
  // multiplier above 1e8, triggers fresh partial pivoting: threshold partial pivoting's own
  // acceptance rule (KLU's tolerance for preferring the diagonal is 1e-3, i.e. 1e3).
  static constexpr double kMaxMultiplier = 1e8;
  long pivot_rebuilds() const { return rebuilds_; }          // pivots chosen by KLU
  long schedule_builds() const { return schedule_builds_; }  // of those, schedules frozen anew

 private:
  friend class Lanes;  // replays this factorization's pivot order in lanes (lanes.hpp)
  bool pivot_with_klu(const CscPattern& pattern, const SymbolicLu& symbolic, const double* values);
  bool freeze(const CscPattern& pattern, const std::vector<int>& lp, const std::vector<int>& li,
              const std::vector<int>& up, const std::vector<int>& ui);
  bool schedule(const CscPattern& pattern, const std::vector<int>& pinv);
  void solve_order();
  int first_changed_column(const double* values) const;
  bool replay(const double* values, bool check_multipliers, int j0);
  template <int M>
  void solve_columns(double* B, int m_runtime);
  void solve_base(double* rhs);
  void make_inverse();
  void apply_inverse(double* rhs);
  bool update(const double* values);
  void make_y();
  bool factor_correction();
  void correct(double* B, int m);

  // One multiply-add of the elimination: V[t] −= V[a]·V[b]/V[d].
  struct Op {
    int t, a, b, d;
  };

  int n_ = 0, n_l_ = 0, n_u_ = 0;
  bool ready_ = false, scheduled_ = false;
  long rebuilds_ = 0, schedule_builds_ = 0;
  std::vector<int> P_, Q_;  // permuted row k is row P_[k]; permuted column k is column Q_[k]
  // The schedule below is that of P_, Q_, KLU's structure of L and U (frozen_l*_, frozen_u*_)
  // and the pattern (frozen_a*_).
  bool frozen_ = false;
  std::vector<int> frozen_lp_, frozen_li_, frozen_up_, frozen_ui_, frozen_ap_, frozen_ai_;
  // Column j (pivot order) of the factorization: input entries in_entry_[q] land in slots
  // in_slot_[q] of V_, q ∈ [in_begin_[j], in_begin_[j + 1]); its fill-in slots (no input value
  // lands there) are fill_slot_[fill_begin_[j] …]; its ops ops_[ops_begin_[j] …]; in_column_[q]
  // is j.
  std::vector<int> in_entry_, in_slot_, in_begin_, in_column_, fill_slot_, fill_begin_, ops_begin_;
  // Off-diagonal L (unit lower) and U, column by column (U rows ascending in each column);
  // *_col_ holds each entry's column.
  std::vector<int> l_ptr_, l_row_, l_col_, u_ptr_, u_row_, u_col_;
  // The sweeps' order (solve_order): entry p of the forward sweep is L's entry at l_pos_⁻¹(p),
  // w[sl_row_[p]] −= L_[p]·w[sl_col_[p]]; the backward sweep likewise with Us_ = Ũ.
  std::vector<int> l_pos_, sl_row_, sl_col_, u_pos_, su_row_, su_col_;
  std::vector<Op> ops_;
  // V_ = [L̂ | U | diag(U)] after a factorization, L_ = L = L̂·diag(U)⁻¹ and Us_ = Ũ =
  // U·diag(U)⁻¹ in the sweeps' order (L̂ is kept for a replay from a later column),
  // last_values_ the entries of K it factorized (last_values_[q]: entry in_entry_[q]), valid_
  // whether V_ holds that factorization.
  std::vector<double> V_, L_, Us_, last_values_, inv_diag_, work_, work_many_;
  bool valid_ = false;
  // The low-rank update, one allowed slot per column: the slots, their rows and columns, the
  // slots ascending, the values of the last full factorization
  // (base_), the changes δ, Y_s = K_base⁻¹·e_{r_s} (n × slots, made on the first update after a
  // full factorization) and W = Y's rows at the slots' columns, S = I + W·diag(δ) (scratch)
  // and its inverse.
  std::vector<int> upd_slot_, upd_row_, upd_col_, sorted_slot_;
  std::vector<double> base_, delta_, Y_, W_, S_, S_inv_, alpha_;
  bool based_ = false, y_ready_ = false, updated_ = false, last_full_ = true;
  // K⁻¹ (column-major, columns padded to a multiple of 4) of the last full factorization, and
  // the solves that factorization has served.
  std::vector<double> inverse_, inverse_x_, work_inverse_;
  bool inverse_ready_ = false;
  int base_solves_ = 0;
};

}  // namespace kessel::lpn
