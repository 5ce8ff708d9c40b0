#pragma once
// The common part of the time-varying elastance chambers (ChamberElastanceInductor, its
// exponential variant, LinearElastanceChamber): a capacitor of elastance E(t) and rest volume
// V_rest(t) at the inlet, an inductor L to the outlet (Kerckhoffs et al. 2007, eqs. 1 and 2):
//
//   P_in ──┬──L── P_out        Q_in →            → Q_out
//          E(t)
//          ⏚
//   0: P_in − E(t)·(V_c − V_rest(t)) = 0
//   1: P_in − P_out − L·Q̇_out = 0
//   2: Q_in − Q_out − V̇_c = 0
// Local variables: 0 P_in, 1 Q_in, 2 P_out, 3 Q_out, 4 V_c ("Vc:<name>", the chamber volume).
//   E = [0 0 0 0 0; 0 0 0 −L 0; 0 0 0 0 −1],  F = [1 0 0 0 −E(t); 1 0 −1 0 0; 0 1 0 −1 0],
//   c = [E(t)·V_rest(t); 0; 0]
// E(t) and V_rest(t) follow from the type's law and the activation A(t) (lpn/activation.hpp),
// whose parameters follow the type's own; F changes with time. The steady pre-run keeps
// E(t) at its time (svZeroDSolver has no steady form of a chamber).
// two_hill's normalization is computed once per solve from the parameters (state constant 0).
#include "lpn/activation.hpp"
#include "lpn/element.hpp"

namespace kessel::lpn {

class ElastanceChamber : public Element {
 public:
  // n_law: the number of the type's own parameters (the activation's follow them).
  ElastanceChamber(Connections connections, std::vector<TimeFunction> parameters, int n_law);
  int num_equations() const override { return 3; }
  std::vector<std::string> internal_variable_names() const override { return {"Vc:" + name()}; }
  std::vector<int> volume_variables() const override { return {kVolume}; }
  std::vector<std::pair<int, int>> structure() const override;
  std::vector<std::pair<int, int>> time_structure() const override { return {{0, kVolume}}; }
  void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const override;
  void stamp_time(const double* p, const EvalContext& ctx, const Stamp& s) const override;
  bool time_dependent() const override { return true; }
  bool time_varying_matrix() const override { return true; }
  int num_state_constants() const override {
    return kind_ == ActivationKind::kTwoHill ? kTwoHillConstants : 0;
  }
  int num_time_values() const override { return 1; }  // A(t)
  void compute_parameter_constants(const double* p, const EvalContext& ctx,
                                   double* out) const override;
  ActivationKind activation_kind() const { return kind_; }

  struct Law {
    double E, V_rest;
  };
  static constexpr int kVolume = 4;  // local index of V_c

 protected:
  // A(t) at ctx.t for these parameters: stamp_time's (ctx.time_values) where there is one.
  double activation_at(const double* p, const EvalContext& ctx) const;
  virtual double inductance(const double* p) const = 0;
  // E(t) and V_rest(t) at activation A.
  virtual Law law(const double* p, double A) const = 0;

 private:
  double activation_now(const double* p, const EvalContext& ctx) const;  // computed
  ActivationKind kind_;
  int n_law_;
};

}  // namespace kessel::lpn
