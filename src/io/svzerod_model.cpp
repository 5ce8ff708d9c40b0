#include "io/svzerod_model.hpp"

#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "io/csv_output.hpp"
#include "io/input_error.hpp"
#include "io/json_reader.hpp"
#include "io/memory_limit.hpp"
#include "lpn/activation.hpp"
#include "lpn/elements/closed_loop_heart_pulmonary.hpp"
#include "lpn/registry.hpp"

namespace kessel::io {

using nlohmann::json;

namespace {

// Block types of svZeroDSolver that kessel does not model.
const std::set<std::string> kUnsupported = {"BloodVesselRCR"};

// The names svZeroDSolver gives its closed-loop heart and the junctions on either side of it.
constexpr const char* kHeartName = lpn::kClosedLoopHeartName;
constexpr const char* kHeartInlet = "J_heart_inlet";
constexpr const char* kHeartOutlet = "J_heart_outlet";
constexpr const char* kHeartType = "ClosedLoopHeartAndPulmonary";

std::string fmt(double v) { return format_number(v); }

using Reader = JsonReader;

// One block as read from the file, before nodes are numbered.
struct RawBlock {
  std::string type, name, path;
  lpn::Category category;
  const json* values = nullptr;  // the value object (may be null for a junction)
  std::string values_path;
  // A chamber's activation_function object and its type.
  const json* activation = nullptr;
  std::string activation_path = {}, activation_type = {};
};

// The parameters of one block in registry order, flattened, validated.
class ParameterReader {
 public:
  ParameterReader(const Reader& r, std::vector<std::string>& warnings)
      : r_(r), warnings_(warnings) {}

  std::vector<lpn::TimeFunction> read(const RawBlock& b, const lpn::ElementSpec& spec,
                                      std::size_t n_inlets, std::size_t n_outlets) {
    static const json kEmpty = json::object();
    const json& own = b.values ? *b.values : kEmpty;
    const auto specs = lpn::block_parameter_specs(spec, b.activation_type);
    check_keys(b, specs, own, false);
    if (b.activation) check_keys(b, specs, *b.activation, true);
    std::vector<lpn::TimeFunction> out;
    for (const auto& p : specs) {
      const json& values = p.activation ? *b.activation : own;
      const std::string& values_path = p.activation ? b.activation_path : b.values_path;
      const std::string path = values_path + "." + p.name;
      const std::size_t count = p.multiplicity == lpn::Multiplicity::kPerOutlet ? n_outlets
                                : p.multiplicity == lpn::Multiplicity::kPerPort
                                    ? n_inlets + n_outlets
                                    : 1;
      if (!values.contains(p.name)) {
        if (p.required) r_.fail(values_path, "missing required parameter '" + p.name + "'");
        for (std::size_t k = 0; k < count; ++k) out.emplace_back(p.default_value);
        continue;
      }
      const json& v = values.at(p.name);
      if (p.multiplicity != lpn::Multiplicity::kScalar) {
        read_list(v, path, p, count, out);
      } else if (p.may_vary_in_time && v.is_array()) {
        out.push_back(read_signal(b, values, v, path));
      } else {
        out.emplace_back(checked(r_.number(v, path), path, p));
      }
    }
    return out;
  }

  // Period of every time-varying parameter must agree (svZeroDSolver compares exactly).
  void note_period(const lpn::TimeFunction& f, const std::string& path) {
    if (f.is_constant()) return;
    if (period_path_.empty()) {
      period_ = f.period();
      period_path_ = path;
    } else if (f.period() != period_) {
      r_.fail(path, "inconsistent cardiac periods: this signal has period " + fmt(f.period()) +
                        " but " + period_path_ + " has period " + fmt(period_));
    }
  }
  double period() const { return period_; }
  const std::string& period_path() const { return period_path_; }

 private:
  static bool has_signal(const std::vector<lpn::ParameterSpec>& specs) {
    for (const auto& p : specs)
      if (p.may_vary_in_time) return true;
    return false;
  }
  // Keys of the block's own value object, or of its activation_function object.
  void check_keys(const RawBlock& b, const std::vector<lpn::ParameterSpec>& specs,
                  const json& values, bool activation) const {
    const std::string& where = activation ? b.activation_path : b.values_path;
    if (!values.is_object()) r_.fail(where, "must be an object");
    for (const auto& [key, v] : values.items()) {
      if (key.empty() || key[0] == '_' || key == "closed_loop_outlet") continue;
      if (activation ? key == "type" : key == "t" && has_signal(specs)) continue;
      if (!activation && b.category == lpn::Category::kValve &&
          (key == "upstream_block" || key == "downstream_block"))
        continue;
      bool known = false;
      for (const auto& p : specs) known = known || (p.name == key && p.activation == activation);
      if (!known)
        r_.fail(where + "." + key,
                activation ? "unknown parameter for activation function " + b.activation_type
                           : "unknown parameter for block type " + b.type);
    }
  }
  double checked(double x, const std::string& path, const lpn::ParameterSpec& p) const {
    if (!(x > 0.0) && p.positive) r_.fail(path, "must be > 0 (got " + fmt(x) + ")");
    if (x < 0.0 && p.nonnegative) r_.fail(path, "must be >= 0 (got " + fmt(x) + ")");
    if (x < 0.0 && p.warn_if_negative)
      warnings_.push_back(r_.file() + ": " + path + ": negative value " + fmt(x) + " accepted");
    return x;
  }
  void read_list(const json& v, const std::string& path, const lpn::ParameterSpec& p,
                 std::size_t count, std::vector<lpn::TimeFunction>& out) {
    if (p.multiplicity == lpn::Multiplicity::kPerPort && v.is_number()) {
      const double x = checked(r_.number(v, path), path, p);
      for (std::size_t k = 0; k < count; ++k) out.emplace_back(x);
      return;
    }
    const auto xs = r_.numbers(v, path);
    if (xs.size() != count)
      r_.fail(path, "needs " + std::to_string(count) + " values (one per " +
                        (p.multiplicity == lpn::Multiplicity::kPerOutlet ? "outlet" : "port") +
                        "), got " + std::to_string(xs.size()));
    for (std::size_t k = 0; k < xs.size(); ++k)
      out.emplace_back(checked(xs[k], path + "[" + std::to_string(k) + "]", p));
  }
  lpn::TimeFunction read_signal(const RawBlock& b, const json& values, const json& v,
                                const std::string& path) {
    const auto x = r_.numbers(v, path);
    if (!values.contains("t")) r_.fail(b.values_path, "missing 't' for time-varying " + path);
    const auto t = r_.numbers(values.at("t"), b.values_path + ".t");
    if (t.size() != x.size())
      r_.fail(path, "has " + std::to_string(x.size()) + " values but " + b.values_path + ".t has " +
                        std::to_string(t.size()));
    if (x.size() == 1) return lpn::TimeFunction(x[0]);
    for (std::size_t k = 1; k < t.size(); ++k)
      if (!(t[k] > t[k - 1])) r_.fail(b.values_path + ".t", "must be strictly increasing");
    lpn::TimeFunction f(t, x);
    note_period(f, path);
    return f;
  }

