#include "optim/normal_equations.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "optim/check.hpp"

namespace kessel::optim {

namespace {

int find_root(std::vector<int>& parent, int i) {
  while (parent[i] != i) i = parent[i] = parent[parent[i]];
  return i;
}

}  // namespace

NormalEquations::NormalEquations(const SparsityPattern& pattern)
    : n_(pattern.cols), row_start_(pattern.row_start), col_(pattern.col) {
  std::string why;
  KESSEL_OPTIM_CHECK(pattern.validate(&why), why.c_str());
  // Union-find over columns that share a row.
  std::vector<int> parent(static_cast<std::size_t>(n_));
  std::iota(parent.begin(), parent.end(), 0);
  for (int i = 0; i < pattern.rows; ++i)
    for (int k = row_start_[i] + 1; k < row_start_[i + 1]; ++k)
      parent[find_root(parent, col_[k])] = find_root(parent, col_[row_start_[i]]);
  // Groups numbered by their smallest column, columns within a group increasing.
  group_of_.assign(n_, -1);
  local_of_.assign(n_, -1);
  std::vector<int> group_of_root(n_, -1);
  for (int j = 0; j < n_; ++j) {
    const int root = find_root(parent, j);
    if (group_of_root[root] < 0) {
      group_of_root[root] = static_cast<int>(group_size_.size());
      group_size_.push_back(0);
    }
    const int g = group_of_root[root];
    group_of_[j] = g;
    local_of_[j] = group_size_[g]++;
  }
  const int n_groups = static_cast<int>(group_size_.size());
  group_offset_.assign(n_groups + 1, 0);
  group_first_col_.assign(n_groups + 1, 0);
  for (int g = 0; g < n_groups; ++g) {
    group_offset_[g + 1] = group_offset_[g] + group_size_[g] * group_size_[g];
    group_first_col_[g + 1] = group_first_col_[g] + group_size_[g];
  }
  cols_by_group_.assign(n_, -1);
  for (int j = 0; j < n_; ++j) cols_by_group_[group_first_col_[group_of_[j]] + local_of_[j]] = j;
  diag_slot_.resize(n_);
  for (int j = 0; j < n_; ++j) {
    const int m = group_size_[group_of_[j]], a = local_of_[j];
    diag_slot_[j] = group_offset_[group_of_[j]] + a * m + a;
  }
  jtj_.assign(group_offset_[n_groups], 0.0);
  factor_.assign(jtj_.size(), 0.0);
  gradient_.assign(n_, 0.0);
  work_.assign(n_, 0.0);
}

int NormalEquations::largest_group() const {
  return group_size_.empty() ? 0 : *std::max_element(group_size_.begin(), group_size_.end());
}

void NormalEquations::accumulate(const double* jacobian, const double* residuals) {
  std::fill(jtj_.begin(), jtj_.end(), 0.0);
  std::fill(gradient_.begin(), gradient_.end(), 0.0);
  const int rows = static_cast<int>(row_start_.size()) - 1;
  for (int i = 0; i < rows; ++i) {
    const int begin = row_start_[i], end = row_start_[i + 1];
    if (begin == end) continue;
    const int g = group_of_[col_[begin]];
    const int m = group_size_[g];
    double* block = jtj_.data() + group_offset_[g];
    const double r = residuals[i];
    // Columns of a row are increasing, and so are their local indices (same group).
    // Exact zeros (entries of the pattern that vanish here, e.g. another outlet's parameters
    // in a junction row) contribute nothing; skipping them changes no bit of the sums.
    for (int ka = begin; ka < end; ++ka) {
      const double va = jacobian[ka];
      if (va == 0.0) continue;
      gradient_[col_[ka]] += va * r;
      double* column = block + local_of_[col_[ka]] * m;  // column a, rows ≥ a (lower part)
      for (int kb = ka; kb < end; ++kb) column[local_of_[col_[kb]]] += va * jacobian[kb];
    }
  }
}

void NormalEquations::multiply(const double* v, double* out) const {
  for (int g = 0; g < num_groups(); ++g) {
    const int m = group_size_[g];
    const double* block = jtj_.data() + group_offset_[g];
    const int* cols = cols_by_group_.data() + group_first_col_[g];
    for (int a = 0; a < m; ++a) {
      double s = 0.0;
      for (int b = 0; b < m; ++b) s += (a >= b ? block[b * m + a] : block[a * m + b]) * v[cols[b]];
      out[cols[a]] = s;
    }
  }
}

SolveStatus NormalEquations::solve(double lambda, const double* damping_diagonal, const char* fixed,
                                   CholeskyMode mode, const double* rhs, double* delta) {
  // Damped lower triangles, with fixed (and, in kFixZeroColumns, empty) columns replaced by
  // identity rows/columns and a zero right-hand side.
  for (int g = 0; g < num_groups(); ++g) {
    const int m = group_size_[g];
    const double* a = jtj_.data() + group_offset_[g];
    double* f = factor_.data() + group_offset_[g];
    const int* cols = cols_by_group_.data() + group_first_col_[g];
    for (int c = 0; c < m; ++c)
      for (int r = c; r < m; ++r) f[c * m + r] = a[c * m + r];
    for (int c = 0; c < m; ++c) {
      const int j = cols[c];
      const double d = a[c * m + c];
      f[c * m + c] = d + lambda * (damping_diagonal ? damping_diagonal[j] : d);
      work_[j] = rhs[j];
      const bool hold =
          (fixed && fixed[j]) || (mode == CholeskyMode::kFixZeroColumns && f[c * m + c] == 0.0);
      if (!hold) continue;
      for (int r = c; r < m; ++r) f[c * m + r] = 0.0;
      for (int k = 0; k < c; ++k) f[k * m + c] = 0.0;
      f[c * m + c] = 1.0;
      work_[j] = 0.0;
    }
  }
  // Left-looking Cholesky in global column order (Eigen's unblocked llt_inplace): column a of
  // a group uses only that group's earlier columns, which earlier global columns are.
  SolveStatus status = SolveStatus::kOk;
  for (int j = 0; j < n_ && status == SolveStatus::kOk; ++j) {
    const int g = group_of_[j], m = group_size_[g], a = local_of_[j];
    double* f = factor_.data() + group_offset_[g];
    double x = f[a * m + a];
    for (int b = 0; b < a; ++b) x -= f[b * m + a] * f[b * m + a];
    if (x <= 0.0) {
      status = mode == CholeskyMode::kEigenLlt ? SolveStatus::kEigenLltPivotFailure
                                               : SolveStatus::kNotPositiveDefinite;
      break;
    }
    x = std::sqrt(x);
    f[a * m + a] = x;
    for (int r = a + 1; r < m; ++r) {
      double s = f[a * m + r];
      for (int b = 0; b < a; ++b) s -= f[b * m + r] * f[b * m + a];
      f[a * m + r] = s / x;
    }
  }
  if (status == SolveStatus::kNotPositiveDefinite) return status;
  // L z = rhs, then Lᵀ δ = z, skipping rows whose running right-hand side is exactly 0.
  for (int g = 0; g < num_groups(); ++g) {
    const int m = group_size_[g];
    const double* f = factor_.data() + group_offset_[g];
    const int* cols = cols_by_group_.data() + group_first_col_[g];
    for (int a = 0; a < m; ++a) {
      double& z = work_[cols[a]];
      if (z == 0.0) continue;
      z /= f[a * m + a];
      for (int r = a + 1; r < m; ++r) work_[cols[r]] -= z * f[a * m + r];
    }
    for (int a = m - 1; a >= 0; --a) {
      double z = work_[cols[a]];
      for (int r = a + 1; r < m; ++r) z -= f[a * m + r] * work_[cols[r]];
      if (z != 0.0) z /= f[a * m + a];
      work_[cols[a]] = z;
    }
  }
  std::copy(work_.begin(), work_.end(), delta);
  return status;
}

}  // namespace kessel::optim
