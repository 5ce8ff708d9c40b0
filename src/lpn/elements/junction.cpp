#include "lpn/elements/junction.hpp"

namespace kessel::lpn {

std::vector<std::pair<int, int>> Junction::structure() const {
  const int n = num_equations();
  std::vector<std::pair<int, int>> out;
  for (int k = 0; k + 1 < n; ++k) {
    out.emplace_back(k, P(0));
    out.emplace_back(k, P(k + 1));
  }
  for (int node = 0; node < n; ++node) out.emplace_back(n - 1, Q(node));
  return out;
}

void Junction::stamp_matrices(const double* /*p*/, const EvalContext& /*ctx*/,
                              const Stamp& s) const {
  const int n = num_equations();
  for (int k = 0; k + 1 < n; ++k) {
    s.F(k, P(0), 1.0);
    s.F(k, P(k + 1), -1.0);
  }
  for (int node = 0; node < n; ++node) s.F(n - 1, Q(node), node < n_inlets() ? 1.0 : -1.0);
}

}  // namespace kessel::lpn