  const Reader& r_;
  std::vector<std::string>& warnings_;
  double period_ = -1.0;
  std::string period_path_;
};

}  // namespace

namespace {

// nlohmann's DOM builder, plus the JSON path of the value being read: a syntax error or a
// number that does not fit a double (1e999, which nlohmann refuses instead of reading inf)
// is then reported where it occurs, not only by line and column.
class PathTrackingSax {
 public:
  explicit PathTrackingSax(json& root) : dom_(root, false), budget_(kMemoryShare * usable_memory_bytes()) {}
  bool null() { return value(dom_.null()); }
  bool boolean(bool v) { return value(dom_.boolean(v)); }
  bool number_integer(json::number_integer_t v) { return value(dom_.number_integer(v)); }
  bool number_unsigned(json::number_unsigned_t v) { return value(dom_.number_unsigned(v)); }
  bool number_float(json::number_float_t v, const std::string& s) {
    return value(dom_.number_float(v, s));
  }
  bool string(std::string& v) { return costs(v.size()) && value(dom_.string(v)); }
  bool binary(json::binary_t& v) { return value(dom_.binary(v)); }
  bool start_object(std::size_t n) {
    if (too_deep() || !costs(kObjectBytes)) return false;
    frames_.push_back({false, "", 0});
    return dom_.start_object(n);
  }
  bool key(std::string& k) {
    if (!costs(kMemberBytes + k.size())) return false;
    frames_.back().key = k;
    return dom_.key(k);
  }
  bool end_object() {
    frames_.pop_back();
    return value(dom_.end_object());
  }
  bool start_array(std::size_t n) {
    if (too_deep() || !costs(kObjectBytes)) return false;
    frames_.push_back({true, "", 0});
    return dom_.start_array(n);
  }
  bool end_array() {
    frames_.pop_back();
    return value(dom_.end_array());
  }
  bool parse_error(std::size_t position, const std::string& token,
                   const nlohmann::detail::exception& e) {
    path_ = current_path();
    if (e.id == 406) {  // out_of_range: number overflow
      problem_ = "number " + token + " is out of range (not a finite double)";
    } else {
      problem_ = std::string("malformed JSON: ") + e.what();
    }
    return dom_.parse_error(position, token, e);
  }
  const std::string& path() const { return path_; }
  const std::string& problem() const { return problem_; }

 private:
  struct Frame {
    bool array;
    std::string key;
    std::size_t index;
  };
  // A new array or object would nest deeper than kMaxJsonDepth: stop with the path reached.
  bool too_deep() {
    if (frames_.size() < kMaxJsonDepth) return false;
    path_ = current_path();
    problem_ = "arrays and objects nested deeper than " + std::to_string(kMaxJsonDepth) + " levels";
    return true;
  }
  // The DOM's bytes, estimated as it grows (a value and its array slot: at worst 2 slots of a
  // vector grown by doubling, 3 while it moves; an object's member node and key; a string's
  // characters): past the budget the parse stops with
  // the path reached, before an allocation can fail (which nlohmann's destructors cannot survive).
  static constexpr double kValueBytes = 96, kObjectBytes = 128, kMemberBytes = 128;
  bool costs(double bytes) {
    used_ += bytes;
    if (budget_ <= 0.0 || used_ <= budget_) return true;
    path_ = current_path();
    char msg[200];
    std::snprintf(msg, sizeof msg, "the document would take more than %.2f GiB in memory, %.0f %% of the %.2f GiB this "
                  "process may use", budget_ / (1 << 30), 100 * kMemoryShare, budget_ / kMemoryShare / (1 << 30));
    problem_ = msg;
    return false;
  }
  // A value was completed: the next one in an array has the next index, an object member
  // is over until the next key.
  bool value(bool ok) {
    if (!costs(kValueBytes)) return false;
    if (frames_.empty()) return ok;
    if (frames_.back().array) {
      ++frames_.back().index;
    } else {
      frames_.back().key.clear();
    }
    return ok;
  }
  std::string current_path() const {
    std::string p;
    for (const Frame& f : frames_) {
      if (f.array) {
        p += '[';
        p += std::to_string(f.index);
        p += ']';
      } else if (!f.key.empty()) {
        if (!p.empty()) p += '.';
        p += f.key;
      }
    }
    return p;
  }
  nlohmann::detail::json_sax_dom_parser<json> dom_;
  double budget_, used_ = 0.0;
  std::vector<Frame> frames_;
  std::string path_, problem_;
};

}  // namespace

std::string format_number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.15g", v);
  if (std::strtod(buf, nullptr) != v) std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

json parse_json_text(const std::string& text, const std::string& name) {
  json doc;
  PathTrackingSax sax(doc);
  if (!json::sax_parse(text, &sax)) throw InputError(name, sax.path(), sax.problem());
  return doc;
}

json read_json_file(const std::string& path) {
  check_input_file(path);
  std::error_code ec;
  const std::uintmax_t bytes = std::filesystem::file_size(path, ec);
  if (!ec && bytes > kMaxJsonBytes)
    throw InputError(path, "", "a file of " + std::to_string(bytes) + " bytes: JSON files are read up to " +
                                   std::to_string(kMaxJsonBytes >> 20) + " MiB");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "", "cannot open file");
  std::ostringstream text;
  text << in.rdbuf();
  return parse_json_text(text.str(), path);
}

LoadedModel load_model_file(const std::string& path, lpn::ModelOptions options) {
  return load_model(read_json_file(path), path, options);
}

namespace {

// A node of the network, declared at `path`: a vessel's boundary_conditions entry or one entry
// of a junction's inlet or outlet list.
struct Connection {
  int up, down;  // the upstream and the downstream block
  std::string path;
};

// "vessel", "junction", "valve", "chamber" or "boundary condition".
const char* kind_of(const RawBlock& b) {
  using lpn::Category;
  return b.category == Category::kVessel       ? "vessel"
         : b.category == Category::kJunction   ? "junction"
         : b.category == Category::kValve      ? "valve"
         : b.category == Category::kChamber    ? "chamber"
         : b.category == Category::kClosedLoop ? "closed-loop block"
                                               : "boundary condition";
}

// Whether the block is one of the file's boundary_conditions (closed-loop outlets included).
bool listed_as_bc(const RawBlock& b) {
  return b.category == lpn::Category::kBoundaryCondition ||
         lpn::find_element_spec(b.type)->closed_loop_outlet;
}

// "vessel 'V1'", "junction 'J0'", "boundary condition 'OUT1'".
std::string describe(const RawBlock& b) { return std::string(kind_of(b)) + " '" + b.name + "'"; }

// Block names become node and variable names (flow:V0:J0, pressure_c:OUT1) and CSV cells: an
// empty name, ':' (which would let two joined names coincide), ',', '"' and control characters
// are refused.
void check_name(const Reader& r, const std::string& name, const std::string& path) {
  if (name.empty()) r.fail(path, "a block name must not be empty");
  for (const char ch : name) {
    const auto c = static_cast<unsigned char>(ch);
    if (c == ':')
      r.fail(path, "name '" + name + "' contains ':', the separator of block names in node and "
                   "variable names (flow:V0:J0)");
    if (c == ',' || c == '"')
      r.fail(path, "name '" + name + "' contains " + (c == ',' ? "a comma" : "a double quote") +
                       ", which would break the CSV output");
    if (c < 0x20 || c == 0x7f) {
      char code[8];
      std::snprintf(code, sizeof code, "0x%02x", c);
      r.fail(path, std::string("name contains the control character ") + code +
                       ", which would break the CSV output");
    }
  }
}

struct Builder {
  const Reader& r;
  LoadedModel& out;
  std::vector<RawBlock> blocks;
  std::map<std::string, int> by_name;
  std::vector<Connection> connections;              // in the peer's node order
  std::vector<std::vector<std::size_t>> ins, outs;  // per block, indices into connections
  std::string period_source = "simulation_parameters.cardiac_period";  // where the file sets T

