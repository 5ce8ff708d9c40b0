#include "optim/least_squares.hpp"

namespace kessel::optim {

bool SparsityPattern::validate(std::string* why) const {
  auto fail = [why](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (rows < 0 || cols < 0) return fail("rows and cols must be >= 0");
  if (static_cast<int>(row_start.size()) != rows + 1 || row_start.front() != 0 ||
      row_start.back() != nnz())
    return fail("row_start must have rows + 1 entries from 0 to nnz");
  for (int i = 0; i < rows; ++i) {
    if (row_start[i + 1] < row_start[i]) return fail("row_start must be non-decreasing");
    for (int k = row_start[i]; k < row_start[i + 1]; ++k) {
      if (col[k] < 0 || col[k] >= cols) return fail("column index out of range");
      if (k > row_start[i] && col[k] <= col[k - 1])
        return fail("columns of a row must be strictly increasing");
    }
  }
  return true;
}

}  // namespace kessel::optim
