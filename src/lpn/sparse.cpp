#include "lpn/sparse.hpp"

#include <algorithm>

#include "lpn/check.hpp"

namespace kessel::lpn {

CscPattern::CscPattern(int n, std::vector<std::pair<int, int>> entries) : n_(n) {
  for (auto& [r, c] : entries) {
    KESSEL_CHECK(r >= 0 && r < n && c >= 0 && c < n);
    std::swap(r, c);  // sort by column, then row
  }
  std::sort(entries.begin(), entries.end());
  entries.erase(std::unique(entries.begin(), entries.end()), entries.end());
  col_ptr_.assign(static_cast<std::size_t>(n) + 1, 0);
  row_.reserve(entries.size());
  for (const auto& [c, r] : entries) {
    ++col_ptr_[static_cast<std::size_t>(c) + 1];
    row_.push_back(r);
  }
  for (int c = 0; c < n; ++c) col_ptr_[c + 1] += col_ptr_[c];
}

int CscPattern::slot(int row, int col) const {
  const auto begin = row_.begin() + col_ptr_[col];
  const auto end = row_.begin() + col_ptr_[col + 1];
  const auto it = std::lower_bound(begin, end, row);
  return (it != end && *it == row) ? static_cast<int>(it - row_.begin()) : -1;
}

void CscPattern::multiply_add(const double* values, const double* x, double* out) const {
  for (int c = 0; c < n_; ++c) {
    const double xc = x[c];
    for (int k = col_ptr_[c]; k < col_ptr_[c + 1]; ++k) out[row_[k]] += values[k] * xc;
  }
}

}  // namespace kessel::lpn