  int add_block(RawBlock b) {
    if (by_name.count(b.name)) r.fail(b.path, "duplicate block name '" + b.name + "'");
    by_name[b.name] = static_cast<int>(blocks.size());
    blocks.push_back(std::move(b));
    ins.emplace_back();
    outs.emplace_back();
    return static_cast<int>(blocks.size()) - 1;
  }
  const lpn::ElementSpec& spec_of(const std::string& type, const std::string& path,
                                  lpn::Category category) const {
    if (kUnsupported.count(type))
      r.fail(path, "unsupported block type '" + type + "' (not part of kessel)");
    const lpn::ElementSpec* spec = lpn::find_element_spec(type);
    if (spec == nullptr || spec->category != category) {
      std::string known;
      for (const auto& t : lpn::registered_types(category)) known += (known.empty() ? "" : ", ") + t;
      if (category ==
          lpn::Category::kBoundaryCondition)  // closed-loop outlets are listed there too
        for (const auto& t : lpn::registered_types(lpn::Category::kClosedLoop))
          if (lpn::find_element_spec(t)->closed_loop_outlet) known += ", " + t;
      r.fail(path, "unknown block type '" + type + "' (known: " + known + ")");
    }
    return *spec;
  }
  // The node up → down, which `owner` (the vessel or junction whose entry `path` is) declares.
  void connect(int up, int down, const std::string& path, int owner) {
    if (up == down) r.fail(path, describe(blocks[up]) + " lists itself");
    const std::string other = describe(blocks[up == owner ? down : up]);
    for (const std::size_t k : outs[up])
      if (connections[k].down == down)
        r.fail(path, other + " is listed twice by " + describe(blocks[owner]) + " (also at " +
                         connections[k].path + ")");
    for (const std::size_t k : ins[up])
      if (connections[k].up == down)
        r.fail(path, other + " is both an inlet and an outlet of " + describe(blocks[owner]) +
                         " (also at " + connections[k].path + ")");
    check_inlet_role(up, path);
    check_free_end(up, false, path);
    check_free_end(down, true, path);
    outs[up].push_back(connections.size());
    ins[down].push_back(connections.size());
    connections.push_back({up, down, path});
  }
  // RCR, RESISTANCE and the coronary conditions are written for flow into them: upstream of a
  // vessel or junction their resistances would act with the wrong sign.
  void check_inlet_role(int bc, const std::string& path) const {
    const RawBlock& b = blocks[bc];
    if (b.category != lpn::Category::kBoundaryCondition || lpn::find_element_spec(b.type)->inlet)
      return;
    std::string inlets;
    for (const auto& t : lpn::registered_types(lpn::Category::kBoundaryCondition))
      if (lpn::find_element_spec(t)->inlet) inlets += (inlets.empty() ? "" : " or ") + t;
    r.fail(path, describe(b) + " of type " + b.type + " cannot close an inlet (" + b.type +
                     " closes outlets; an inlet takes " + inlets + ")");
  }
  // A boundary condition closes one end; a vessel has one connection at each end.
  void check_free_end(int block, bool inlet_side, const std::string& path) const {
    const RawBlock& b = blocks[block];
    if (b.category == lpn::Category::kBoundaryCondition &&
        !(ins[block].empty() && outs[block].empty())) {
      const std::size_t k = ins[block].empty() ? outs[block][0] : ins[block][0];
      r.fail(path, describe(b) + " is already used at " + connections[k].path +
                       " (a boundary condition closes exactly one vessel or junction end)");
    }
    const auto& side = inlet_side ? ins[block] : outs[block];
    if (lpn::two_port(b.category) && !side.empty())
      r.fail(path, describe(b) + " already has its " + (inlet_side ? "inlet" : "outlet") +
                       " connected at " + connections[side[0]].path + " (a " + kind_of(b) +
                       " has one inlet and one outlet connection)");
  }
};

// A closed-loop heart fixes its own period; a conflicting cardiac_period is named as such.
void check_heart_period(const Reader& r, const json& doc) {
  if (!doc.contains("closed_loop_blocks") || !doc.at("closed_loop_blocks").is_array()) return;
  const json& sp = doc.value("simulation_parameters", json::object());
  if (!sp.is_object() || !sp.contains("cardiac_period") || !sp.at("cardiac_period").is_number())
    return;
  const double t_param = sp.at("cardiac_period").get<double>();
  const json& blocks = doc.at("closed_loop_blocks");
  for (std::size_t i = 0; i < blocks.size(); ++i) {
    if (!blocks[i].is_object() || !blocks[i].contains("cardiac_cycle_period")) continue;
    const json& v = blocks[i].at("cardiac_cycle_period");
    if (v.is_number() && v.get<double>() != t_param)
      r.fail("simulation_parameters.cardiac_period",
             "inconsistent cardiac periods: cardiac_period is " + fmt(t_param) +
                 " but closed_loop_blocks[" + std::to_string(i) + "].cardiac_cycle_period is " +
                 fmt(v.get<double>()));
  }
}

const json& array_field(const Reader& r, const json& doc, const char* key, bool required) {
  static const json kEmpty = json::array();
  if (!doc.contains(key)) {
    if (required) r.fail("", std::string("missing required field '") + key + "'");
    return kEmpty;
  }
  if (!doc.at(key).is_array()) r.fail(key, "must be an array");
  return doc.at(key);
}

// The simulation parameters kessel reads (the one list), and the peer's descriptive ones it
// ignores without a word; any other key is ignored with a warning (a typo must not pass silently).
const std::set<std::string> kSimulationParameterKeys = {
    "coupled_simulation", "number_of_cardiac_cycles", "number_of_time_pts_per_cardiac_cycle",
    "absolute_tolerance", "maximum_nonlinear_iterations", "steady_initial", "rho_infty",
    "output_variable_based", "output_mean_only", "output_derivative", "output_all_cycles",
    "output_interval", "use_cycle_to_cycle_error", "sim_cycle_to_cycle_percent_error", "cardiac_period"};
const std::set<std::string> kIgnoredSimulationParameterKeys = {"model_name", "density", "viscosity"};

void read_simulation_parameters(const Reader& r, const json& doc, LoadedModel& out) {
  const json& sp = r.object(doc, "", "simulation_parameters");
  const std::string path = "simulation_parameters";
  auto& s = out.settings;
  if (r.boolean(sp, path, "coupled_simulation", false))
    r.fail(path + ".coupled_simulation", "external solver coupling is not supported");
  s.number_of_cardiac_cycles =
      r.integer(r.member(sp, path, "number_of_cardiac_cycles"), path + ".number_of_cardiac_cycles", 1);
  s.number_of_time_pts_per_cardiac_cycle =
      r.integer(r.member(sp, path, "number_of_time_pts_per_cardiac_cycle"),
                path + ".number_of_time_pts_per_cardiac_cycle", 2);
  const double steps = static_cast<double>(s.number_of_cardiac_cycles) * (s.number_of_time_pts_per_cardiac_cycle - 1) + 1.0;
  if (steps > static_cast<double>(lpn::kMaxTimeSteps))
    r.fail(path + ".number_of_cardiac_cycles",
           std::to_string(s.number_of_cardiac_cycles) + " cycles of " + std::to_string(s.number_of_time_pts_per_cardiac_cycle) +
               " points make " + format_number(steps) + " time steps; at most 1e9");
  auto num = [&](const char* key, double fallback) {
    return sp.contains(key) ? r.number(sp.at(key), path + "." + key) : fallback;
  };
  s.absolute_tolerance = num("absolute_tolerance", 1e-8);
  // Newton's test on the residual, whose entries are pressures (~1e5) and flows (~1e2): above 1e-3
  // a first guess passes without an iteration.
  if (s.absolute_tolerance <= 0.0 || s.absolute_tolerance > 1e-3)
    r.fail(path + ".absolute_tolerance", "must be > 0 and at most 1e-3 (got " + format_number(s.absolute_tolerance) + ")");
  s.maximum_nonlinear_iterations =
      sp.contains("maximum_nonlinear_iterations")
          ? r.integer(sp.at("maximum_nonlinear_iterations"), path + ".maximum_nonlinear_iterations", 1)
          : 30;
  constexpr int kMaxNewtonIterations = 1000;  // per time step; svZeroDSolver's default is 30
  if (s.maximum_nonlinear_iterations > kMaxNewtonIterations)
    r.fail(path + ".maximum_nonlinear_iterations", "must be at most " + std::to_string(kMaxNewtonIterations));
  s.steady_initial = r.boolean(sp, path, "steady_initial", true);
  s.rho_infty = num("rho_infty", 0.5);
  if (s.rho_infty < 0.0 || s.rho_infty > 1.0) r.fail(path + ".rho_infty", "must be in [0, 1]");
  out.output.variable_based = r.boolean(sp, path, "output_variable_based", false);
  out.output.mean_only = r.boolean(sp, path, "output_mean_only", false);
  out.output.derivative = r.boolean(sp, path, "output_derivative", false);
  s.output_all_cycles = r.boolean(sp, path, "output_all_cycles", false);
  s.output_interval = sp.contains("output_interval")
                          ? r.integer(sp.at("output_interval"), path + ".output_interval", 1)
                          : 1;
  s.use_cycle_to_cycle_error = r.boolean(sp, path, "use_cycle_to_cycle_error", false);
  s.sim_cycle_to_cycle_percent_error = num("sim_cycle_to_cycle_percent_error", 1.0);
  if (s.use_cycle_to_cycle_error && !(s.sim_cycle_to_cycle_percent_error > 0.0))
    r.fail(path + ".sim_cycle_to_cycle_percent_error", "must be > 0");
  s.cardiac_period = num("cardiac_period", -1.0);
  for (const auto& [key, value] : sp.items())
    if (!kSimulationParameterKeys.count(key) && !kIgnoredSimulationParameterKeys.count(key))
      out.warnings.push_back(r.file() + ": " + path + "." + key + ": not a simulation parameter kessel knows; ignored");
}


int find_root(std::vector<int>& parent, int i) {
  while (parent[i] != i) i = parent[i] = parent[parent[i]];
  return i;
}

void check_ports(const Reader& r, const RawBlock& blk, std::size_t n_in, std::size_t n_out) {
  using lpn::Category;
  if (lpn::two_port(blk.category)) {
    if (n_in != 1)
      r.fail(blk.path, describe(blk) + " has " + std::to_string(n_in) +
                           " inlet connections (needs exactly one: an inlet boundary condition, "
                           "a junction outlet or a valve)");
    if (n_out != 1)
      r.fail(blk.path, describe(blk) + " has " + std::to_string(n_out) +
                           " outlet connections (needs exactly one: an outlet boundary "
                           "condition, a junction inlet or a valve)");
  } else if (blk.category == Category::kBoundaryCondition) {
    if (n_in + n_out != 1)
      r.fail(blk.path, "boundary condition '" + blk.name + "' is used by " +
                           std::to_string(n_in + n_out) + " vessel ends (needs exactly one)");
  } else if (blk.type == "BloodVesselJunction" && n_in != 1) {
    r.fail(blk.path + ".inlet_vessels", "a BloodVesselJunction has exactly one inlet");
  }
}

void check_connected(const Reader& r, const Builder& b) {
  std::vector<int> parent(b.blocks.size());
  for (std::size_t i = 0; i < parent.size(); ++i) parent[i] = static_cast<int>(i);
  for (const Connection& c : b.connections)
    parent[find_root(parent, c.up)] = find_root(parent, c.down);
  for (std::size_t i = 1; i < b.blocks.size(); ++i)
    if (find_root(parent, static_cast<int>(i)) != find_root(parent, 0))
      r.fail(b.blocks[i].path, "block '" + b.blocks[i].name + "' is not connected to '" +
                                   b.blocks[0].name + "': the network is disconnected");
}

// The blocks of `path` from `from` on, then `from` again: "J0 -> V1 -> J1 -> V3 -> J0", at
// most kShown blocks.
std::string describe_loop(const Builder& b, const std::vector<std::pair<int, std::size_t>>& path,
                          int from) {
  constexpr std::size_t kShown = 8;
  std::size_t k = 0;
  while (path[k].first != from) ++k;
  std::string loop;
  for (std::size_t n = 0; k < path.size(); ++k, ++n) {
    if (n == kShown) return loop + " -> ...";
    loop += b.blocks[path[k].first].name + " -> ";
  }
  return loop + b.blocks[from].name;
}

// Flow runs from the inlet boundary conditions through a directed acyclic network to the
// outlets, or around a closed circulation driven by a heart chamber. A directed cycle of blocks
// that passes no chamber or closed-loop heart (no pump, and no compliance that could hold its
// volume) is refused at the connection that closes it: the search leaves out the connections
// into pumps, so every cycle it still finds has none. With every vessel end connected and only FLOW
// or PRESSURE upstream of a network, a block that no inlet feeds lies on or downstream of such a
// cycle. Depth-first without recursion: `path` holds each block of the current path and the index
// of its next outgoing connection.
void check_no_loops(const Reader& r, const Builder& b) {
  enum State : char { kUnseen, kOnPath, kDone };
  std::vector<State> state(b.blocks.size(), kUnseen);
  std::vector<std::pair<int, std::size_t>> path;
  for (std::size_t start = 0; start < b.blocks.size(); ++start) {
    if (state[start] != kUnseen) continue;
    state[start] = kOnPath;
    path.emplace_back(static_cast<int>(start), 0);
    while (!path.empty()) {
      const int u = path.back().first;
      if (path.back().second == b.outs[u].size()) {
        state[u] = kDone;
        path.pop_back();
        continue;
      }
      const Connection& c = b.connections[b.outs[u][path.back().second++]];
      if (lpn::find_element_spec(b.blocks[c.down].type)->heart_beat) continue;
      if (state[c.down] == kOnPath)
        r.fail(c.path, "a closed loop without a heart chamber: " + describe_loop(b, path, c.down) +
                           " (only a loop through a chamber can hold and drive its volume)");
      if (state[c.down] == kUnseen) {
        state[c.down] = kOnPath;
        path.emplace_back(c.down, 0);
      }
    }
  }
}

// t_param: the period the file gives at `source` (cardiac_period, or a closed-loop heart's), or −1.
double resolve_period(const Reader& r, const ParameterReader& params, double t_param,
                      const std::string& source) {
  const bool given = t_param != -1.0;
  if (given && !(t_param > 0.0)) r.fail(source, "must be > 0");
  if (params.period() > 0.0) {
    if (given && params.period() != t_param)
      r.fail(source, "inconsistent cardiac periods: " + source.substr(source.rfind('.') + 1) +
                         " is " + fmt(t_param) + " but " + params.period_path() + " has period " +
                         fmt(params.period()));
    return params.period();
  }
  return given ? t_param : 1.0;
}

// A name of no variable is warned and left out, as svZeroDSolver leaves it out (its own
// piecewise_Chamber_and_Valve case names a node the model lacks).
std::vector<double> read_initial(const Reader& r, const json& doc, const char* key,
                                 const lpn::Model& model, bool all_keys,
                                 std::vector<std::string>& warnings) {
  std::vector<double> y;
  if (!doc.contains(key)) return y;
  const json& ic = doc.at(key);
  if (!ic.is_object()) r.fail(key, "must be an object");
  y.assign(static_cast<std::size_t>(model.num_variables()), 0.0);
  std::vector<char> given(y.size(), 0);  // a merged node's unknown, given under either name
  for (const auto& [name, v] : ic.items()) {
    const double x = r.number(v, std::string(key) + "." + name);
    if (all_keys && (name == "pressure_all" || name == "flow_all")) continue;
    const int k = model.variable_index(name);
    if (k < 0) {
      warnings.push_back(r.file() + ": " + key + "." + name + ": no variable named '" + name +
                         "' in the model; ignored");
      continue;
    }
    y[k] = x;
    given[static_cast<std::size_t>(k)] = 1;
  }
  if (!all_keys) return y;
  for (const auto& [name, k] : model.named_variables()) {
    if (given[static_cast<std::size_t>(k)]) continue;
    const bool pressure =
        name.rfind("pressure:", 0) == 0 || name.rfind("P_c:", 0) == 0;  // P_c: ClosedLoopRCR's
    if (pressure && ic.contains("pressure_all")) y[k] = ic.at("pressure_all").get<double>();
    else if (!pressure && name.rfind("flow:", 0) == 0 && ic.contains("flow_all"))
      y[k] = ic.at("flow_all").get<double>();
  }
  return y;
}

// A chamber runs on the heart beat: the period must be the file's (cardiac_period or a time
// series), not a default; a two_hill activation must have a finite peak.
void check_chambers(const Builder& b, const lpn::NetworkDescription& net, bool period_given, double T) {
  for (std::size_t i = 0; i < b.blocks.size(); ++i) {
    const RawBlock& blk = b.blocks[i];
    if (!lpn::find_element_spec(blk.type)->heart_beat) continue;
    if (!period_given)
      b.r.fail("simulation_parameters", "chamber '" + blk.name + "' needs the heart beat's period: give "
                                        "cardiac_period (no time series of the model sets it)");
    if (blk.activation_type != "two_hill") continue;
    const auto& p = net.blocks[i].parameters;
    const std::size_t first = lpn::find_element_spec(blk.type)->parameters.size();
    double a[5];
    for (std::size_t k = 0; k < 5; ++k) a[k] = p[first + k].constant_value();
    if (!std::isfinite(lpn::two_hill_normalization(a, T)))
      b.r.fail(blk.activation_path, "two_hill has no finite peak for these tau_1, tau_2, m1, m2 "
                                    "(it underflows to 0 within the beat)");
  }
}

// The two nodes of a NORMAL_JUNCTION of one inlet and one outlet, where the initial conditions
// name them differently (the peer's piecewise_Chamber_and_Valve gives one of them a pressure):
// merged (lpn::ModelOptions) they could not start apart.
std::vector<int> distinct_nodes(const json& doc, const lpn::NetworkDescription& net) {
  std::vector<int> out;
  for (const auto& block : net.blocks) {
    if (!lpn::is_one_to_one_junction(block)) continue;
    const std::string& a = net.node_names[static_cast<std::size_t>(block.inlet_nodes[0])];
    const std::string& z = net.node_names[static_cast<std::size_t>(block.outlet_nodes[0])];
    bool apart = false;
    for (const char* key : {"initial_condition", "initial_condition_d"}) {
      if (!doc.contains(key) || !doc.at(key).is_object()) continue;
      const json& ic = doc.at(key);
      for (const auto name : {&lpn::Model::pressure_name_of, &lpn::Model::flow_name_of}) {
        const auto i = ic.find(name(a)), j = ic.find(name(z));
        apart = apart || (i == ic.end()) != (j == ic.end()) || (i != ic.end() && *i != *j);
      }
    }
    if (!apart) continue;
    out.push_back(block.inlet_nodes[0]);
    out.push_back(block.outlet_nodes[0]);
  }
  return out;
}

void build_network(Builder& b, const json& doc, lpn::ModelOptions options) {
  const Reader& r = b.r;
  LoadedModel& out = b.out;
  auto& net = out.network;
  std::vector<std::vector<int>> in(b.blocks.size()), outn(b.blocks.size());
  for (const Connection& c : b.connections) {
    const int node = static_cast<int>(net.node_names.size());
    net.node_names.push_back(b.blocks[c.up].name + ":" + b.blocks[c.down].name);
    outn[c.up].push_back(node);
    in[c.down].push_back(node);
  }
  if (b.blocks.empty()) r.fail("", "the model has no blocks");
  for (std::size_t i = 0; i < b.blocks.size(); ++i) check_ports(r, b.blocks[i], in[i].size(), outn[i].size());
  check_no_loops(r, b);
  check_connected(r, b);
  ParameterReader params(r, out.warnings);
  for (std::size_t i = 0; i < b.blocks.size(); ++i) {
    const RawBlock& blk = b.blocks[i];
    const auto* spec = lpn::find_element_spec(blk.type);
    net.blocks.push_back({blk.type, blk.name, in[i], outn[i],
                          params.read(blk, *spec, in[i].size(), outn[i].size()),
                          blk.activation_type});
    if (spec->vessel_csv) out.vessel_blocks.push_back(static_cast<int>(i));
  }
  auto& s = out.settings;
  const bool period_given = s.cardiac_period != -1.0 || params.period() > 0.0;
  s.cardiac_period = resolve_period(r, params, s.cardiac_period, b.period_source);
  check_chambers(b, net, period_given, s.cardiac_period);
  for (const int node : distinct_nodes(doc, net)) options.distinct_nodes.push_back(node);
  out.model = std::make_unique<lpn::Model>(net, options);
  s.initial_y = read_initial(r, doc, "initial_condition", *out.model, true, out.warnings);
  s.initial_ydot = read_initial(r, doc, "initial_condition_d", *out.model, false, out.warnings);
}

// Vessels become blocks 0 … n−1 in file order; `by_id` maps each vessel_id to its block.
void read_vessels(Builder& b, const json& vessels, std::map<long long, int>& by_id) {
  const Reader& r = b.r;
  for (std::size_t i = 0; i < vessels.size(); ++i) {
    const std::string path = "vessels[" + std::to_string(i) + "]";
    const json& v = vessels[i];
    if (!v.is_object()) r.fail(path, "must be an object");
    RawBlock blk{v.contains("zero_d_element_type") ? r.string(v, path, "zero_d_element_type")
                                                   : std::string("BloodVessel"),
                 r.string(v, path, "vessel_name"), path, lpn::Category::kVessel, nullptr, ""};
    b.spec_of(blk.type, path + ".zero_d_element_type", lpn::Category::kVessel);
    check_name(r, blk.name, path + ".vessel_name");
    blk.values = &r.object(v, path, "zero_d_element_values");
    blk.values_path = path + ".zero_d_element_values";
    if (v.contains("vessel_id")) {
      const long long id = r.integer(v.at("vessel_id"), path + ".vessel_id", 0);
      if (by_id.count(id)) r.fail(path + ".vessel_id", "duplicate vessel_id " + std::to_string(id));
      by_id[id] = static_cast<int>(i);
    }
    b.add_block(std::move(blk));
  }
}

void read_boundary_conditions(Builder& b, const json& bcs) {
  const Reader& r = b.r;
  for (std::size_t i = 0; i < bcs.size(); ++i) {
    const std::string path = "boundary_conditions[" + std::to_string(i) + "]";
    const json& v = bcs[i];
    if (!v.is_object()) r.fail(path, "must be an object");
    RawBlock blk{r.string(v, path, "bc_type"), r.string(v, path, "bc_name"), path,
                 lpn::Category::kBoundaryCondition, nullptr, ""};
    const lpn::ElementSpec* returns = lpn::find_element_spec(blk.type);
    if (returns != nullptr && returns->closed_loop_outlet)
      blk.category = lpn::Category::kClosedLoop;
    b.spec_of(blk.type, path + ".bc_type", blk.category);
    check_name(r, blk.name, path + ".bc_name");
    blk.values = &r.object(v, path, "bc_values");
    blk.values_path = path + ".bc_values";
    const std::string flag = returns != nullptr ? returns->outlet_flag : std::string();
    if (!flag.empty() && !r.boolean(*blk.values, blk.values_path, flag.c_str(), false))
      r.fail(blk.values_path + "." + flag,
             "must be true: a " + blk.type +
                 "'s outlet returns to the closed-loop heart (an open "
                 "outlet takes RCR)");
    b.add_block(std::move(blk));
  }
}

// Each vessel's boundary_conditions: the inlet condition upstream of it, the outlet one downstream.
void connect_vessel_ends(Builder& b, const json& vessels) {
  const Reader& r = b.r;
  for (std::size_t i = 0; i < vessels.size(); ++i) {
    const std::string path = "vessels[" + std::to_string(i) + "].boundary_conditions";
    const int self = static_cast<int>(i);
    if (!vessels[i].contains("boundary_conditions")) continue;
    const json& bc =
        r.object(vessels[i], "vessels[" + std::to_string(i) + "]", "boundary_conditions");
    r.only_keys(bc, path, {"inlet", "outlet"});
    for (const char* end : {"inlet", "outlet"}) {
      if (!bc.contains(end)) continue;
      const std::string name = r.string(bc, path, end);
      auto it = b.by_name.find(name);
      if (it == b.by_name.end() || !listed_as_bc(b.blocks[it->second]))
        r.fail(path + "." + end, "no boundary condition named '" + name + "'");
      if (std::string(end) == "inlet" &&
          b.blocks[it->second].category == lpn::Category::kClosedLoop)
        r.fail(path + "." + end, describe(b.blocks[it->second]) + " of type " +
                                     b.blocks[it->second].type +
                                     " closes an outlet (its own outlet "
                                     "returns to the closed-loop heart)");
      if (std::string(end) == "inlet")
        b.connect(it->second, self, path + "." + end, self);
      else
        b.connect(self, it->second, path + "." + end, self);
    }
  }
}

// external_solver_coupling_blocks[i]: {"name", "type", "location", "connected_block", "values",
// "periodic"}, the blocks through which svZeroDSolver couples to a 3D solver. Run alone, as here,
// each is the boundary condition of its type (FLOW, PRESSURE) with its values over one period.
void read_coupling_blocks(Builder& b, const json& list) {
  const Reader& r = b.r;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string path = "external_solver_coupling_blocks[" + std::to_string(i) + "]";
    const json& v = list[i];
    if (!v.is_object()) r.fail(path, "must be an object");
    RawBlock blk{r.string(v, path, "type"),
                 r.string(v, path, "name"),
                 path,
                 lpn::Category::kBoundaryCondition,
                 nullptr,
                 ""};
    const lpn::ElementSpec& spec =
        b.spec_of(blk.type, path + ".type", lpn::Category::kBoundaryCondition);
    if (!spec.inlet)
      r.fail(path + ".type",
             "a coupling block is a FLOW or PRESSURE condition (got " + blk.type + ")");
    check_name(r, blk.name, path + ".name");
    if (!r.boolean(v, path, "periodic", true))
      r.fail(path + ".periodic",
             "must be true: run without the 3D solver, kessel repeats the "
             "values over each cardiac cycle");
    blk.values = &r.object(v, path, "values");
    blk.values_path = path + ".values";
    b.add_block(std::move(blk));
  }
}

