#include "lpn/registry.hpp"

#include <map>

#include "lpn/activation.hpp"
#include "lpn/elements/blood_vessel.hpp"
#include "lpn/elements/blood_vessel_crl.hpp"
#include "lpn/elements/blood_vessel_junction.hpp"
#include "lpn/elements/blood_vessel_rc.hpp"
#include "lpn/elements/chamber_elastance_inductor.hpp"
#include "lpn/elements/chamber_elastance_inductor_exponential.hpp"
#include "lpn/elements/chamber_sphere.hpp"
#include "lpn/elements/closed_loop_coronary.hpp"
#include "lpn/elements/closed_loop_heart_pulmonary.hpp"
#include "lpn/elements/closed_loop_rcr.hpp"
#include "lpn/elements/coronary_bc.hpp"
#include "lpn/elements/coronary_var_res_bc.hpp"
#include "lpn/elements/flow_bc.hpp"
#include "lpn/elements/junction.hpp"
#include "lpn/elements/linear_elastance_chamber.hpp"
#include "lpn/elements/piecewise_valve.hpp"
#include "lpn/elements/pressure_bc.hpp"
#include "lpn/elements/rcr_bc.hpp"
#include "lpn/elements/resistance_bc.hpp"
#include "lpn/elements/resistive_junction.hpp"
#include "lpn/elements/valve_tanh.hpp"

