#pragma once
// LinearElastanceChamber: the elastance chamber of elastance_chamber.hpp without inductance
// (P_out = P_in), with  E(t) = E_pass + E_max·A(t)  and a constant rest volume V_rest
// (Regazzoni et al. 2022).
// Parameters (svZeroDSolver keys, this order): Emax, Epass, Vrest, then the activation
// function's.
#include "lpn/elements/elastance_chamber.hpp"

namespace kessel::lpn {

class LinearElastanceChamber final : public ElastanceChamber {
 public:
  LinearElastanceChamber(Connections c, std::vector<TimeFunction> p)
      : ElastanceChamber(std::move(c), std::move(p), 3) {}
  const char* type() const override { return "LinearElastanceChamber"; }
  enum : int { kEmax = 0, kEpass = 1, kVrest = 2 };

 private:
  double inductance(const double* /*p*/) const override { return 0.0; }
  Law law(const double* p, double A) const override {
    return {p[kEpass] + p[kEmax] * A, p[kVrest]};
  }
};

}  // namespace kessel::lpn
