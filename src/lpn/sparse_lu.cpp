#include "lpn/sparse_lu.hpp"

#include <ccolamd.h>
#include <klu.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "lpn/check.hpp"

namespace kessel::lpn {

namespace {
constexpr double kMaxMultiplier = NumericLu::kMaxMultiplier;
constexpr double kInf = std::numeric_limits<double>::infinity();

double inf_norm(const double* A, int k) {  // row-major k×k
  double norm = 0.0;
  for (int i = 0; i < k; ++i) {
    double row = 0.0;
    for (int j = 0; j < k; ++j) row += std::fabs(A[i * k + j]);
    norm = std::max(norm, row);
  }
  return norm;
}

klu_common defaults() {
  klu_common c;
  klu_defaults(&c);
  c.btf = 0;       // one block: the frozen schedule below covers the whole matrix
  c.ordering = 1;  // COLAMD: on LPN matrices it fills 2-4x less than AMD on A+Aᵀ (measured)
  c.halt_if_singular = 1;
  return c;
}
}  // namespace

namespace {
// KLU's user ordering: CCOLAMD with the constraint sets in common->user_data (KLU then takes
// P = Q). Returns 0 on failure, else KLU's "unknown" for its estimate of nnz(L).
int constrained_order(int n, int* Ap, int* Ai, int* perm, klu_common* common) {
  auto* cmember = static_cast<int*>(common->user_data);
  const int nnz = Ap[n];
  const auto alen = static_cast<std::size_t>(ccolamd_recommended(nnz, n, n));
  if (alen == 0) return 0;
  std::vector<int> A(alen), p(Ap, Ap + n + 1);
  std::copy(Ai, Ai + nnz, A.begin());
  int stats[CCOLAMD_STATS];
  if (ccolamd(n, n, static_cast<int>(alen), A.data(), p.data(), nullptr, stats, cmember) == 0)
    return 0;
  std::copy(p.begin(), p.begin() + n, perm);
  return -1;  // success, no estimate of nnz(L): KLU sizes L and U itself
}
}  // namespace

SymbolicLu::SymbolicLu(const CscPattern& pattern, const std::vector<int>& column_levels) {
  klu_common common = defaults();
  auto* ap = const_cast<int*>(pattern.col_ptr().data());
  auto* ai = const_cast<int*>(pattern.row_index().data());
  std::vector<int> cmember = column_levels;
  KESSEL_CHECK(cmember.empty() || static_cast<int>(cmember.size()) == pattern.n());
  if (!cmember.empty()) {
    common.ordering = 3;
    common.user_order = constrained_order;
    common.user_data = cmember.data();
    partial_ = true;
  }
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
  last_full_ = !(ready_ && based_ && update(values));
  if (!last_full_) return true;
  updated_ = false;
  const bool partial = symbolic.partial_replay();
  const int j0 = valid_ && partial ? first_changed_column(values) : 0;
  if (j0 < n_) {  // j0 == n: the same K, the same K⁻¹
    inverse_ready_ = false;
    base_solves_ = 0;
  }
  int from = j0;  // the first column factorized anew
  ready_ = scheduled_ && (j0 == n_ || replay(values, true, j0));
  if (!ready_) {
    ready_ = pivot_with_klu(pattern, symbolic, values) && replay(values, false, 0);
    from = 0;
  }
  valid_ = ready_ && partial;
  if (valid_)  // the entries of the columns factorized anew, in pivot order
    for (int q = in_begin_[from]; q < in_begin_[n_]; ++q) last_values_[q] = values[in_entry_[q]];
  based_ = ready_ && !upd_slot_.empty();
  y_ready_ = false;
  if (based_) std::copy(values, values + base_.size(), base_.begin());
  return ready_;
}

void NumericLu::allow_updates(const CscPattern& pattern, const std::vector<int>& slots) {
  std::vector<int> col_of(static_cast<std::size_t>(pattern.nnz()));
  for (int c = 0; c < pattern.n(); ++c)
    for (int k = pattern.col_ptr()[c]; k < pattern.col_ptr()[c + 1]; ++k)
      col_of[static_cast<std::size_t>(k)] = c;
  based_ = y_ready_ = updated_ = false;  // any base was made for the previous slots
  last_full_ = true;
  upd_slot_.clear();
  upd_row_.clear();
  upd_col_.clear();
  sorted_slot_.clear();
  for (int k : slots) {
    KESSEL_CHECK(k >= 0 && k < pattern.nnz());
    upd_row_.push_back(pattern.row_index()[k]);
    upd_col_.push_back(col_of[static_cast<std::size_t>(k)]);
  }
  std::vector<int> cols = upd_col_;
  std::sort(cols.begin(), cols.end());
  const bool one_per_column = std::adjacent_find(cols.begin(), cols.end()) == cols.end();
  if (slots.empty() || slots.size() > static_cast<std::size_t>(kMaxUpdateColumns) ||
      !one_per_column)
    return;
  upd_slot_ = slots;
  sorted_slot_ = slots;
  std::sort(sorted_slot_.begin(), sorted_slot_.end());
  const std::size_t k = slots.size();
  base_.assign(col_of.size(), 0.0);
  delta_.assign(k, 0.0);
  Y_.assign(static_cast<std::size_t>(pattern.n()) * k, 0.0);
  W_.assign(k * k, 0.0);
  S_.assign(k * k, 0.0);
  S_inv_.assign(k * k, 0.0);
  alpha_.assign(k * static_cast<std::size_t>(kMaxUpdateColumns), 0.0);
}

// K = K_base + Σ_s δ_s·e_{r_s}e_{c_s}ᵀ, one slot s per column c_s: U = [δ_s·e_{r_s}], V =
// [e_{c_s}], K_base⁻¹U = Y·diag(δ) with Y_s = K_base⁻¹e_{r_s} (made once per base), and S = I +
// W·diag(δ) with W(i, s) = Y_s[c_i]. False where K differs elsewhere or S is nearly singular: the
// caller factorizes K afresh, which becomes the new base.
bool NumericLu::update(const double* values) {
  std::size_t from = 0;  // the runs between the allowed slots (ascending), compared whole
  for (const int slot : sorted_slot_) {
    const auto to = static_cast<std::size_t>(slot);
    if (!std::equal(values + from, values + to, base_.data() + from)) return false;
    from = to + 1;
  }
  if (!std::equal(values + from, values + base_.size(), base_.data() + from)) return false;
  const std::size_t k = upd_slot_.size();
  bool any = false;
  for (std::size_t s = 0; s < k; ++s) {
    const auto slot = static_cast<std::size_t>(upd_slot_[s]);
    delta_[s] = values[slot] - base_[slot];
    if (!std::isfinite(delta_[s])) return false;
    any |= delta_[s] != 0.0;
  }
  updated_ = false;
  if (!any) return true;
  if (!y_ready_) make_y();
  updated_ = factor_correction();
  return updated_;
}

void NumericLu::make_y() {
  const auto n = static_cast<std::size_t>(n_);
  const std::size_t k = upd_slot_.size();
  std::fill(Y_.begin(), Y_.end(), 0.0);
  for (std::size_t s = 0; s < k; ++s) {
    Y_[s * n + static_cast<std::size_t>(upd_row_[s])] = 1.0;
    solve_base(Y_.data() + s * n);
  }
  for (std::size_t i = 0; i < k; ++i)
    for (std::size_t s = 0; s < k; ++s)
      W_[i * k + s] = Y_[s * n + static_cast<std::size_t>(upd_col_[i])];
  y_ready_ = true;
}

// X = S⁻¹ for S = I + W·diag(δ), k×k row-major, by Gauss–Jordan elimination with partial
// pivoting (k a template parameter: the loops unroll); false if S is singular or far from the
// identity (max(‖S‖∞, 1)·max(‖S⁻¹‖∞, 1) above 1e8: K is then far from its base; against 1, not
// ‖S‖·‖S⁻¹‖ alone, which is 1 for every 1×1 S, one chamber's).
template <int k>
bool invert_correction(const double* W, const double* delta, double* S, double* X) {
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < k; ++j) {
      S[i * k + j] = (i == j ? 1.0 : 0.0) + W[i * k + j] * delta[j];
      X[i * k + j] = i == j ? 1.0 : 0.0;
    }
  const double norm = inf_norm(S, k);
  for (int j = 0; j < k; ++j) {
    int p = j;
    for (int i = j + 1; i < k; ++i)
      if (std::fabs(S[i * k + j]) > std::fabs(S[p * k + j])) p = i;
    if (!(std::fabs(S[p * k + j]) > 0.0)) return false;  // also false for NaN
    if (p != j)
      for (int c = 0; c < k; ++c) {
        std::swap(S[j * k + c], S[p * k + c]);
        std::swap(X[j * k + c], X[p * k + c]);
      }
    const double inv = 1.0 / S[j * k + j];
    for (int c = 0; c < k; ++c) {
      S[j * k + c] *= inv;
      X[j * k + c] *= inv;
    }
    for (int i = 0; i < k; ++i) {
      if (i == j) continue;
      const double l = S[i * k + j];
      for (int c = 0; c < k; ++c) {
        S[i * k + c] -= l * S[j * k + c];
        X[i * k + c] -= l * X[j * k + c];
      }
    }
  }
  return std::max(norm, 1.0) * std::max(inf_norm(X, k), 1.0) <
         1e8;  // false for NaN and infinity as well
}

