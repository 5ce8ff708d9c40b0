#pragma once
// Compressed sparse column pattern of the LPN system (rows = equations, cols = variables),
// built once per model from every element's local structure. Value arrays of length nnz()
// (E, F, dc/dy, dc/dẏ, the Newton matrix K) all live on this one pattern.
#include <utility>
#include <vector>

namespace kessel::lpn {

class CscPattern {
 public:
  CscPattern() = default;
  // entries: (row, col) pairs, duplicates allowed; n: matrix dimension.
  CscPattern(int n, std::vector<std::pair<int, int>> entries);

  int n() const { return n_; }
  int nnz() const { return static_cast<int>(row_.size()); }
  const std::vector<int>& col_ptr() const { return col_ptr_; }
  const std::vector<int>& row_index() const { return row_; }
  // Position of (row, col) in the value arrays, -1 if structurally zero.
  int slot(int row, int col) const;
  // out += A·x for A given by values on this pattern.
  void multiply_add(const double* values, const double* x, double* out) const;

 private:
  int n_ = 0;
  std::vector<int> col_ptr_, row_;
};

}  // namespace kessel::lpn
