#pragma once
// Base class of every LPN element (paper eq. 6): an element owns a contiguous block of global
// equations and contributes  E·ẏ + F·y + c(t, y, ẏ)  to them. Contributions are kept apart by
// what they depend on, so that each is assembled only as often as it changes:
//   stamp_matrices : E and F entries from the parameters (once per solve),
//   stamp_time     : time-dependent c entries, and matrix entries if time_varying_matrix(),
//   stamp_solution : solution-dependent c with dc/dy and dc/dẏ (every Newton iteration, at
//                    the time of the step).
// The inverse problem (paper eq. 10) uses parameter_jacobian: dr/dα at a given (y, ẏ).
//
// Local numbering: variables are the element's nodes (P then Q of each, inlets first, then
// outlets) followed by its internal variables; equations are numbered from 0. Elements are
// immutable once the Model is built and are used from many threads through const&.
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "lpn/check.hpp"
#include "lpn/time_function.hpp"

namespace kessel::lpn {

// What a stamp writes into: one element's view of the global value arrays.
class Stamp {
 public:
  Stamp(const int* slots, int n_vars, int first_eq, double* E, double* F, double* dc_dy,
        double* dc_dydot, double* c)
      : slots_(slots), n_vars_(n_vars), first_eq_(first_eq), E_(E), F_(F), dc_dy_(dc_dy),
        dc_dydot_(dc_dydot), c_(c) {}
  void E(int eq, int var, double v) const { E_[slot(eq, var)] = v; }
  void F(int eq, int var, double v) const { F_[slot(eq, var)] = v; }
  void dc_dy(int eq, int var, double v) const { dc_dy_[slot(eq, var)] = v; }
  void dc_dydot(int eq, int var, double v) const { dc_dydot_[slot(eq, var)] = v; }
  void c(int eq, double v) const { c_[first_eq_ + eq] = v; }

 private:
  int slot(int eq, int var) const {
    const int k = slots_[eq * n_vars_ + var];
    KESSEL_CHECK(k >= 0);  // the element wrote outside the structure() it declared
    return k;
  }
  const int* slots_;
  int n_vars_, first_eq_;
  double *E_, *F_, *dc_dy_, *dc_dydot_, *c_;
};

// Where, when and in which mode an element is evaluated.
struct EvalContext {
  double t = 0.0;
  bool steady = false;   // steady_initial pre-run: time functions at their mean, see elements
  double period = 1.0;   // the model's cardiac period T
  const double* state_constants = nullptr;  // this element's initial-state constants, if any
  // This element's time values (Element::num_time_values) in the workspace: written by
  // stamp_time, read by stamp_solution at the same t; nullptr outside a workspace's assembly.
  double* time_values = nullptr;
};

// Row-major dense dr/dα of one element: rows = its equations, cols = its parameters.
struct ParameterJacobian {
  double* values;
  int n_params;
  double& operator()(int eq, int param) const { return values[eq * n_params + param]; }
};

class Element {
 public:
  struct Connections {
    std::string name;
    std::vector<int> inlet_nodes, outlet_nodes;  // node ids, each node = (P, Q) variables
    std::string activation = {};  // a chamber's activation function type (lpn/activation.hpp)
  };
  Element(Connections connections, std::vector<TimeFunction> parameters);
  virtual ~Element() = default;
  Element(const Element&) = delete;
  Element& operator=(const Element&) = delete;

  const std::string& name() const { return name_; }
  virtual const char* type() const = 0;
  virtual int num_equations() const = 0;
  virtual std::vector<std::string> internal_variable_names() const { return {}; }
  // Local (eq, var) pairs that E, F, dc/dy or dc/dẏ may touch (the element's pattern).
  virtual std::vector<std::pair<int, int>> structure() const = 0;