// x (already K_base⁻¹·b) −= Y·diag(δ)·S⁻¹·x[c]: one right-hand side, k unrolled.
template <int k>
void correct_one(int n, const int* col, const double* X, const double* delta, const double* Y,
                 double* x) {
  double a[k];
  for (int i = 0; i < k; ++i) {
    double v = 0.0;
    for (int j = 0; j < k; ++j) v += X[i * k + j] * x[col[j]];
    a[i] = delta[i] * v;
  }
  for (int i = 0; i < n; ++i) {
    double v = x[i];
    for (int j = 0; j < k; ++j) v -= Y[j * n + i] * a[j];
    x[i] = v;
  }
}

bool NumericLu::factor_correction() {
  const double* W = W_.data();
  const double* d = delta_.data();
  double* S = S_.data();
  double* X = S_inv_.data();
  switch (upd_slot_.size()) {
    case 1:
      return invert_correction<1>(W, d, S, X);
    case 2:
      return invert_correction<2>(W, d, S, X);
    case 3:
      return invert_correction<3>(W, d, S, X);
    case 4:
      return invert_correction<4>(W, d, S, X);
    case 5:
      return invert_correction<5>(W, d, S, X);
    case 6:
      return invert_correction<6>(W, d, S, X);
    case 7:
      return invert_correction<7>(W, d, S, X);
    case 8:
      return invert_correction<8>(W, d, S, X);
    default:
      return false;
  }
}