// Each coupling block at its place: "inlet" upstream of its connected block (a boundary
// condition that closes outlets, or a vessel), "outlet" downstream of it (a vessel; at
// "ClosedLoopHeartAndPulmonary" the heart's outlet_blocks list it instead). The peer also takes
// an outlet one after a ClosedLoopRCR whose closed_loop_outlet is false; kessel has no such
// open ClosedLoopRCR (an RCR is that).
void connect_coupling_blocks(Builder& b, const json& list) {
  const Reader& r = b.r;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string path = "external_solver_coupling_blocks[" + std::to_string(i) + "]";
    const int self = b.by_name.at(list[i].at("name").get<std::string>());
    const std::string location = r.string(list[i], path, "location");
    const std::string target = r.string(list[i], path, "connected_block");
    const std::string cpath = path + ".connected_block";
    if (location != "inlet" && location != "outlet")
      r.fail(path + ".location", "must be \"inlet\" or \"outlet\" (got \"" + location + "\")");
    const bool inlet = location == "inlet";
    if (target == kHeartType) {
      if (inlet)
        r.fail(cpath, std::string("an inlet coupling block cannot feed the ") + kHeartType);
      continue;
    }
    const auto it = b.by_name.find(target);
    if (it == b.by_name.end()) r.fail(cpath, "no block named '" + target + "'");
    const RawBlock& other = b.blocks[static_cast<std::size_t>(it->second)];
    const bool vessel = other.category == lpn::Category::kVessel;
    const bool fits =
        vessel || (inlet && listed_as_bc(other) && !lpn::find_element_spec(other.type)->inlet);
    if (!fits)
      r.fail(cpath, describe(other) + " cannot take an " + location +
                        " coupling block (an inlet one feeds a vessel or an outlet condition, an "
                        "outlet one follows a vessel)");
    if (inlet)
      b.connect(self, it->second, cpath, self);
    else
      b.connect(it->second, self, cpath, self);
  }
}

