#include "lpn/sparse_lu.hpp"

#include <klu.h>

#include <algorithm>
#include <cmath>

#include "lpn/check.hpp"

namespace kessel::lpn {

namespace {
// A replayed pivot smaller than this fraction of its column's largest entry triggers fresh
// partial pivoting (KLU's own tolerance for preferring the diagonal is 1e-3).
constexpr double kPivotTolerance = 1e-8;

klu_common defaults() {
  klu_common c;
  klu_defaults(&c);
  c.btf = 0;       // one block: the frozen schedule below covers the whole matrix
  c.ordering = 1;  // COLAMD: on LPN matrices it fills 2-4x less than AMD on A+Aᵀ (measured)
  c.halt_if_singular = 1;
  return c;
}
}  // namespace

SymbolicLu::SymbolicLu(const CscPattern& pattern) {
  klu_common common = defaults();
  auto* ap = const_cast<int*>(pattern.col_ptr().data());
  auto* ai = const_cast<int*>(pattern.row_index().data());
  symbolic_ = klu_analyze(pattern.n(), ap, ai, &common);
}

SymbolicLu::~SymbolicLu() {
  if (symbolic_ == nullptr) return;
  klu_common common = defaults();
  auto* s = static_cast<klu_symbolic*>(symbolic_);
  klu_free_symbolic(&s, &common);
}

bool NumericLu::factor(const CscPattern& pattern, const SymbolicLu& symbolic,
                       const double* values) {
  ready_ = scheduled_ && replay(values);
  if (!ready_) ready_ = pivot_with_klu(pattern, symbolic, values) && replay(values);
  return ready_;
}

// Factorizes once with KLU to choose pivots, then freezes permutations and L/U structure.
bool NumericLu::pivot_with_klu(const CscPattern& pattern, const SymbolicLu& symbolic,
                               const double* values) {
  KESSEL_CHECK(symbolic.ok());
  ++rebuilds_;
  scheduled_ = false;
  klu_common common = defaults();
  auto* sym = static_cast<klu_symbolic*>(symbolic.handle());
  auto* ap = const_cast<int*>(pattern.col_ptr().data());
  auto* ai = const_cast<int*>(pattern.row_index().data());
  klu_numeric* num = klu_factor(ap, ai, const_cast<double*>(values), sym, &common);
  if (num == nullptr) return false;
  n_ = pattern.n();
  const auto n = static_cast<std::size_t>(n_);
  std::vector<int> lp(n + 1), li(static_cast<std::size_t>(num->lnz)), up(n + 1),
      ui(static_cast<std::size_t>(num->unz)), rb(n + 1);
  std::vector<double> lx(li.size()), ux(ui.size()), rs(n);
  P_.resize(n);
  Q_.resize(n);
  const bool ok = klu_extract(num, sym, lp.data(), li.data(), lx.data(), up.data(), ui.data(),
                              ux.data(), nullptr, nullptr, nullptr, P_.data(), Q_.data(),
                              rs.data(), rb.data(), &common) == 1;
  klu_free_numeric(&num, &common);
  if (!ok) return false;

  std::vector<int> pinv(n);
  for (int k = 0; k < n_; ++k) pinv[P_[k]] = k;
  a_ptr_.assign(1, 0);
  a_src_.clear();
  a_row_.clear();
  l_ptr_.assign(1, 0);
  l_row_.clear();
  u_ptr_.assign(1, 0);
  u_row_.clear();
  for (int j = 0; j < n_; ++j) {
    const int col = Q_[j];
    for (int k = pattern.col_ptr()[col]; k < pattern.col_ptr()[col + 1]; ++k) {
      a_src_.push_back(k);
      a_row_.push_back(pinv[pattern.row_index()[k]]);
    }
    a_ptr_.push_back(static_cast<int>(a_src_.size()));
    for (int k = lp[j]; k < lp[j + 1]; ++k)
      if (li[k] != j) l_row_.push_back(li[k]);
    l_ptr_.push_back(static_cast<int>(l_row_.size()));
    std::vector<int> rows;
    for (int k = up[j]; k < up[j + 1]; ++k)
      if (ui[k] != j) rows.push_back(ui[k]);
    std::sort(rows.begin(), rows.end());
    u_row_.insert(u_row_.end(), rows.begin(), rows.end());
    u_ptr_.push_back(static_cast<int>(u_row_.size()));
  }
  l_val_.assign(l_row_.size(), 0.0);
  u_val_.assign(u_row_.size(), 0.0);
  u_diag_.assign(n, 0.0);
  work_.assign(n, 0.0);
  scheduled_ = true;
  return true;
}

// Left-looking LU of A(P, Q) on the frozen structure (Gilbert & Peierls 1988).
bool NumericLu::replay(const double* values) {
  double* x = work_.data();
  for (int j = 0; j < n_; ++j) {
    double column_max = 0.0;
    for (int k = a_ptr_[j]; k < a_ptr_[j + 1]; ++k) {
      x[a_row_[k]] = values[a_src_[k]];
      column_max = std::max(column_max, std::fabs(values[a_src_[k]]));
    }
    for (int k = u_ptr_[j]; k < u_ptr_[j + 1]; ++k) {
      const int r = u_row_[k];
      const double u = x[r];
      u_val_[k] = u;
      x[r] = 0.0;
      for (int m = l_ptr_[r]; m < l_ptr_[r + 1]; ++m) x[l_row_[m]] -= l_val_[m] * u;
    }
    const double pivot = x[j];
    x[j] = 0.0;
    if (!std::isfinite(pivot) || !(std::fabs(pivot) > kPivotTolerance * column_max)) {
      for (int m = l_ptr_[j]; m < l_ptr_[j + 1]; ++m) x[l_row_[m]] = 0.0;
      std::fill(work_.begin(), work_.end(), 0.0);
      return false;
    }
    u_diag_[j] = pivot;
    for (int m = l_ptr_[j]; m < l_ptr_[j + 1]; ++m) {
      l_val_[m] = x[l_row_[m]] / pivot;
      x[l_row_[m]] = 0.0;
    }
  }
  return true;
}

bool NumericLu::solve(double* rhs) {
  if (!ready_) return false;
  double* w = work_.data();
  for (int k = 0; k < n_; ++k) w[k] = rhs[P_[k]];
  for (int j = 0; j < n_; ++j) {
    const double wj = w[j];
    for (int m = l_ptr_[j]; m < l_ptr_[j + 1]; ++m) w[l_row_[m]] -= l_val_[m] * wj;
  }
  for (int j = n_ - 1; j >= 0; --j) {
    const double wj = w[j] / u_diag_[j];
    w[j] = wj;
    for (int m = u_ptr_[j]; m < u_ptr_[j + 1]; ++m) w[u_row_[m]] -= u_val_[m] * wj;
  }
  for (int k = 0; k < n_; ++k) {
    rhs[Q_[k]] = w[k];
    w[k] = 0.0;
  }
  return true;
}

}  // namespace kessel::lpn
