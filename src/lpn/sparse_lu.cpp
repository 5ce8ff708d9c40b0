#include "lpn/sparse_lu.hpp"

#include <klu.h>

#include <cmath>

#include "lpn/check.hpp"

namespace kessel::lpn {

struct KluCommonBox {
  klu_common common;
};

namespace {
klu_symbolic* sym(void* p) { return static_cast<klu_symbolic*>(p); }
klu_numeric* num(void* p) { return static_cast<klu_numeric*>(p); }
// Reciprocal pivot growth below this after a pivot-reusing refactorization: redo the full
// factorization with fresh partial pivoting.
constexpr double kMinRcond = 1e-13;
}  // namespace

SymbolicLu::SymbolicLu(const CscPattern& pattern) {
  klu_common common;
  klu_defaults(&common);
  auto& ap = const_cast<std::vector<int>&>(pattern.col_ptr());
  auto& ai = const_cast<std::vector<int>&>(pattern.row_index());
  symbolic_ = klu_analyze(pattern.n(), ap.data(), ai.data(), &common);
}

SymbolicLu::~SymbolicLu() {
  if (symbolic_ != nullptr) {
    klu_common common;
    klu_defaults(&common);
    klu_symbolic* s = sym(symbolic_);
    klu_free_symbolic(&s, &common);
  }
}

NumericLu::NumericLu() : common_(std::make_unique<KluCommonBox>()) {
  klu_defaults(&common_->common);
  common_->common.halt_if_singular = 1;
}

NumericLu::~NumericLu() { release(); }

NumericLu::NumericLu(NumericLu&& other) noexcept
    : common_(std::move(other.common_)),
      numeric_(other.numeric_),
      numeric_symbolic_(other.numeric_symbolic_) {
  other.numeric_ = nullptr;
  other.numeric_symbolic_ = nullptr;
}

NumericLu& NumericLu::operator=(NumericLu&& other) noexcept {
  if (this != &other) {
    release();
    common_ = std::move(other.common_);
    numeric_ = other.numeric_;
    numeric_symbolic_ = other.numeric_symbolic_;
    other.numeric_ = nullptr;
    other.numeric_symbolic_ = nullptr;
  }
  return *this;
}

void NumericLu::release() {
  if (numeric_ != nullptr && common_) {
    klu_numeric* n = num(numeric_);
    klu_free_numeric(&n, &common_->common);
  }
  numeric_ = nullptr;
  numeric_symbolic_ = nullptr;
}

bool NumericLu::factor(const CscPattern& pattern, const SymbolicLu& symbolic,
                       const double* values) {
  KESSEL_CHECK(symbolic.ok());
  auto* ap = const_cast<int*>(pattern.col_ptr().data());
  auto* ai = const_cast<int*>(pattern.row_index().data());
  auto* ax = const_cast<double*>(values);
  klu_common* c = &common_->common;
  if (numeric_ != nullptr && numeric_symbolic_ == symbolic.handle()) {
    // Same pattern: reuse the pivot order, then check its stability.
    if (klu_refactor(ap, ai, ax, sym(symbolic.handle()), num(numeric_), c) == 1 &&
        klu_rgrowth(ap, ai, ax, sym(symbolic.handle()), num(numeric_), c) == 1 &&
        std::isfinite(c->rgrowth) && c->rgrowth > kMinRcond) {
      return true;
    }
  }
  release();
  klu_numeric* n = klu_factor(ap, ai, ax, sym(symbolic.handle()), c);
  if (n == nullptr) return false;
  numeric_ = n;
  numeric_symbolic_ = symbolic.handle();
  return true;
}

bool NumericLu::solve(const SymbolicLu& symbolic, double* rhs) {
  if (numeric_ == nullptr) return false;
  const int n = sym(symbolic.handle())->n;
  return klu_solve(sym(symbolic.handle()), num(numeric_), n, 1, rhs, &common_->common) == 1;
}

}  // namespace kessel::lpn