// The block that one entry (at kpath) of a junction's port list names by vessel_id or by name.
int listed_block(const Builder& b, const json& entry, const std::string& kpath, bool by_id,
                 const std::map<long long, int>& vessel_by_id) {
  if (by_id) {
    const long long id = b.r.integer(entry, kpath, 0);
    if (!vessel_by_id.count(id)) b.r.fail(kpath, "no vessel with vessel_id " + std::to_string(id));
    return vessel_by_id.at(id);
  }
  if (!entry.is_string()) b.r.fail(kpath, "must be a block name");
  const auto it = b.by_name.find(entry.get<std::string>());
  if (it == b.by_name.end()) b.r.fail(kpath, "no block named '" + entry.get<std::string>() + "'");
  return it->second;
}

int read_junction(Builder& b, const json& v, const std::string& path) {
  const Reader& r = b.r;
  if (!v.is_object()) r.fail(path, "must be an object");
  RawBlock blk{r.string(v, path, "junction_type"), r.string(v, path, "junction_name"), path,
               lpn::Category::kJunction, nullptr, path + ".junction_values"};
  b.spec_of(blk.type, path + ".junction_type", lpn::Category::kJunction);
  check_name(r, blk.name, path + ".junction_name");
  if (v.contains("junction_values")) blk.values = &r.object(v, path, "junction_values");
  return b.add_block(std::move(blk));
}

