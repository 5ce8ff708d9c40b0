#include "lpn/model.hpp"

#include <algorithm>

#include "lpn/check.hpp"
#include "lpn/elements/junction.hpp"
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

// Two nodes joined by a NORMAL_JUNCTION of one inlet and one outlet share the inlet node's
// (P, Q) when merging (ModelOptions).
std::vector<char> Model::assign_node_variables(const NetworkDescription& network,
                                               ModelOptions options) {
  std::vector<int> rep(node_names_.size());
  for (std::size_t i = 0; i < rep.size(); ++i) rep[i] = static_cast<int>(i);
  std::vector<char> merged(network.blocks.size(), 0);
  for (std::size_t b = 0; b < network.blocks.size() && options.merge_connections; ++b) {
    const BlockDescription& block = network.blocks[b];
    if (!is_one_to_one_junction(block)) continue;
    const auto& keep = options.distinct_nodes;
    if (std::find(keep.begin(), keep.end(), block.inlet_nodes[0]) != keep.end() ||
        std::find(keep.begin(), keep.end(), block.outlet_nodes[0]) != keep.end())
      continue;
    rep[static_cast<std::size_t>(block.outlet_nodes[0])] = block.inlet_nodes[0];
    merged[b] = 1;
  }
  node_pq_.assign(node_names_.size(), {-1, -1});
  for (std::size_t i = 0; i < rep.size(); ++i) {
    if (rep[i] != static_cast<int>(i)) continue;
    node_pq_[i] = {num_variables() + 1, num_variables()};  // (P, Q): flow first
    variable_names_.push_back(flow_name(static_cast<int>(i)));
    variable_names_.push_back(pressure_name(static_cast<int>(i)));
  }
  for (std::size_t i = 0; i < rep.size(); ++i) {
    int r = rep[i];
    while (rep[static_cast<std::size_t>(r)] != r) r = rep[static_cast<std::size_t>(r)];
    node_pq_[i] = node_pq_[static_cast<std::size_t>(r)];
    named_.push_back({flow_name(static_cast<int>(i)), node_pq_[i].second});
    named_.push_back({pressure_name(static_cast<int>(i)), node_pq_[i].first});
  }
  return merged;
}

void Model::add_element(const BlockDescription& block, bool merged, int& next_eq) {
  const ElementSpec* spec = find_element_spec(block.type);
  KESSEL_CHECK(spec != nullptr);
  const int index = num_elements();
  for (int node : block.inlet_nodes) node_down_[node] = index;
  for (int node : block.outlet_nodes) node_up_[node] = index;
  categories_.push_back(spec->category);
  Element::Connections connections{block.name, block.inlet_nodes, block.outlet_nodes,
                                   block.activation};
  std::unique_ptr<Element> element;
  if (merged)
    element = std::make_unique<MergedConnection>(std::move(connections));
  else
    element = spec->make(std::move(connections), block.parameters);
  element->set_node_variables(node_pq_);
  std::vector<int> internals;
  for (const auto& var : element->internal_variable_names()) {
    internals.push_back(num_variables());
    named_.push_back({var, num_variables()});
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

Model::Model(const NetworkDescription& network, ModelOptions options)
    : node_names_(network.node_names) {
  // Node variables first (flow, pressure of each node with its own), then the elements' internal
  // ones.
  const std::vector<char> merged = assign_node_variables(network, options);
  int next_eq = 0;
  node_up_.assign(node_names_.size(), -1);
  node_down_.assign(node_names_.size(), -1);
  for (std::size_t b = 0; b < network.blocks.size(); ++b)
    add_element(network.blocks[b], merged[b] != 0, next_eq);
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
    if (e.time_dependent())
      for (const int k : e.time_parameters()) time_params_.push_back(e.first_parameter() + k);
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
  auto it = std::find_if(named_.begin(), named_.end(),
                         [&](const NamedVariable& v) { return v.name == name; });
  return it == named_.end() ? -1 : it->index;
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