// B (row-major n×m, already K_base⁻¹·B) −= Y·diag(δ)·S⁻¹·B[c, :], kMaxUpdateColumns columns
// of B at a time (alpha_ holds that many).
void NumericLu::correct(double* B, int m) {
  const int k = static_cast<int>(upd_slot_.size());
  const auto n = static_cast<std::size_t>(n_);
  const auto um = static_cast<std::size_t>(m);
  const double* X = S_inv_.data();
  for (int c0 = 0; c0 < m; c0 += kMaxUpdateColumns) {
    const int w = std::min(kMaxUpdateColumns, m - c0);
    double* a = alpha_.data();  // a[i·w + c] = δ_i·(S⁻¹·B[cols, :])(i, c)
    for (int i = 0; i < k; ++i)
      for (int c = 0; c < w; ++c) {
        double v = 0.0;
        for (int j = 0; j < k; ++j)
          v += X[i * k + j] *
               B[static_cast<std::size_t>(upd_col_[static_cast<std::size_t>(j)]) * um +
                 static_cast<std::size_t>(c0 + c)];
        a[i * w + c] = delta_[static_cast<std::size_t>(i)] * v;
      }
    for (int j = 0; j < k; ++j) {
      const double* y = Y_.data() + static_cast<std::size_t>(j) * n;
      for (std::size_t i = 0; i < n; ++i)
        for (int c = 0; c < w; ++c)
          B[i * um + static_cast<std::size_t>(c0 + c)] -= y[i] * a[j * w + c];
    }
  }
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
  std::vector<int> p(n), q(n);
  const bool ok = klu_extract(num, sym, lp.data(), li.data(), lx.data(), up.data(), ui.data(),
                              ux.data(), nullptr, nullptr, nullptr, p.data(), q.data(), rs.data(),
                              rb.data(), &common) == 1;
  klu_free_numeric(&num, &common);
  if (!ok) return false;
  // The pivots of the schedule already frozen (a new solve phase of the same model, pivoted
  // afresh after reset()): the same schedule.
  if (frozen_ && p == P_ && q == Q_ && lp == frozen_lp_ && li == frozen_li_ && up == frozen_up_ &&
      ui == frozen_ui_ && pattern.col_ptr() == frozen_ap_ && pattern.row_index() == frozen_ai_)
    return scheduled_ = true;
  P_ = std::move(p);
  Q_ = std::move(q);
  ++schedule_builds_;
  frozen_ = freeze(pattern, lp, li, up, ui);
  if (frozen_) {
    frozen_lp_ = std::move(lp);
    frozen_li_ = std::move(li);
    frozen_up_ = std::move(up);
    frozen_ui_ = std::move(ui);
    frozen_ap_ = pattern.col_ptr();
    frozen_ai_ = pattern.row_index();
  }
  return frozen_;
}

