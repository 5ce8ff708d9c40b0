#pragma once
// BloodVessel (paper appendix B.2, Fig. B.1):
//
//   P_in ──R──S(|Q_in|)──┬──L── P_out        Q_in →            → Q_out
//                        C
//                        ⏚
// Equations (S the stenosis coefficient; the capacitor sits between the resistive part and L):
//   0: P_in − P_out − (R + S|Q_in|)·Q_in − L·Q̇_out = 0
//   1: Q_in − Q_out − C·Ṗ_in + C·(R + 2S|Q_in|)·Q̇_in = 0     (= Q_in − Q_out − C·dP_c/dt)
// Local variables: 0 P_in, 1 Q_in, 2 P_out, 3 Q_out.
//   E = [0 0 0 −L; −C CR 0 0],  F = [1 −R −1 0; 0 1 0 −1],  c = S|Q_in|·[−Q_in; 2C·Q̇_in]
// Parameters (svZeroDSolver keys, this order): R_poiseuille, C, L, stenosis_coefficient.
// Parameter Jacobian (appendix B.2.2) in that order:
//   row 0: [−Q_in, 0, −Q̇_out, −|Q_in|Q_in]
//   row 1: [C·Q̇_in, −Ṗ_in + (R + 2S|Q_in|)·Q̇_in, 0, 2C|Q_in|Q̇_in]
#include <cmath>

#include "lpn/element.hpp"

namespace kessel::lpn {

// The stenosis part of one vessel, c = S|Q_in|·[−Q_in; 2C·Q̇_in] with ∂c/∂Q_in and ∂c₁/∂Q̇_in,
// on global indices: assembly loops over the stenotic vessels with no virtual call and no
// local copy of (y, ẏ). BloodVessel::stamp_solution evaluates the same terms().
struct StenosisTerm {
  int q_in;                  // global variable Q_in
  int row0;                  // global equation 0 (equation 1 is row0 + 1)
  int dy0, dy1, dydot1;      // slots of (0, Q_in), (1, Q_in) and, in dc/dẏ, (1, Q_in)
  double C, S;

  struct Values {
    double c0, c1, dc0_dQ, dc1_dQ, dc1_ddQ;
  };
  static Values terms(double C, double S, double Q, double dQ) {
    const double absQ = std::fabs(Q), sgnQ = static_cast<double>((Q > 0.0) - (Q < 0.0));
    return {-S * absQ * Q, 2.0 * C * S * absQ * dQ, -2.0 * S * absQ, 2.0 * C * S * sgnQ * dQ,
            2.0 * C * S * absQ};
  }
  // The terms at (y, ẏ) of the global system.
  Values at(const double* y, const double* ydot) const { return terms(C, S, y[q_in], ydot[q_in]); }
  // Writes v into the global c, dc/dy, dc/dẏ.
  void store(const Values& v, double* c, double* dc_dy, double* dc_dydot) const {
    c[row0] = v.c0;
    c[row0 + 1] = v.c1;
    dc_dy[dy0] = v.dc0_dQ;
    dc_dy[dy1] = v.dc1_dQ;
    dc_dydot[dydot1] = v.dc1_ddQ;
  }
  void stamp(const double* y, const double* ydot, double* c, double* dc_dy,
             double* dc_dydot) const {
    store(at(y, ydot), c, dc_dy, dc_dydot);
  }
};

class BloodVessel final : public Element {
 public:
  using Element::Element;
  const char* type() const override { return "BloodVessel"; }
  int num_equations() const override { return 2; }
  std::vector<std::pair<int, int>> structure() const override;
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override;
  void stamp_solution(const double* p, const double* y, const double* ydot,
                      const EvalContext& /*ctx*/, const Stamp& s) const override;
  bool nonlinear(const double* p) const override { return p[kS] != 0.0; }
  // This vessel's stenosis part on global indices (slots: Model::element_slots).
  StenosisTerm stenosis_term(const double* p, const int* slots) const;
  bool parameter_jacobian(const double* p, const double* y, const double* ydot,
                          const ParameterJacobian& J) const override;

  enum : int { kR = 0, kC = 1, kL = 2, kS = 3 };
};

}  // namespace kessel::lpn
