#include "lpn/model.hpp"

#include <algorithm>

#include "lpn/check.hpp"
#include "lpn/registry.hpp"

namespace kessel::lpn {

std::vector<std::string> flattened_parameter_names(const ElementSpec& spec,
                                                   const BlockDescription& block) {
  std::vector<std::string> names;
  const std::size_t n_ports = block.inlet_nodes.size() + block.outlet_nodes.size();
  for (const auto& p : block_parameter_specs(spec, block.activation)) {
    const std::size_t n = p.multiplicity == Multiplicity::kPerOutlet ? block.outlet_nodes.size()
                          : p.multiplicity == Multiplicity::kPerPort ? n_ports
                                                                     : 1;
    if (p.multiplicity == Multiplicity::kScalar) {
      names.push_back(p.name);
    } else {
      for (std::size_t k = 0; k < n; ++k) names.push_back(p.name + "[" + std::to_string(k) + "]");
    }
  }
  return names;
}

Model::Model(const NetworkDescription& network) : node_names_(network.node_names) {
  // Node variables first (pressure, flow per node), then each element's internal variables.
  for (const auto& node : node_names_) {
    node_pq_.emplace_back(num_variables() + 1, num_variables());  // (P, Q): flow first
    variable_names_.push_back("flow:" + node);
    variable_names_.push_back("pressure:" + node);
  }
  int next_eq = 0;
  node_up_.assign(node_names_.size(), -1);
  node_down_.assign(node_names_.size(), -1);
  for (const auto& block : network.blocks) {
    const ElementSpec* spec = find_element_spec(block.type);
    KESSEL_CHECK(spec != nullptr);
    const int index = num_elements();
    for (int node : block.inlet_nodes) node_down_[node] = index;
    for (int node : block.outlet_nodes) node_up_[node] = index;
    categories_.push_back(spec->category);
    auto element = spec->make({block.name, block.inlet_nodes, block.outlet_nodes, block.activation},
                              block.parameters);
    element->set_node_variables(node_pq_);
    std::vector<int> internals;
    for (const auto& var : element->internal_variable_names()) {
      internals.push_back(num_variables());
      variable_names_.push_back(var);
    }
    element->bind(next_eq, std::move(internals), static_cast<int>(parameters_.size()));
    next_eq += element->num_equations();
    const auto names = flattened_parameter_names(*spec, block);
    KESSEL_CHECK(static_cast<int>(names.size()) == element->num_parameters());
    for (int k = 0; k < element->num_parameters(); ++k) {
      const TimeFunction& f = element->parameter_function(k);
      parameters_.push_back(f.is_constant() ? f.constant_value() : f.mean());
      parameter_names_.push_back(block.name + "." + names[k]);
    }
    elements_.push_back(std::move(element));
  }
  KESSEL_CHECK(next_eq == num_variables());
  bind_couplings();

  std::vector<std::pair<int, int>> entries;
  for (const auto& e : elements_)
    for (auto [eq, var] : e->structure())
      entries.emplace_back(e->first_equation() + eq, e->variables()[var]);
  pattern_ = CscPattern(num_variables(), entries);
  symbolic_ = std::make_unique<SymbolicLu>(pattern_, column_levels());

  for (int i = 0; i < num_elements(); ++i) {
    const Element& e = *elements_[i];
    const int n_vars = static_cast<int>(e.variables().size());
    std::vector<int> slots(static_cast<std::size_t>(e.num_equations() * n_vars), -1);
    for (auto [eq, var] : e.structure())
      slots[eq * n_vars + var] = pattern_.slot(e.first_equation() + eq, e.variables()[var]);
    slots_.push_back(std::move(slots));
    if (e.time_dependent()) time_elements_.push_back(i);
    KESSEL_CHECK(e.num_time_values() == 0 || e.time_dependent());  // stamp_time writes them
    if (e.time_varying_matrix()) time_matrix_ = true;
    if (e.has_hard_valves()) hard_valves_.push_back(i);
    peer_path_ = peer_path_ || e.peer_newton_path();
  }
}

// A hard-valve model refactorizes K at every Newton iterate (the peer's path): its columns are
// ordered by how often they change (SymbolicLu), 2 where a nonlinear element's derivatives
// move between iterates (Element::solution_structure), 1 where K changes once per step
// (time-varying entries) or within a hard-valve element, 0 elsewhere. Other models keep
// COLAMD's order (ChamberSphere's, on the same path, was 8 % slower with the levels).
std::vector<int> Model::column_levels() const {
  bool hard_valves = false;
  for (const auto& e : elements_) hard_valves = hard_valves || e->has_hard_valves();
  if (!hard_valves) return {};
  std::vector<int> level(static_cast<std::size_t>(num_variables()), 0);
  for (const auto& e : elements_) {
    auto raise = [&](const std::vector<std::pair<int, int>>& entries, int to) {
      for (const auto& [eq, var] : entries) {
        int& l = level[static_cast<std::size_t>(e->variables()[var])];
        l = std::max(l, to);
      }
    };
    if (e->time_varying_matrix()) raise(e->time_structure(), 1);
    if (e->has_hard_valves()) raise(e->structure(), 1);
    if (e->nonlinear(parameters_.data() + e->first_parameter())) raise(e->solution_structure(), 2);
  }
  return level;
}

void Model::bind_couplings() {
  for (auto& e : elements_) {
    std::vector<int> vars, params;
    for (const auto& name : e->coupled_variable_names()) vars.push_back(variable_index(name));
    for (const auto& name : e->coupled_parameter_names()) {
      const auto it = std::find(parameter_names_.begin(), parameter_names_.end(), name);
      params.push_back(
          it == parameter_names_.end() ? -1 : static_cast<int>(it - parameter_names_.begin()));
    }
    for (const int k : vars) KESSEL_CHECK(k >= 0);  // the loader checked the coupled element
    for (const int k : params) KESSEL_CHECK(k >= 0);
    if (!vars.empty() || !params.empty()) e->bind_coupling(vars, params);
  }
}

int Model::variable_index(const std::string& name) const {
  auto it = std::find(variable_names_.begin(), variable_names_.end(), name);
  return it == variable_names_.end() ? -1 : static_cast<int>(it - variable_names_.begin());
}

std::vector<int> Model::nonlinear_elements(const double* params) const {
  std::vector<int> out;
  for (int i = 0; i < num_elements(); ++i)
    if (elements_[i]->nonlinear(params + elements_[i]->first_parameter())) out.push_back(i);
  return out;
}

std::vector<int> chamber_volumes(const Model& model) {
  std::vector<int> out;
  for (int i = 0; i < model.num_elements(); ++i)
    for (const int v : model.element(i).volume_variables())
      out.push_back(model.element(i).variables()[v]);
  return out;
}

int Model::element_index(const std::string& name) const {
  for (int i = 0; i < num_elements(); ++i)
    if (elements_[i]->name() == name) return i;
  return -1;
}

}  // namespace kessel::lpn
