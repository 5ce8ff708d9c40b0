#include "lpn/elements/resistive_junction.hpp"

namespace kessel::lpn {

std::vector<std::pair<int, int>> ResistiveJunction::structure() const {
  const int n = n_inlets() + n_outlets();
  std::vector<std::pair<int, int>> out;
  for (int k = 0; k < n; ++k) {
    out.emplace_back(k, P(k));
    out.emplace_back(k, Q(k));
    out.emplace_back(k, internal(0));
    out.emplace_back(n, Q(k));
  }
  return out;
}

void ResistiveJunction::stamp_matrices(const double* p, const EvalContext& ctx,
                                       const Stamp& s) const {
  const int n = n_inlets() + n_outlets();
  for (int k = 0; k < n; ++k) {
    const bool inlet = k < n_inlets();
    s.F(k, P(k), inlet ? 1.0 : -1.0);
    s.F(k, Q(k), -param(k, p, ctx));
    s.F(k, internal(0), inlet ? -1.0 : 1.0);
    s.F(n, Q(k), inlet ? 1.0 : -1.0);
  }
}

}  // namespace kessel::lpn
