#include "lpn/element.hpp"

#include "lpn/check.hpp"

namespace kessel::lpn {

Element::Element(Connections connections, std::vector<TimeFunction> parameters)
    : name_(std::move(connections.name)),
      inlet_nodes_(std::move(connections.inlet_nodes)),
      outlet_nodes_(std::move(connections.outlet_nodes)),
      parameters_(std::move(parameters)) {
  parameter_means_.reserve(parameters_.size());
  for (const auto& f : parameters_) parameter_means_.push_back(f.mean());
}

void Element::bind(int first_equation, std::vector<int> internal_variables, int first_parameter) {
  first_eq_ = first_equation;
  first_param_ = first_parameter;
  KESSEL_CHECK(variables_.size() == 2 * (inlet_nodes_.size() + outlet_nodes_.size()));
  variables_.insert(variables_.end(), internal_variables.begin(), internal_variables.end());
}

void Element::bind_coupling(const std::vector<int>& variables, const std::vector<int>& parameters) {
  variables_.insert(variables_.end(), variables.begin(), variables.end());
  coupled_offsets_.clear();
  for (const int k : parameters) coupled_offsets_.push_back(k - first_param_);
}

void Element::set_node_variables(const std::vector<std::pair<int, int>>& node_pq) {
  variables_.clear();
  for (int node : inlet_nodes_) {
    variables_.push_back(node_pq[node].first);
    variables_.push_back(node_pq[node].second);
  }
  for (int node : outlet_nodes_) {
    variables_.push_back(node_pq[node].first);
    variables_.push_back(node_pq[node].second);
  }
}

std::vector<int> Element::time_parameters() const {
  std::vector<int> all(parameters_.size());
  for (std::size_t k = 0; k < all.size(); ++k) all[k] = static_cast<int>(k);
  return all;
}

bool has_parameter_jacobian(const Element& e) {
  std::vector<double> p(static_cast<std::size_t>(e.num_parameters()) + 1), y(e.variables().size() + 1),
      J(static_cast<std::size_t>(e.num_equations()) * static_cast<std::size_t>(e.num_parameters()) + 1);
  return e.parameter_jacobian(p.data(), y.data(), y.data(), ParameterJacobian{J.data(), e.num_parameters()});
}

double Element::param(int k, const double* p, const EvalContext& ctx) const {
  const TimeFunction& f = parameters_[k];
  if (f.is_constant()) return p[k];
  return ctx.steady ? parameter_means_[k] : f(ctx.t);
}

}  // namespace kessel::lpn