  virtual void stamp_matrices(const double* p, const EvalContext& ctx, const Stamp& s) const = 0;
  virtual void stamp_time(const double* /*p*/, const EvalContext& /*ctx*/,
                          const Stamp& /*s*/) const {}
  virtual void stamp_solution(const double* /*p*/, const double* /*y*/, const double* /*ydot*/,
                              const EvalContext& /*ctx*/, const Stamp& /*s*/) const {}
  virtual bool time_dependent() const { return false; }
  // The local parameters stamp_time reads (all unless an element says less): with t and the
  // state constants, all that its c(t) depends on (a stamp_time that read a coupled parameter
  // would have to be listed here too; none does).
  virtual std::vector<int> time_parameters() const;
  virtual bool time_varying_matrix() const { return false; }
  // The local (eq, var) pairs whose E or F stamp_time changes (time_varying_matrix elements).
  virtual std::vector<std::pair<int, int>> time_structure() const { return structure(); }
  // The local (eq, var) pairs whose dc/dy or dc/dẏ may change from one Newton iterate to the
  // next (all of structure() unless an element says less): the columns of K ordered last on a
  // hard-valve model (Model::column_levels).
  virtual std::vector<std::pair<int, int>> solution_structure() const { return structure(); }
  // Whether stamp_solution contributes for these parameter values (e.g. stenosis S != 0).
  virtual bool nonlinear(const double* /*p*/) const { return false; }
  // Constants an element fixes once per solve, in ctx.state_constants: from the parameters
  // when the matrices are assembled (compute_parameter_constants: a two-hill activation's
  // normalization), or from the initial state of the unsteady run, after the steady pre-run
  // (compute_state_constants, ctx.t = 0: the coronary BCs' P_im,0 and P_cim,0).
  virtual int num_state_constants() const { return 0; }
  // Values of t alone that stamp_solution needs at every Newton iterate (an activation A(t)):
  // stamp_time computes them once per step into ctx.time_values, stamp_solution reads them
  // there (and computes them itself where ctx.time_values is nullptr). Only for
  // time_dependent() elements.
  virtual int num_time_values() const { return 0; }
  virtual void compute_parameter_constants(const double* /*p*/, const EvalContext& /*ctx*/,
                                           double* /*out*/) const {}
  virtual void compute_state_constants(const double* /*p*/, const double* /*y*/,
                                       const double* /*ydot*/, const EvalContext& /*ctx*/,
                                       double* /*out*/) const {}
  // Local ids of the element's blood volumes (a chamber's V_c): a closed loop's slow states.
  virtual std::vector<int> volume_variables() const { return {}; }
  // Hard valves (ClosedLoopHeartAndPulmonary): after each Newton solve the integrator sets the
  // flows through the valves closed at the iterate y (local numbering) to zero before adding
  // the correction. closed_flows writes their local ids to out (at most 8) and returns how many.
  virtual bool has_hard_valves() const { return false; }
  // Whether a model with this element must follow svZeroDSolver's Newton path (its predictor, a
  // fresh Jacobian at every iterate) to reproduce its results: where the converged step depends
  // on the path (hard valves) or the peer's tolerance does not determine it (ChamberSphere).
  virtual bool peer_newton_path() const { return has_hard_valves(); }
  virtual int closed_flows(const double* /*y*/, int* /*out*/) const { return 0; }
  // dr/dα at local (y, ẏ) (local numbering); false if the element cannot be optimized.
  virtual bool parameter_jacobian(const double* /*p*/, const double* /*y*/,
                                  const double* /*ydot*/, const ParameterJacobian& /*J*/) const {
    return false;
  }

  // Variables and parameters of other elements this one reads, by name (a closed-loop coronary:
  // its ventricle's pressure "P_LV:CLH" and scaling "CLH.iml"). The model appends the variables
  // to the local ones, after the internal variables; the parameters are read by coupled_param.
  virtual std::vector<std::string> coupled_variable_names() const { return {}; }
  virtual std::vector<std::string> coupled_parameter_names() const { return {}; }

  // Set by the model builder.
  void bind(int first_equation, std::vector<int> internal_variables, int first_parameter);
  // The coupled variables' global ids and the coupled parameters' global indices.
  void bind_coupling(const std::vector<int>& variables, const std::vector<int>& parameters);
  int first_equation() const { return first_eq_; }
  int first_parameter() const { return first_param_; }
  int num_parameters() const { return static_cast<int>(parameters_.size()); }
  const std::vector<int>& inlet_nodes() const { return inlet_nodes_; }
  const std::vector<int>& outlet_nodes() const { return outlet_nodes_; }
  // Global variable id of each local variable.
  const std::vector<int>& variables() const { return variables_; }
  void set_node_variables(const std::vector<std::pair<int, int>>& node_pq);
  const TimeFunction& parameter_function(int k) const { return parameters_[k]; }

 protected:
  // Parameter k: the solve's scalar p[k] unless the file gave it as a function of time.
  double param(int k, const double* p, const EvalContext& ctx) const;
  int n_inlets() const { return static_cast<int>(inlet_nodes_.size()); }
  int n_outlets() const { return static_cast<int>(outlet_nodes_.size()); }
  // Local variable ids of node j (inlets first, then outlets).
  static int P(int node) { return 2 * node; }
  static int Q(int node) { return 2 * node + 1; }
  int internal(int k) const { return 2 * (n_inlets() + n_outlets()) + k; }
  // Coupled parameter k of the solve's parameters, p being this element's (p[0] its first) in the
  // model's whole parameter vector, as every stamp but the optimizer's row scaling (which stamps
  // alone, and fits only elements with a parameter Jacobian: never a coupled one) receives it.
  double coupled_param(const double* p, int k) const {
    return p[coupled_offsets_[static_cast<std::size_t>(k)]];
  }

 private:
  std::string name_;
  std::vector<int> inlet_nodes_, outlet_nodes_;
  std::vector<TimeFunction> parameters_;
  std::vector<double> parameter_means_;
  std::vector<int> variables_;
  std::vector<int> coupled_offsets_;  // coupled parameters' indices relative to first_param_
  int first_eq_ = -1, first_param_ = -1;
};

// Whether e implements parameter_jacobian (the optimizer can fit it).
bool has_parameter_jacobian(const Element& e);

}  // namespace kessel::lpn
