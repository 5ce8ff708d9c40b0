#pragma once
// Sparse LU of the Newton matrix with SuiteSparse KLU, the solver circuit simulators use:
// the symbolic analysis (ordering, block triangular form) is done once per pattern and shared
// read-only (SymbolicLu); each thread owns a NumericLu that refactorizes values in place.
#include <memory>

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
  NumericLu();
  ~NumericLu();
  NumericLu(NumericLu&& other) noexcept;
  NumericLu& operator=(NumericLu&& other) noexcept;
  NumericLu(const NumericLu&) = delete;
  NumericLu& operator=(const NumericLu&) = delete;

  // Factorizes values on pattern; false if singular or ill-conditioned (status, never throws).
  bool factor(const CscPattern& pattern, const SymbolicLu& symbolic, const double* values);
  // Solves in place: rhs <- K^{-1} rhs with the last successful factorization.
  bool solve(const SymbolicLu& symbolic, double* rhs);
  bool has_factor() const { return numeric_ != nullptr; }

 private:
  void release();
  std::unique_ptr<struct KluCommonBox> common_;
  void* numeric_ = nullptr;
  void* numeric_symbolic_ = nullptr;  // the symbolic the numeric belongs to
};

}  // namespace kessel::lpn
