#pragma once
// The immutable LPN model: elements, nodes, the global DOF map, the sparsity pattern of the
// system and its symbolic LU. Built once from a NetworkDescription, then shared read-only by
// every thread (all members const after construction); a solve's mutable state lives in a
// Workspace (lpn/workspace.hpp) and its parameter values are passed as an argument.
#include <memory>
#include <string>
#include <vector>

#include "lpn/element.hpp"
#include "lpn/registry.hpp"
#include "lpn/sparse.hpp"
#include "lpn/sparse_lu.hpp"

namespace kessel::lpn {

struct BlockDescription {
  std::string type;  // registry key, e.g. "BloodVessel", "RCR", "NORMAL_JUNCTION"
  std::string name;
  std::vector<int> inlet_nodes, outlet_nodes;  // indices into NetworkDescription::node_names
  std::vector<TimeFunction> parameters;        // in the registry's flattened parameter order
  std::string activation = {};                 // a chamber's activation function type
};

struct NetworkDescription {
  std::vector<std::string> node_names;  // a node joins one upstream and one downstream block
  std::vector<BlockDescription> blocks; // in DOF-assignment order
};

// How the Model forms the system. A NORMAL_JUNCTION of one inlet and one outlet only equates
// its two nodes' P and Q: merged, the two nodes share one (P, Q) pair and the junction has no
// equations (2 unknowns fewer for each; 20 of 0104_0001's 77), the solution being the same.
// The optimizer keeps them: it fits each element's equations to the high-fidelity data, on
// which the two nodes may differ.
struct ModelOptions {
  bool merge_connections = true;
  std::vector<int> distinct_nodes = {};  // never merged (an initial condition tells them apart)
};

// A NORMAL_JUNCTION of one inlet and one outlet: the two nodes the Model merges.
inline bool is_one_to_one_junction(const BlockDescription& block) {
  return block.type == "NORMAL_JUNCTION" && block.inlet_nodes.size() == 1 &&
         block.outlet_nodes.size() == 1;
}

// A variable of the network by name: a merged node's P and Q answer to both nodes' names.
struct NamedVariable {
  std::string name;
  int index;  // the unknown
};

class Model {
 public:
  explicit Model(const NetworkDescription& network, ModelOptions options = {});
  Model(const Model&) = delete;
  Model& operator=(const Model&) = delete;

  // The unknowns and a name of each (of a merged node's P and Q, the junction's inlet node's).
  int num_variables() const { return static_cast<int>(variable_names_.size()); }
  const std::vector<std::string>& variable_names() const { return variable_names_; }
  // Every variable name of the network, in the order of the unmerged unknowns (per node flow
  // then pressure, then the elements' internal variables): svZeroDSolver's output order.
  const std::vector<NamedVariable>& named_variables() const { return named_; }
  int variable_index(const std::string& name) const;  // any name of named_variables; -1 if absent
  // The names of a node's pressure and flow ("pressure:" / "flow:" and the node's name).
  std::string pressure_name(int node) const { return pressure_name_of(node_names_[node]); }
  std::string flow_name(int node) const { return flow_name_of(node_names_[node]); }
  static std::string pressure_name_of(const std::string& node) { return "pressure:" + node; }
  static std::string flow_name_of(const std::string& node) { return "flow:" + node; }
  const std::vector<std::string>& node_names() const { return node_names_; }
  int node_pressure(int node) const { return node_pq_[node].first; }
  int node_flow(int node) const { return node_pq_[node].second; }

  int num_elements() const { return static_cast<int>(elements_.size()); }
  const Element& element(int i) const { return *elements_[i]; }
  Category category(int i) const { return categories_[i]; }
  // The element upstream / downstream of a node.
  int node_upstream(int node) const { return node_up_[node]; }
  int node_downstream(int node) const { return node_down_[node]; }
  int element_index(const std::string& name) const;  // -1 if absent
  const int* element_slots(int i) const { return slots_[i].data(); }
  const std::vector<int>& time_dependent_elements() const { return time_elements_; }
  // The global indices of the parameters their stamp_time reads (Element::time_parameters).
  const std::vector<int>& time_parameters() const { return time_params_; }
  // True when some element's E or F depends on time (K must be refactored every step).
  bool time_varying_matrix() const { return time_matrix_; }
  // Elements with hard valves (Element::has_hard_valves), in element order.
  const std::vector<int>& hard_valve_elements() const { return hard_valves_; }
  // Some element needs the peer's Newton path (Element::peer_newton_path).
  bool peer_newton_path() const { return peer_path_; }
  // Nonlinear elements for these parameter values (a model without stenosis has none).
  std::vector<int> nonlinear_elements(const double* params) const;

  // Scalar parameters of all elements, concatenated in element order (file values).
  const std::vector<double>& default_parameters() const { return parameters_; }
  const std::vector<std::string>& parameter_names() const { return parameter_names_; }

  const CscPattern& pattern() const { return pattern_; }
  const SymbolicLu& symbolic_lu() const { return *symbolic_; }

 private:
  // The nodes' (P, Q) unknowns; true for each block whose nodes were merged into one.
  std::vector<char> assign_node_variables(const NetworkDescription& network, ModelOptions options);
  void add_element(const BlockDescription& block, bool merged, int& next_eq);
  void bind_couplings();  // Element::coupled_variable_names, coupled_parameter_names
  std::vector<int> column_levels() const;  // SymbolicLu's ordering constraint
  std::vector<std::string> node_names_, variable_names_, parameter_names_;
  std::vector<NamedVariable> named_;
  std::vector<std::pair<int, int>> node_pq_;
  std::vector<std::unique_ptr<Element>> elements_;
  std::vector<std::vector<int>> slots_;  // per element: eq*n_vars + var -> value slot, or -1
  std::vector<int> time_elements_, time_params_, hard_valves_;
  std::vector<Category> categories_;
  std::vector<int> node_up_, node_down_;
  std::vector<double> parameters_;
  bool time_matrix_ = false, peer_path_ = false;
  CscPattern pattern_;
  std::unique_ptr<SymbolicLu> symbolic_;
};

// The global ids of every element's blood volumes (Element::volume_variables), in element order.
std::vector<int> chamber_volumes(const Model& model);

}  // namespace kessel::lpn
