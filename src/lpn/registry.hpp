#pragma once
// The one registry of element types: each type's JSON name, category, parameters (names as
// svZeroDSolver spells them, defaults, constraints) and factory. Adding an element is one
// file plus one line in registry.cpp; the loader asks this registry what to read.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "lpn/element.hpp"

namespace kessel::lpn {

// kClosedLoop: the blocks of svZeroDSolver's closed loops around its heart block (the heart
// itself and the boundary conditions whose outlets return to it, e.g. ClosedLoopRCR).
enum class Category { kVessel, kJunction, kBoundaryCondition, kValve, kChamber, kClosedLoop };
// Vessels, valves, chambers and closed-loop blocks have one inlet and one outlet.
inline bool two_port(Category c) {
  return c == Category::kVessel || c == Category::kValve || c == Category::kChamber ||
         c == Category::kClosedLoop;
}
// How many values a parameter has: one, one per junction outlet, or one per junction port.
enum class Multiplicity { kScalar, kPerOutlet, kPerPort };

struct ParameterSpec {
  std::string name;
  bool required = true;
  double default_value = 0.0;
  Multiplicity multiplicity = Multiplicity::kScalar;
  bool may_vary_in_time = false;  // may be given as an array over `t`
  bool nonnegative = true;      // negative values are refused (stenosis: warned)
  bool warn_if_negative = false;
  bool positive = false;    // must be > 0
  bool activation = false;  // read from a chamber's activation_function object
};

struct ElementSpec {
  std::string type;
  Category category;
  std::vector<ParameterSpec> parameters;
  std::function<std::unique_ptr<Element>(Element::Connections, std::vector<TimeFunction>)> make;
  // A boundary condition that may close a vessel's or junction's inlet (FLOW, PRESSURE); the
  // others (RCR, RESISTANCE, CORONARY, ...) are written for flow into them and close outlets only.
  bool inlet = false;
  // A chamber driven by an activation function, whose parameters follow the spec's own.
  bool activated = false;
  // Driven by the heart beat (the activated chambers, ChamberSphere): it needs the file's period,
  // and a closed loop through it can hold and drive its volume.
  bool heart_beat = false;
  // Written in svZeroDSolver's vessel-based CSV (BloodVessel, BloodVesselCRL,
  // LinearElastanceChamber, PiecewiseValve; the format leaves the other two-port blocks out).
  bool vessel_csv = false;
  // A closed-loop block listed among the boundary_conditions (ClosedLoopRCR, the closed-loop
  // coronaries): it closes a vessel's outlet, and its own outlet returns to the heart's inlet
  // junction; `outlet_flag`, if not empty, is the key of its values that must say so (true).
  bool closed_loop_outlet = false;
  std::string outlet_flag = {};
};

struct BlockDescription;
// "name" or "name[k]" for each flattened parameter of a block, in element parameter order.
std::vector<std::string> flattened_parameter_names(const ElementSpec& spec,
                                                   const BlockDescription& block);
// The specs of a block's parameters in element order: the type's, then for an activated
// chamber its activation function's (activation = true).
std::vector<ParameterSpec> block_parameter_specs(const ElementSpec& spec,
                                                 const std::string& activation);

// nullptr if the type is unknown.
const ElementSpec* find_element_spec(const std::string& type);
std::vector<std::string> registered_types(Category category);

}  // namespace kessel::lpn