// The flat schedule of the left-looking LU (Gilbert & Peierls 1988) for the pivots KLU chose:
// every multiply-add of column j, V(i,j) −= L̂(i,r)·U(r,j)/u_rr over r ∈ U(:,j) ascending and
// i ∈ L(:,r), becomes one op (t, a, b, d) on the slot array V = [L̂ | U | diag]. L̂ is L
// before its division by the pivot, so no op waits on a per-column scaling step. Everything a
// replay touches is ordered by column, with each column's start, so a replay can begin at any
// column: a column's L and U depend only on its own entries of K and on the columns before it.
bool NumericLu::freeze(const CscPattern& pattern, const std::vector<int>& lp,
                       const std::vector<int>& li, const std::vector<int>& up,
                       const std::vector<int>& ui) {
  const auto n = static_cast<std::size_t>(n_);
  std::vector<int> pinv(n);
  for (int k = 0; k < n_; ++k) pinv[P_[k]] = k;
  l_ptr_.assign(1, 0);
  l_row_.clear();
  l_col_.clear();
  u_ptr_.assign(1, 0);
  u_row_.clear();
  u_col_.clear();
  for (int j = 0; j < n_; ++j) {
    for (int k = lp[j]; k < lp[j + 1]; ++k)
      if (li[k] != j) {
        l_row_.push_back(li[k]);
        l_col_.push_back(j);
      }
    l_ptr_.push_back(static_cast<int>(l_row_.size()));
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
  solve_order();
  return schedule(pattern, pinv);
}

namespace {
// A triangular sweep's entries w[row[e]] −= v_e·w[col[e]] (e in sweep order; each w[col] read
// only after all its updates, as in a column-order sweep, so no entry writes a value an earlier
// one has still to read) sorted stably by level: an entry's level is one more than those of the
// entries that wrote w[col] and of the last one that wrote w[row] before it, so entries that
// follow one another in the new order seldom depend on one another (the out-of-order core
// overlaps them), and every w[row] still takes its updates in the same order: the same result
// to the bit. Returns each entry's position.
std::vector<int> level_order(const std::vector<int>& row, const std::vector<int>& col, int n) {
  const std::size_t count = row.size();
  std::vector<int> written(static_cast<std::size_t>(n), 0), level(count);
  for (std::size_t e = 0; e < count; ++e) {
    const auto r = static_cast<std::size_t>(row[e]), c = static_cast<std::size_t>(col[e]);
    level[e] = std::max(written[c], written[r]) + 1;
    written[r] = level[e];
  }
  std::vector<int> order(count), pos(count);
  for (std::size_t e = 0; e < count; ++e) order[e] = static_cast<int>(e);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return level[a] < level[b]; });
  for (std::size_t p = 0; p < count; ++p)
    pos[static_cast<std::size_t>(order[p])] = static_cast<int>(p);
  return pos;
}
}  // namespace

