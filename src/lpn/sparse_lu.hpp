#pragma once
// Sparse LU of the Newton matrix K, built for many refactorizations of one pattern.
//
// SymbolicLu (shared, read-only): KLU's fill-reducing analysis of the pattern (AMD ordering).
// NumericLu (one per thread): the first factorization is KLU's, with partial pivoting; its row
// and column permutations and the structure of L and U are then frozen into a flat elimination
// schedule, so every later refactorization replays only the multiply-adds of a left-looking
// (Gilbert–Peierls) LU on that structure: no symbolic work, no allocation. If a replayed pivot
// degrades (|u_jj| small relative to its column, or not finite), KLU pivots afresh and the
// schedule is rebuilt. Triangular solves use the same flat arrays.
#include <memory>
#include <vector>

#include "lpn/sparse.hpp"

namespace kessel::lpn {

class SymbolicLu {
 public:
  SymbolicLu() = default;
  explicit SymbolicLu(const CscPattern& pattern);
  ~SymbolicLu();
  SymbolicLu(const SymbolicLu&) = delete;
  SymbolicLu& operator=(const SymbolicLu&) = delete;
  void* handle() const { return symbolic_; }
  bool ok() const { return symbolic_ != nullptr; }

 private:
  void* symbolic_ = nullptr;
};

class NumericLu {
 public:
  NumericLu() = default;
  // Factorizes K given by values on pattern; false if singular (a status, never throws).
  bool factor(const CscPattern& pattern, const SymbolicLu& symbolic, const double* values);
  // rhs <- K⁻¹·rhs with the last successful factorization.
  bool solve(double* rhs);
  bool has_factor() const { return ready_; }
  // Forgets the frozen pivot order: the next factor() pivots afresh with KLU. Called at the
  // start of every solve phase, so a result never depends on what a Workspace solved before
  // (which thread ran which particle), only on its own inputs.
  void reset() { ready_ = scheduled_ = false; }
  long pivot_rebuilds() const { return rebuilds_; }

 private:
  bool pivot_with_klu(const CscPattern& pattern, const SymbolicLu& symbolic, const double* values);
  bool replay(const double* values);

  int n_ = 0;
  bool ready_ = false, scheduled_ = false;
  long rebuilds_ = 0;
  std::vector<int> P_, Q_;  // permuted row k is row P_[k]; permuted column k is column Q_[k]
  // Column j of A(P, Q): entries A.values[a_src] land in permuted row a_row.
  std::vector<int> a_ptr_, a_src_, a_row_;
  // L (unit lower, diagonal not stored) and U (upper, diagonal apart), column-wise; U rows
  // of each column in increasing order (the left-looking update order).
  std::vector<int> l_ptr_, l_row_, u_ptr_, u_row_;
  std::vector<double> l_val_, u_val_, u_diag_, work_;
};

}  // namespace kessel::lpn