namespace kessel::lpn {

namespace {

template <class T>
ElementSpec spec(std::string type, Category category, std::vector<ParameterSpec> params) {
  return {std::move(type), category, std::move(params),
          [](Element::Connections c, std::vector<TimeFunction> p) -> std::unique_ptr<Element> {
            return std::make_unique<T>(std::move(c), std::move(p));
          },
          false};
}

// A block of the vessel-based CSV.
ElementSpec in_vessel_csv(ElementSpec s) {
  s.vessel_csv = true;
  return s;
}

// A chamber with an activation function.
ElementSpec activated(ElementSpec s) {
  s.activated = true;
  s.heart_beat = true;
  return s;
}

// A block driven by the heart beat without an activation function object (ChamberSphere).
ElementSpec beating(ElementSpec s) {
  s.heart_beat = true;
  return s;
}

// A boundary condition that may also close an inlet.
ElementSpec inlet(ElementSpec s) {
  s.inlet = true;
  return s;
}

// A boundary condition of a closed loop, whose outlet returns to the heart (where the file's
// `flag` says so, if given).
ElementSpec returns_to_heart(ElementSpec s, std::string flag = {}) {
  s.closed_loop_outlet = true;
  s.outlet_flag = std::move(flag);
  return s;
}

// Parameter shorthands: a resistance/capacitance/inductance (≥ 0), a signed value.
ParameterSpec positive(std::string name) { return {std::move(name)}; }
ParameterSpec optional(std::string name) { return {std::move(name), false, 0.0}; }
ParameterSpec strictly_positive(std::string name) {
  ParameterSpec p{std::move(name)};
  p.positive = true;
  return p;
}
ParameterSpec signal(std::string name, bool required = true) {
  ParameterSpec p{std::move(name), required, 0.0};
  p.may_vary_in_time = true;
  p.nonnegative = false;
  return p;
}
ParameterSpec stenosis(Multiplicity m = Multiplicity::kScalar) {
  ParameterSpec p{"stenosis_coefficient", false, 0.0, m};
  p.nonnegative = false;
  p.warn_if_negative = true;
  return p;
}
ParameterSpec real(std::string name) {  // any sign, constant in time
  ParameterSpec p{std::move(name)};
  p.nonnegative = false;
  return p;
}
ParameterSpec per(Multiplicity m, std::string name, bool required) {
  return {std::move(name), required, 0.0, m};
}

std::vector<ParameterSpec> vessel_parameters() {
  return {positive("R_poiseuille"), optional("C"), optional("L"), stenosis()};
}

// ClosedLoopHeartAndPulmonary's, in its header's order: Tsa, tpwave and Rpd divide.
std::vector<ParameterSpec> heart_parameters() {
  std::vector<ParameterSpec> out;
  for (const char* k : {"Tsa",    "tpwave", "Erv_s",   "Elv_s",   "iml",     "imr",    "Lra_v",
                        "Rra_v",  "Lrv_a",  "Rrv_a",   "Lla_v",   "Rla_v",   "Llv_a",  "Rlv_ao",
                        "Vrv_u",  "Vlv_u",  "Rpd",     "Cp",      "Cpa",     "Kxp_ra", "Kxv_ra",
                        "Kxp_la", "Kxv_la", "Emax_ra", "Emax_la", "Vaso_ra", "Vaso_la"}) {
    const std::string name = k;
    out.push_back(name == "Tsa" || name == "tpwave" || name == "Rpd" ? strictly_positive(name)
                                                                     : positive(name));
  }
  return out;
}

const std::map<std::string, ElementSpec>& registry() {
  using enum Category;
  using M = Multiplicity;
  static const std::map<std::string, ElementSpec> table = [] {
    std::map<std::string, ElementSpec> t;
    auto add = [&t](ElementSpec s) { t.emplace(s.type, std::move(s)); };
    // ---- the one place where element types are registered ----
    add(in_vessel_csv(spec<BloodVessel>("BloodVessel", kVessel, vessel_parameters())));
    add(in_vessel_csv(spec<BloodVesselCRL>("BloodVesselCRL", kVessel, vessel_parameters())));
    add(spec<Junction>("NORMAL_JUNCTION", kJunction, {}));
    add(spec<BloodVesselJunction>("BloodVesselJunction", kJunction,
                                  {per(M::kPerOutlet, "R_poiseuille", true),
                                   per(M::kPerOutlet, "L", false), stenosis(M::kPerOutlet)}));
    add(spec<ResistiveJunction>("resistive_junction", kJunction, {per(M::kPerPort, "R", true)}));
    add(inlet(spec<FlowBC>("FLOW", kBoundaryCondition, {signal("Q")})));
    add(inlet(spec<PressureBC>("PRESSURE", kBoundaryCondition, {signal("P")})));
    add(spec<ResistanceBC>("RESISTANCE", kBoundaryCondition, {positive("R"), signal("Pd")}));
    add(spec<RcrBC>("RCR", kBoundaryCondition,
                    {positive("Rp"), positive("C"), positive("Rd"), signal("Pd", false)}));
    add(spec<CoronaryBC>("CORONARY", kBoundaryCondition,
                         {positive("Ra1"), positive("Ra2"), positive("Rv1"), positive("Ca"),
                          positive("Cc"), signal("Pim"), signal("P_v")}));
    add(spec<CoronaryVarResBC>(
        "CORONARY_VAR_RES", kBoundaryCondition,
        {positive("Ra1"), positive("Ra2_min"), positive("Ra2_max"), positive("Rv1"),
         positive("Ca"), positive("Cc"), signal("Pim"), signal("P_v"), positive("T_vc"),
         positive("T_vr")}));
    add(spec<ValveTanh>("ValveTanh", kValve,
                        {positive("Rmax"), positive("Rmin"), positive("Steepness")}));
    add(in_vessel_csv(
        spec<PiecewiseValve>("PiecewiseValve", kValve, {positive("Rmax"), positive("Rmin")})));
    add(activated(
        spec<ChamberElastanceInductor>("ChamberElastanceInductor", kChamber,
                                       {positive("Emax"), positive("Emin"), positive("Vrd"),
                                        positive("Vrs"), positive("Impedance")})));
    add(activated(spec<ChamberElastanceInductorExponential>(
        "ChamberElastanceInductorExponential", kChamber,
        {positive("Emax"), positive("Impedance"), positive("Kxp"), positive("Kxv"),
         positive("Vaso")})));
    add(in_vessel_csv(activated(
        spec<LinearElastanceChamber>("LinearElastanceChamber", kChamber,
                                     {positive("Emax"), positive("Epass"), positive("Vrest")}))));
    add(spec<BloodVesselRC>("BloodVesselRC", kVessel, {strictly_positive("Rpd"), positive("Cp")}));
    add(returns_to_heart(spec<ClosedLoopRcr>("ClosedLoopRCR", kClosedLoop,
                                             {positive("Rp"), positive("C"), positive("Rd")}),
                         "closed_loop_outlet"));
    for (const bool left : {true, false}) {
      const std::vector<ParameterSpec> bed = {positive("Ra"), positive("Ram"), positive("Rv"),
                                              positive("Ca"), positive("Cim")};
      add(returns_to_heart(
          left ? spec<ClosedLoopCoronaryLeft>("ClosedLoopCoronaryLeft", kClosedLoop, bed)
               : spec<ClosedLoopCoronaryRight>("ClosedLoopCoronaryRight", kClosedLoop, bed)));
    }
    add(beating(spec<ClosedLoopHeartPulmonary>("ClosedLoopHeartAndPulmonary", kClosedLoop,
                                            heart_parameters())));
    add(beating(spec<ChamberSphere>(
        "ChamberSphere", kVessel,
        {strictly_positive("rho"), strictly_positive("thick0"), strictly_positive("radius0"),
         positive("W1"), positive("W2"), positive("eta"), positive("sigma_max"), real("alpha_max"),
         real("alpha_min"), real("tsys"), real("tdias"), strictly_positive("steepness")})));
    return t;
  }();
  return table;
}

}  // namespace

const ElementSpec* find_element_spec(const std::string& type) {
  const auto& table = registry();
  auto it = table.find(type);
  return it == table.end() ? nullptr : &it->second;
}

std::vector<ParameterSpec> block_parameter_specs(const ElementSpec& spec,
                                                 const std::string& activation) {
  std::vector<ParameterSpec> out = spec.parameters;
  const ActivationSpec* a = spec.activated ? find_activation(activation) : nullptr;
  if (a == nullptr) return out;
  for (std::size_t k = 0; k < a->parameters.size(); ++k) {
    ParameterSpec p{a->parameters[k]};
    p.positive = a->positive[k];
    p.nonnegative = a->positive[k];  // start times may be negative (wrapped into the beat)
    p.activation = true;
    out.push_back(std::move(p));
  }
  return out;
}

std::vector<std::string> registered_types(Category category) {
  std::vector<std::string> out;
  for (const auto& [name, s] : registry())
    if (s.category == category) out.push_back(name);
  return out;
}

}  // namespace kessel::lpn