// The forward sweep's order over L (columns ascending) and the backward one's over U (columns
// descending, rows descending in each), each by level (level_order).
void NumericLu::solve_order() {
  l_pos_ = level_order(l_row_, l_col_, n_);
  sl_row_.assign(l_row_.size(), 0);
  sl_col_.assign(l_col_.size(), 0);
  for (int m = 0; m < n_l_; ++m) {
    sl_row_[l_pos_[m]] = l_row_[m];
    sl_col_[l_pos_[m]] = l_col_[m];
  }
  const std::vector<int> back_row(u_row_.rbegin(), u_row_.rend()),
      back_col(u_col_.rbegin(), u_col_.rend());
  const std::vector<int> back_pos = level_order(back_row, back_col, n_);
  u_pos_.assign(u_row_.size(), 0);
  su_row_.assign(u_row_.size(), 0);
  su_col_.assign(u_col_.size(), 0);
  for (int k = 0; k < n_u_; ++k) {
    const int p = back_pos[static_cast<std::size_t>(n_u_ - 1 - k)];
    u_pos_[k] = p;
    su_row_[p] = u_row_[k];
    su_col_[p] = u_col_[k];
  }
}

// The ops, the input entries and the fill-in slots of each column (see freeze).
bool NumericLu::schedule(const CscPattern& pattern, const std::vector<int>& pinv) {
  const auto n = static_cast<std::size_t>(n_);
  const int diag = n_l_ + n_u_;
  // slot[i] while column j is built: where V(i, j) lives, −1 outside the column's pattern.
  std::vector<int> slot(n, -1);
  std::vector<char> from_values(static_cast<std::size_t>(diag + n_), 0);
  const auto nnz = static_cast<std::size_t>(pattern.nnz());
  in_column_.clear();
  for (auto* v : {&ops_begin_, &in_begin_, &fill_begin_}) v->assign(1, 0);
  ops_.clear();
  in_entry_.clear();
  in_slot_.clear();
  fill_slot_.clear();
  for (int j = 0; j < n_; ++j) {
    for (int m = l_ptr_[j]; m < l_ptr_[j + 1]; ++m) slot[l_row_[m]] = m;
    for (int k = u_ptr_[j]; k < u_ptr_[j + 1]; ++k) slot[u_row_[k]] = n_l_ + k;
    slot[j] = diag + j;
    const int col = Q_[j];
    for (int k = pattern.col_ptr()[col]; k < pattern.col_ptr()[col + 1]; ++k) {
      const int s = slot[pinv[pattern.row_index()[k]]];
      if (s < 0) return false;  // not in KLU's pattern: no valid schedule
      in_entry_.push_back(k);
      in_slot_.push_back(s);
      from_values[static_cast<std::size_t>(s)] = 1;
      in_column_.push_back(j);
    }
    for (int k = u_ptr_[j]; k < u_ptr_[j + 1]; ++k) {
      const int r = u_row_[k];
      for (int m = l_ptr_[r]; m < l_ptr_[r + 1]; ++m) {
        const int t = slot[l_row_[m]];
        if (t < 0) return false;
        ops_.push_back({t, m, n_l_ + k, diag + r});
      }
    }
    for (int m = l_ptr_[j]; m < l_ptr_[j + 1]; ++m)
      if (from_values[static_cast<std::size_t>(m)] == 0) fill_slot_.push_back(m);
    for (int k = u_ptr_[j]; k < u_ptr_[j + 1]; ++k)
      if (from_values[static_cast<std::size_t>(n_l_ + k)] == 0) fill_slot_.push_back(n_l_ + k);
    if (from_values[static_cast<std::size_t>(diag + j)] == 0) fill_slot_.push_back(diag + j);
    for (int m = l_ptr_[j]; m < l_ptr_[j + 1]; ++m) slot[l_row_[m]] = -1;
    for (int k = u_ptr_[j]; k < u_ptr_[j + 1]; ++k) slot[u_row_[k]] = -1;
    slot[j] = -1;
    ops_begin_.push_back(static_cast<int>(ops_.size()));
    in_begin_.push_back(static_cast<int>(in_entry_.size()));
    fill_begin_.push_back(static_cast<int>(fill_slot_.size()));
  }
  V_.assign(static_cast<std::size_t>(diag + n_), 0.0);
  L_.assign(static_cast<std::size_t>(n_l_), 0.0);
  Us_.assign(static_cast<std::size_t>(n_u_), 0.0);
  last_values_.assign(nnz, 0.0);
  inv_diag_.assign(n, 0.0);
  work_.assign(n, 0.0);
  scheduled_ = true;
  return true;
}

