#pragma once
// The inverse problem of an LPN (paper eq. 10–12, appendices B.2.2 and B.3.2) as a
// kessel::optim least-squares problem: given trajectories (y, ẏ) of every node at n_obs
// instants, the residual is the model's own equations r = E·ẏ + F·y + c(y, ẏ) of every vessel
// and junction element (no boundary conditions) at every sample, stacked as rows
// o·n_eq + (element's first fitted equation) + local equation, like svZeroDSolver's calibrator.
// The unknowns are a chosen subset of the elements' parameters (the rest held at their
// values); J = ∂r/∂α comes from each element's analytic parameter_jacobian, written into a
// sparsity pattern built once (row (o, e, k) holds exactly the free parameters of e).
//
// Optional row scaling replaces equation (e, k) by r/s with s = max over samples of
// max_j |F⁰_kj · y_j| (F⁰ the element's F at zero parameters, i.e. the magnitude of the
// pressures or flows the equation balances), so pressure and flow equations weigh alike.
//
// Immutable after construction; evaluate() is const and allocates only small scratch.
#include <string>
#include <vector>

#include "lpn/model.hpp"
#include "optim/least_squares.hpp"

namespace kessel::app {

// y and ẏ at n_obs instants, each a full vector over the model's variables (sample-major:
// y[o * n_vars + var]); variables the fit does not use may hold anything finite.
struct Trajectories {
  int n_obs = 0;
  int n_vars = 0;
  std::vector<double> y, ydot;
};

// One fitted parameter: element index in the model and local parameter index.
struct FreeParameter {
  int element = 0;
  int local = 0;
};

class LpnLeastSquares final : public optim::LeastSquaresProblem {
 public:
  // elements: the element indices whose equations form the residual, in model order, each
  // able to compute parameter_jacobian; free: in increasing (element, local) order and within
  // `elements`; parameters: the full model parameter vector (values of held parameters).
  LpnLeastSquares(const lpn::Model& model, std::vector<int> elements,
                  std::vector<FreeParameter> free, std::vector<double> parameters,
                  Trajectories data, bool scale_rows, double period);

  const optim::SparsityPattern& jacobian_pattern() const override { return pattern_; }
  bool evaluate(const double* x, double* residuals, double* jacobian) const override;

  int num_fitted_equations() const { return n_eq_; }
  const std::vector<double>& row_scale() const { return row_scale_; }  // s per equation
  // The full model parameter vector with x inserted.
  std::vector<double> model_parameters(const double* x) const;
  std::vector<double> initial_x() const;

 private:
  struct ElementData {
    int index = 0;
    int first_row = 0;  // within one observation
    int n_eq = 0, n_vars = 0, n_params = 0;
    int first_free = 0, n_free = 0;  // its free parameters: x[first_free … first_free + n_free)
    std::vector<int> free_local;     // local parameter index of each
    std::vector<std::pair<int, int>> structure;
    std::vector<int> slots;  // eq * n_vars + var -> index into structure, or -1
  };
  const lpn::Model& model_;
  std::vector<ElementData> elements_;
  std::vector<FreeParameter> free_;
  std::vector<double> parameters_;
  Trajectories data_;
  double period_;
  int n_eq_ = 0;
  std::vector<double> row_scale_;
  optim::SparsityPattern pattern_;
};

}  // namespace kessel::app