// The junction `self`'s ports, by vessel_id or by block name.
void connect_junction(Builder& b, const json& v, const std::string& path, int self,
                      const std::map<long long, int>& vessel_by_id) {
  const Reader& r = b.r;
  const bool by_id = v.contains("inlet_vessels") || v.contains("outlet_vessels");
  for (const char* key : {"inlet_blocks", "outlet_blocks"})
    if (by_id && v.contains(key))
      r.fail(path + "." + key,
             "a junction lists its ports either by vessel_id (inlet_vessels, outlet_vessels) or "
             "by name (inlet_blocks, outlet_blocks), not both");
  for (const char* side : by_id ? std::array{"inlet_vessels", "outlet_vessels"}
                                : std::array{"inlet_blocks", "outlet_blocks"}) {
    const json& list = r.member(v, path, side);
    const std::string lpath = path + "." + side;
    if (!list.is_array() || list.empty()) r.fail(lpath, "must be a non-empty array");
    for (std::size_t k = 0; k < list.size(); ++k) {
      const std::string kpath = lpath + "[" + std::to_string(k) + "]";
      const int other = listed_block(b, list[k], kpath, by_id, vessel_by_id);
      if (side[0] == 'i') b.connect(other, self, kpath, self);
      else b.connect(self, other, kpath, self);
    }
  }
}