// The first column (in pivot order) whose entries of K differ from the last factorization's;
// n if none does.
int NumericLu::first_changed_column(const double* values) const {
  const int n_in = in_begin_[n_];
  for (int q = 0; q < n_in; ++q)
    if (values[in_entry_[q]] != last_values_[q]) return in_column_[q];
  return n_;
}

// Flat loops only: per-column inner loops have short, varying trip counts whose mispredicted
// exits cost more than the multiply-adds. Columns before j0 are kept from the last
// factorization (their entries of K are unchanged, so they are the same to the bit). Pivots
// are checked once all columns are done: finite always, and the multipliers
// (check_multipliers) on a replay of an earlier matrix's pivots. KLU's own choice is not
// checked: it pivots on the row-scaled matrix, whose unscaled multipliers can exceed the bound
// where rows differ by many orders of magnitude (a ChamberSphere beside valves of R_max 1e9:
// 3e9).
bool NumericLu::replay(const double* values, bool check_multipliers, int j0) {
  double* V = V_.data();
  for (int q = fill_begin_[j0]; q < fill_begin_[n_]; ++q) V[fill_slot_[q]] = 0.0;
  for (int q = in_begin_[j0]; q < in_begin_[n_]; ++q) V[in_slot_[q]] = values[in_entry_[q]];
  // The division depends only on finished columns: off the chain of updates through V[b].
  for (int q = ops_begin_[j0]; q < ops_begin_[n_]; ++q) {
    const Op& op = ops_[q];
    const double l = V[op.a] / V[op.d];
    V[op.t] -= l * V[op.b];
  }
  const double* d = V + n_l_ + n_u_;
  bool ok = true;
  for (int j = j0; j < n_; ++j) {
    inv_diag_[j] = 1.0 / d[j];
    ok &= std::fabs(d[j]) < kInf && std::fabs(inv_diag_[j]) < kInf;
  }
  const double bound = check_multipliers ? kMaxMultiplier : kInf;
  for (int m = l_ptr_[j0]; m < n_l_; ++m) {
    const double l = V[m] * inv_diag_[l_col_[m]];
    L_[l_pos_[m]] = l;
    ok &= std::fabs(l) < bound || std::fabs(l) <= kMaxMultiplier;  // false for NaN too
  }
  if (!ok) return false;
  const double* U = V + n_l_;
  for (int k = u_ptr_[j0]; k < n_u_; ++k)
    Us_[u_pos_[k]] = U[k] * inv_diag_[u_col_[k]];  // Ũ = U·diag(U)⁻¹
  return true;
}

// One flat loop per triangle (no per-column inner loops: their short, varying trip counts
// cost more in mispredicted branches than the multiply-adds). U is stored column-scaled,
// Ũ = U·diag(U)⁻¹, so the backward sweep defers every division to one final scaling:
// w_i −= Ũ_ij·w_j with w_j not yet divided equals w_i −= U_ij·x_j.
bool NumericLu::solve(double* rhs) {
  if (!ready_) return false;
  if (n_ <= kMaxDenseInverse && !inverse_ready_ && ++base_solves_ == 2) make_inverse();
  if (inverse_ready_)
    apply_inverse(rhs);
  else
    solve_base(rhs);
  if (!updated_) return true;
  const int* c = upd_col_.data();
  const double *X = S_inv_.data(), *d = delta_.data(), *Y = Y_.data();
  switch (upd_slot_.size()) {
    case 1:
      correct_one<1>(n_, c, X, d, Y, rhs);
      break;
    case 2:
      correct_one<2>(n_, c, X, d, Y, rhs);
      break;
    case 3:
      correct_one<3>(n_, c, X, d, Y, rhs);
      break;
    case 4:
      correct_one<4>(n_, c, X, d, Y, rhs);
      break;
    default:
      correct(rhs, 1);
      break;
  }
  return true;
}

