#pragma once
// ChamberElastanceInductor: the elastance chamber of elastance_chamber.hpp with
//   E(t) = E_min + (E_max − E_min)·A(t),   V_rest(t) = V_rs + (1 − A(t))·(V_rd − V_rs)
// (the rest volume moves from diastolic V_rd to systolic V_rs as the chamber contracts) and an
// outflow inductance L ("Impedance").
// Parameters (svZeroDSolver keys, this order): Emax, Emin, Vrd, Vrs, Impedance, then the
// activation function's.
#include "lpn/elements/elastance_chamber.hpp"

namespace kessel::lpn {

class ChamberElastanceInductor final : public ElastanceChamber {
 public:
  ChamberElastanceInductor(Connections c, std::vector<TimeFunction> p)
      : ElastanceChamber(std::move(c), std::move(p), 5) {}
  const char* type() const override { return "ChamberElastanceInductor"; }
  enum : int { kEmax = 0, kEmin = 1, kVrd = 2, kVrs = 3, kL = 4 };

 private:
  double inductance(const double* p) const override { return p[kL]; }
  Law law(const double* p, double A) const override {
    return {p[kEmin] + (p[kEmax] - p[kEmin]) * A, p[kVrs] + (1.0 - A) * (p[kVrd] - p[kVrs])};
  }
};

}  // namespace kessel::lpn