// valves[i]: {"type", "name", "params": {<parameters>, "upstream_block", "downstream_block"}}.
int read_valve(Builder& b, const json& v, const std::string& path) {
  const Reader& r = b.r;
  if (!v.is_object()) r.fail(path, "must be an object");
  RawBlock blk{r.string(v, path, "type"), r.string(v, path, "name"),    path,
               lpn::Category::kValve,     &r.object(v, path, "params"), path + ".params"};
  b.spec_of(blk.type, path + ".type", lpn::Category::kValve);
  check_name(r, blk.name, path + ".name");
  return b.add_block(std::move(blk));
}

// The valve `self` between its upstream and its downstream block.
void connect_valve(Builder& b, const json& v, const std::string& path, int self) {
  const Reader& r = b.r;
  const std::string ppath = path + ".params";
  const json& params = r.object(v, path, "params");
  int ends[2];
  for (int k = 0; k < 2; ++k) {
    const char* key = k == 0 ? "upstream_block" : "downstream_block";
    const std::string name = r.string(params, ppath, key);
    const auto it = b.by_name.find(name);
    if (it == b.by_name.end()) r.fail(ppath + "." + key, "no block named '" + name + "'");
    ends[k] = it->second;
  }
  b.connect(ends[0], self, ppath + ".upstream_block", self);
  b.connect(self, ends[1], ppath + ".downstream_block", self);
}

// chambers[i]: {"type", "name", "values": {...}, "activation_function": {"type", ...}}.
int read_chamber(Builder& b, const json& v, const std::string& path) {
  const Reader& r = b.r;
  if (!v.is_object()) r.fail(path, "must be an object");
  RawBlock blk{r.string(v, path, "type"), r.string(v, path, "name"),    path,
               lpn::Category::kChamber,   &r.object(v, path, "values"), path + ".values"};
  const lpn::ElementSpec& spec = b.spec_of(blk.type, path + ".type", lpn::Category::kChamber);
  check_name(r, blk.name, path + ".name");
  if (spec.activated) {
    blk.activation = &r.object(v, path, "activation_function");
    blk.activation_path = path + ".activation_function";
    blk.activation_type = r.string(*blk.activation, blk.activation_path, "type");
    if (lpn::find_activation(blk.activation_type) == nullptr)
      r.fail(blk.activation_path + ".type", "unknown activation function type '" +
                                                blk.activation_type +
                                                "' (known: " + lpn::activation_types() + ")");
  }
  return b.add_block(std::move(blk));
}

// closed_loop_blocks[0]: {"closed_loop_type", "outlet_blocks", "cardiac_cycle_period",
// "parameters"}. As svZeroDSolver does, the heart becomes the block "CLH" between two junctions:
// J_heart_inlet, which every closed-loop outlet feeds, and J_heart_outlet, which feeds the
// outlet_blocks; the three follow the file's junctions. Returns the heart's block (the junctions
// are the next two), or −1 without closed_loop_blocks; `period` is the heart's.
int read_closed_loop(Builder& b, const json& blocks, double& period) {
  const Reader& r = b.r;
  for (std::size_t i = 0; i < b.blocks.size() && blocks.empty(); ++i)
    if (b.blocks[i].category == lpn::Category::kClosedLoop)
      r.fail(b.blocks[i].path, describe(b.blocks[i]) + " of type " + b.blocks[i].type +
                                   " returns its flow to a closed-loop heart, but the model has "
                                   "no closed_loop_blocks");
  if (blocks.empty()) return -1;
  if (blocks.size() > 1)
    r.fail("closed_loop_blocks[1]", std::string("a model has at most one ") + kHeartType);
  const std::string path = "closed_loop_blocks[0]";
  const json& v = blocks[0];
  if (!v.is_object()) r.fail(path, "must be an object");
  RawBlock blk{
      r.string(v, path, "closed_loop_type"), kHeartName,          path, lpn::Category::kClosedLoop,
      &r.object(v, path, "parameters"),      path + ".parameters"};
  if (blk.type != kHeartType)
    r.fail(path + ".closed_loop_type",
           "unknown closed-loop block type '" + blk.type + "' (known: " + kHeartType + ")");
  period = r.number(r.member(v, path, "cardiac_cycle_period"), path + ".cardiac_cycle_period");
  if (!(period > 0.0)) r.fail(path + ".cardiac_cycle_period", "must be > 0");
  for (const char* name : {kHeartName, kHeartInlet, kHeartOutlet})
    if (b.by_name.count(name))
      r.fail(b.blocks[static_cast<std::size_t>(b.by_name.at(name))].path,
             std::string("the name '") + name + "' is taken by the closed-loop heart (its block " +
                 kHeartName + " and its junctions " + kHeartInlet + ", " + kHeartOutlet + ")");
  const int heart = b.add_block(std::move(blk));
  for (const char* name : {kHeartInlet, kHeartOutlet})
    b.add_block({"NORMAL_JUNCTION", name, path, lpn::Category::kJunction, nullptr, ""});
  return heart;
}

