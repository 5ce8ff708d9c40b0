#include "lpn/sparse_lu.hpp"

#include <klu.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "lpn/check.hpp"

namespace kessel::lpn {

namespace {
// A replayed pivot smaller than 1e-8 of an entry below it in its (updated) column, i.e. an L
// multiplier above 1e8, triggers fresh partial pivoting: threshold partial pivoting's own
// acceptance rule (KLU's tolerance for preferring the diagonal is 1e-3, i.e. 1e3).
constexpr double kMaxMultiplier = 1e8;
constexpr double kInf = std::numeric_limits<double>::infinity();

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

  return freeze(pattern, lp, li, up, ui);
}

// The flat schedule of the left-looking LU (Gilbert & Peierls 1988) for the pivots KLU chose:
// every multiply-add of column j, V(i,j) −= L̂(i,r)·U(r,j)/u_rr over r ∈ U(:,j) ascending and
// i ∈ L(:,r), becomes one op (t, a, b, d) on the slot array V = [L̂ | U | diag]. L̂ is L
// before its division by the pivot, so no op waits on a per-column scaling step.
bool NumericLu::freeze(const CscPattern& pattern, const std::vector<int>& lp,
                       const std::vector<int>& li, const std::vector<int>& up,
                       const std::vector<int>& ui) {
  const auto n = static_cast<std::size_t>(n_);
  std::vector<int> pinv(n), qinv(n);
  for (int k = 0; k < n_; ++k) {
    pinv[P_[k]] = k;
    qinv[Q_[k]] = k;
  }
  l_row_.clear();
  l_col_.clear();
  u_ptr_.assign(1, 0);
  u_row_.clear();
  u_col_.clear();
  std::vector<int> l_ptr(1, 0);
  for (int j = 0; j < n_; ++j) {
    for (int k = lp[j]; k < lp[j + 1]; ++k)
      if (li[k] != j) {
        l_row_.push_back(li[k]);
        l_col_.push_back(j);
      }
    l_ptr.push_back(static_cast<int>(l_row_.size()));
    std::vector<int> rows;
    for (int k = up[j]; k < up[j + 1]; ++k)
      if (ui[k] != j) rows.push_back(ui[k]);
    std::sort(rows.begin(), rows.end());
    u_row_.insert(u_row_.end(), rows.begin(), rows.end());
    u_col_.insert(u_col_.end(), rows.size(), j);
    u_ptr_.push_back(static_cast<int>(u_row_.size()));
  }
  n_l_ = static_cast<int>(l_row_.size());
  n_u_ = static_cast<int>(u_row_.size());
  const int diag = n_l_ + n_u_;
  // slot[i] while column j is built: where V(i, j) lives, −1 outside the column's pattern.
  std::vector<int> slot(n, -1);
  a_slot_.assign(static_cast<std::size_t>(pattern.nnz()), -1);
  ops_.clear();
  for (int j = 0; j < n_; ++j) {
    for (int m = l_ptr[j]; m < l_ptr[j + 1]; ++m) slot[l_row_[m]] = m;
    for (int k = u_ptr_[j]; k < u_ptr_[j + 1]; ++k) slot[u_row_[k]] = n_l_ + k;
    slot[j] = diag + j;
    const int col = Q_[j];
    for (int k = pattern.col_ptr()[col]; k < pattern.col_ptr()[col + 1]; ++k) {
      a_slot_[k] = slot[pinv[pattern.row_index()[k]]];
      if (a_slot_[k] < 0) return false;  // not in KLU's pattern: no valid schedule
    }
    for (int k = u_ptr_[j]; k < u_ptr_[j + 1]; ++k) {
      const int r = u_row_[k];
      for (int m = l_ptr[r]; m < l_ptr[r + 1]; ++m) {
        const int t = slot[l_row_[m]];
        if (t < 0) return false;
        ops_.push_back({t, m, n_l_ + k, diag + r});
      }
    }
    for (int m = l_ptr[j]; m < l_ptr[j + 1]; ++m) slot[l_row_[m]] = -1;
    for (int k = u_ptr_[j]; k < u_ptr_[j + 1]; ++k) slot[u_row_[k]] = -1;
    slot[j] = -1;
  }
  V_.assign(static_cast<std::size_t>(diag + n_), 0.0);
  std::vector<char> from_values(V_.size(), 0);
  for (int k : a_slot_) from_values[static_cast<std::size_t>(k)] = 1;
  fill_slot_.clear();
  for (std::size_t k = 0; k < V_.size(); ++k)
    if (from_values[k] == 0) fill_slot_.push_back(static_cast<int>(k));
  inv_diag_.assign(n, 0.0);
  work_.assign(n, 0.0);
  scheduled_ = true;
  return true;
}

// Flat loops only: per-column inner loops have short, varying trip counts whose mispredicted
// exits cost more than the multiply-adds. Pivots are checked once all columns are done.
bool NumericLu::replay(const double* values) {
  double* V = V_.data();
  for (int k : fill_slot_) V[k] = 0.0;  // every other slot is written from values
  const auto nnz = static_cast<int>(a_slot_.size());
  for (int k = 0; k < nnz; ++k) V[a_slot_[k]] = values[k];
  // The division depends only on finished columns: off the chain of updates through V[b].
  for (const Op& op : ops_) {
    const double l = V[op.a] / V[op.d];
    V[op.t] -= l * V[op.b];
  }
  const double* d = V + n_l_ + n_u_;
  bool ok = true;
  for (int j = 0; j < n_; ++j) {
    inv_diag_[j] = 1.0 / d[j];
    ok &= std::fabs(d[j]) < kInf && std::fabs(inv_diag_[j]) < kInf;
  }
  for (int m = 0; m < n_l_; ++m) {
    V[m] *= inv_diag_[l_col_[m]];
    ok &= std::fabs(V[m]) <= kMaxMultiplier;  // false for NaN as well
  }
  if (!ok) return false;
  double* U = V + n_l_;
  for (int k = 0; k < n_u_; ++k) U[k] *= inv_diag_[u_col_[k]];  // Ũ = U·diag(U)⁻¹, see solve
  return true;
}

// One flat loop per triangle (no per-column inner loops: their short, varying trip counts
// cost more in mispredicted branches than the multiply-adds). U is stored column-scaled,
// Ũ = U·diag(U)⁻¹, so the backward sweep defers every division to one final scaling:
// w_i −= Ũ_ij·w_j with w_j not yet divided equals w_i −= U_ij·x_j.
bool NumericLu::solve(double* rhs) {
  if (!ready_) return false;
  double* w = work_.data();
  for (int k = 0; k < n_; ++k) w[k] = rhs[P_[k]];
  const double* L = V_.data();
  const double* U = L + n_l_;
  const int* l_row = l_row_.data();
  const int* l_col = l_col_.data();
  const int* u_row = u_row_.data();
  const int* u_col = u_col_.data();
#pragma GCC unroll 4
  for (int m = 0; m < n_l_; ++m) w[l_row[m]] -= L[m] * w[l_col[m]];
#pragma GCC unroll 4
  for (int k = n_u_ - 1; k >= 0; --k) w[u_row[k]] -= U[k] * w[u_col[k]];
  for (int k = 0; k < n_; ++k) {
    rhs[Q_[k]] = w[k] * inv_diag_[k];
    w[k] = 0.0;
  }
  return true;
}

// The column count is a template parameter for the counts shooting uses (one column per RCR
// outlet), so the inner loops unroll and vectorize; M = 0 reads it from m.
template <int M>
void NumericLu::solve_columns(double* B, int m_runtime) {
  const int m = M > 0 ? M : m_runtime;
  double* W = work_many_.data();
  for (int k = 0; k < n_; ++k) {
    const double* from = B + P_[k] * m;
    for (int c = 0; c < m; ++c) W[k * m + c] = from[c];
  }
  const double* L = V_.data();
  const double* U = L + n_l_;
  for (int e = 0; e < n_l_; ++e) {
    double* to = W + l_row_[e] * m;
    const double* from = W + l_col_[e] * m;
    const double l = L[e];
    for (int c = 0; c < m; ++c) to[c] -= l * from[c];
  }
  for (int e = n_u_ - 1; e >= 0; --e) {
    double* to = W + u_row_[e] * m;
    const double* from = W + u_col_[e] * m;
    const double u = U[e];
    for (int c = 0; c < m; ++c) to[c] -= u * from[c];
  }
  for (int k = 0; k < n_; ++k) {
    double* to = B + Q_[k] * m;
    const double d = inv_diag_[k];
    for (int c = 0; c < m; ++c) to[c] = W[k * m + c] * d;
  }
}

bool NumericLu::solve(double* B, int m) {
  if (!ready_) return false;
  const auto size = static_cast<std::size_t>(n_) * static_cast<std::size_t>(m);
  if (work_many_.size() < size) work_many_.assign(size, 0.0);  // once per Workspace and m
  switch (m) {
    case 1: solve_columns<1>(B, m); break;
    case 2: solve_columns<2>(B, m); break;
    case 3: solve_columns<3>(B, m); break;
    case 4: solve_columns<4>(B, m); break;
    case 5: solve_columns<5>(B, m); break;
    case 6: solve_columns<6>(B, m); break;
    case 7: solve_columns<7>(B, m); break;
    case 8: solve_columns<8>(B, m); break;
    case 10: solve_columns<10>(B, m); break;
    default: solve_columns<0>(B, m); break;
  }
  return true;
}

}  // namespace kessel::lpn
