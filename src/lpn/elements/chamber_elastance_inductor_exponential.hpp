#pragma once
// ChamberElastanceInductorExponential: the elastance chamber of elastance_chamber.hpp with an
// exponential passive pressure-volume law (Sankaran et al. 2012, Menon et al. 2023):
//   P_in = A(t)·E_max·(V_c − V_aso) + (1 − A(t))·ψ(V_c),   ψ(V) = K_xp·(e^{K_xv·(V − V_aso)} − 1),
// i.e. E(t) = A(t)·E_max, V_rest = V_aso in the linear part, and the solution-dependent
//   c₀ = −(1 − A(t))·ψ(V_c),   ∂c₀/∂V_c = −(1 − A(t))·K_xv·(ψ(V_c) + K_xp),
// with A(t) at the time of the step.
// Parameters (svZeroDSolver keys, this order): Emax, Impedance, Kxp, Kxv, Vaso, then the
// activation function's.
#include <cmath>

#include "lpn/elements/elastance_chamber.hpp"

namespace kessel::lpn {

// The exponential passive law ψ(V) = K_xp·(e^{K_xv·(V − V_aso)} − 1) and dψ/dV (also the atria
// of ClosedLoopHeartAndPulmonary).
struct PassivePressure {
  double value, slope;
};
inline PassivePressure exponential_passive(double Kxp, double Kxv, double Vaso, double V) {
  const double e = std::exp(Kxv * (V - Vaso));
  return {Kxp * (e - 1.0), Kxp * Kxv * e};
}

class ChamberElastanceInductorExponential final : public ElastanceChamber {
 public:
  ChamberElastanceInductorExponential(Connections c, std::vector<TimeFunction> p)
      : ElastanceChamber(std::move(c), std::move(p), 5) {}
  const char* type() const override { return "ChamberElastanceInductorExponential"; }
  bool nonlinear(const double* /*p*/) const override { return true; }
  void stamp_solution(const double* p, const double* y, const double* ydot, const EvalContext& ctx,
                      const Stamp& s) const override;
  enum : int { kEmax = 0, kL = 1, kKxp = 2, kKxv = 3, kVaso = 4 };

 private:
  double inductance(const double* p) const override { return p[kL]; }
  Law law(const double* p, double A) const override { return {A * p[kEmax], p[kVaso]}; }
};

}  // namespace kessel::lpn