// K⁻¹ from the factors, column-major, for a factorization that serves a second solve: on the
// smallest systems the triangular sweeps are a chain of dependent loads and stores (each entry
// of w waits for the one before), where K⁻¹·b is n independent axpys.
void NumericLu::make_inverse() {
  const auto n = static_cast<std::size_t>(n_);
  const std::size_t stride = (n + 3) / 4 * 4;  // columns padded with zeros to whole blocks of 4
  std::vector<double>& B = work_inverse_;
  B.assign(n * n, 0.0);
  for (std::size_t i = 0; i < n; ++i) B[i * n + i] = 1.0;
  if (work_many_.size() < n * n) work_many_.assign(n * n, 0.0);
  solve_columns<0>(B.data(), n_);  // B = K⁻¹, row-major
  inverse_.assign(n * stride, 0.0);
  inverse_x_.assign(stride, 0.0);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t c = 0; c < n; ++c) inverse_[c * stride + i] = B[i * n + c];
  inverse_ready_ = true;
}

namespace {
// Rows [i0, i0 + B) of x = A·b, A column-major with `stride` rows, the B sums in registers.
template <int B>
void multiply_rows(int n, int stride, int i0, const double* A, const double* b, double* x) {
  double acc[B] = {};
  for (int c = 0; c < n; ++c) {
    const double v = b[c];
    const double* col = A + c * stride + i0;
    for (int k = 0; k < B; ++k) acc[k] += col[k] * v;
  }
  for (int k = 0; k < B; ++k) x[i0 + k] = acc[k];
}

// x = A·b, all rows at once up to 12 (12 sums still fit the registers), else 8 at a time:
// independent multiply-add chains instead of the triangular sweeps' one chain through memory.
void multiply_inverse(int n, int stride, const double* A, const double* b, double* x) {
  if (stride == 12) return multiply_rows<12>(n, stride, 0, A, b, x);
  int i0 = 0;
  for (; i0 + 8 <= stride; i0 += 8) multiply_rows<8>(n, stride, i0, A, b, x);
  if (i0 < stride) multiply_rows<4>(n, stride, i0, A, b, x);
}
}  // namespace

void NumericLu::apply_inverse(double* rhs) {
  const int stride = (n_ + 3) / 4 * 4;
  double* x = inverse_x_.data();
  multiply_inverse(n_, stride, inverse_.data(), rhs, x);
  std::copy(x, x + n_, rhs);
}

void NumericLu::solve_base(double* rhs) {
  double* w = work_.data();
  for (int k = 0; k < n_; ++k) w[k] = rhs[P_[k]];
  const double* L = L_.data();
  const double* U = Us_.data();
  const int* l_row = sl_row_.data();
  const int* l_col = sl_col_.data();
  const int* u_row = su_row_.data();
  const int* u_col = su_col_.data();
#pragma GCC unroll 4
  for (int m = 0; m < n_l_; ++m) w[l_row[m]] -= L[m] * w[l_col[m]];
#pragma GCC unroll 4
  for (int k = 0; k < n_u_; ++k) w[u_row[k]] -= U[k] * w[u_col[k]];
  for (int k = 0; k < n_; ++k) rhs[Q_[k]] = w[k] * inv_diag_[k];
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
  const double* L = L_.data();
  const double* U = Us_.data();
  for (int e = 0; e < n_l_; ++e) {
    double* to = W + sl_row_[e] * m;
    const double* from = W + sl_col_[e] * m;
    const double l = L[e];
    for (int c = 0; c < m; ++c) to[c] -= l * from[c];
  }
  for (int e = 0; e < n_u_; ++e) {
    double* to = W + su_row_[e] * m;
    const double* from = W + su_col_[e] * m;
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
  if (updated_) correct(B, m);
  return true;
}

}  // namespace kessel::lpn