// The heart's connections in svZeroDSolver's order: J_heart_inlet → CLH, each closed-loop outlet
// → J_heart_inlet (file order), CLH → J_heart_outlet, J_heart_outlet → each outlet block.
void connect_closed_loop(Builder& b, const json& v, int heart) {
  const Reader& r = b.r;
  const std::string path = "closed_loop_blocks[0]";
  const int inlet = heart + 1, outlet = heart + 2;
  b.connect(inlet, heart, path, heart);
  for (std::size_t i = 0; i < b.blocks.size(); ++i)
    if (b.blocks[i].category == lpn::Category::kClosedLoop && listed_as_bc(b.blocks[i]))
      b.connect(static_cast<int>(i), inlet, b.blocks[i].path, inlet);
  b.connect(heart, outlet, path, heart);
  const json& list = r.member(v, path, "outlet_blocks");
  const std::string lpath = path + ".outlet_blocks";
  if (!list.is_array() || list.empty()) r.fail(lpath, "must be a non-empty array");
  for (std::size_t k = 0; k < list.size(); ++k) {
    const std::string kpath = lpath + "[" + std::to_string(k) + "]";
    if (!list[k].is_string()) r.fail(kpath, "must be a block name");
    const auto it = b.by_name.find(list[k].get<std::string>());
    if (it == b.by_name.end()) r.fail(kpath, "no block named '" + list[k].get<std::string>() + "'");
    b.connect(outlet, it->second, kpath, outlet);
  }
}

}  // namespace

LoadedModel load_model(const json& doc, const std::string& file, lpn::ModelOptions options) {
  Reader r(file);
  LoadedModel out;
  out.file = file;
  if (!doc.is_object()) r.fail("", "the top level must be a JSON object");
  check_heart_period(r, doc);
  read_simulation_parameters(r, doc, out);
  Builder b{r, out, {}, {}, {}, {}, {}};

  // Blocks in svZeroDSolver's creation order: vessels, boundary conditions, junctions, valves,
  // chambers; then connections in the peer's node order: vessel BCs, junction ports, valves.
  const json& vessels = array_field(r, doc, "vessels", false);
  const json& bcs = array_field(r, doc, "boundary_conditions", true);
  const json& junctions = array_field(r, doc, "junctions", false);
  const json& valves = array_field(r, doc, "valves", false);
  const json& chambers = array_field(r, doc, "chambers", false);
  const json& closed_loop = array_field(r, doc, "closed_loop_blocks", false);
  const json& coupling = array_field(r, doc, "external_solver_coupling_blocks", false);
  std::map<long long, int> vessel_by_id;
  read_vessels(b, vessels, vessel_by_id);
  read_coupling_blocks(b, coupling);
  read_boundary_conditions(b, bcs);
  auto at = [](const char* list, std::size_t i) {
    return std::string(list) + "[" + std::to_string(i) + "]";
  };
  std::vector<int> junction_blocks, valve_blocks;
  for (std::size_t i = 0; i < junctions.size(); ++i)
    junction_blocks.push_back(read_junction(b, junctions[i], at("junctions", i)));
  double heart_period = -1.0;
  const int heart = read_closed_loop(b, closed_loop, heart_period);
  for (std::size_t i = 0; i < valves.size(); ++i)
    valve_blocks.push_back(read_valve(b, valves[i], at("valves", i)));
  for (std::size_t i = 0; i < chambers.size(); ++i) read_chamber(b, chambers[i], at("chambers", i));
  connect_vessel_ends(b, vessels);
  connect_coupling_blocks(b, coupling);
  for (std::size_t i = 0; i < junctions.size(); ++i)
    connect_junction(b, junctions[i], at("junctions", i), junction_blocks[i], vessel_by_id);
  if (heart >= 0) {
    connect_closed_loop(b, closed_loop[0], heart);
    if (out.settings.cardiac_period == -1.0) {  // else equal (check_heart_period)
      out.settings.cardiac_period = heart_period;
      b.period_source = "closed_loop_blocks[0].cardiac_cycle_period";
    }
  }
  for (std::size_t i = 0; i < valves.size(); ++i)
    connect_valve(b, valves[i], at("valves", i), valve_blocks[i]);
  build_network(b, doc, options);
  out.json = doc;
  return out;
}

namespace {

// The block's value object (created if absent) and its place, or null if there is no such block.
// A chamber's activation parameter lives in its activation_function object, the closed-loop
// heart's parameters in its closed_loop_blocks entry.
json* block_values(json& doc, const std::string& block, const std::string& parameter) {
  if (block == kHeartName && doc.contains("closed_loop_blocks") &&
      doc.at("closed_loop_blocks").is_array())
    for (json& b : doc.at("closed_loop_blocks"))
      if (b.is_object() && string_field(b, "closed_loop_type") == kHeartType)
        return &b["parameters"];
  const std::pair<const char*, const char*> lists[] = {{"boundary_conditions", "bc_name"},
                                                       {"vessels", "vessel_name"},
                                                       {"junctions", "junction_name"},
                                                       {"valves", "name"},
                                                       {"chambers", "name"},
                                                       {"external_solver_coupling_blocks", "name"}};
  const char* values[] = {
      "bc_values", "zero_d_element_values", "junction_values", "params", "values", "values"};
  for (std::size_t k = 0; k < 6; ++k) {
    if (!doc.contains(lists[k].first) || !doc.at(lists[k].first).is_array()) continue;
    for (json& b : doc.at(lists[k].first)) {
      if (string_field(b, lists[k].second) != block) continue;
      const json* a = b.is_object() && b.contains("activation_function")
                          ? &b.at("activation_function")
                          : nullptr;
      if (a != nullptr && a->is_object() && a->contains(parameter))
        return &b["activation_function"];
      return &b[values[k]];
    }
  }
  return nullptr;
}

}  // namespace

void set_block_value(json& doc, const std::string& block, const std::string& parameter, const json& value,
                     const std::string& file) {
  json* values = block_values(doc, block, parameter);
  if (values == nullptr) throw InputError(file, "", "no block named '" + block + "'");
  (*values)[parameter] = value;
}

}  // namespace kessel::io
