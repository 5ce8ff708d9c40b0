#pragma once
// Reader of svZeroDSolver input files (the peer's JSON format, unchanged): validates every
// field, resolves the cardiac period, orders blocks and nodes exactly as the peer does (so
// variable names and CSV rows match), and builds an immutable lpn::Model.
#include <memory>
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "lpn/model.hpp"
#include "lpn/simulation.hpp"

namespace kessel::io {

struct OutputOptions {
  bool variable_based = false;
  bool mean_only = false;
  bool derivative = false;
};

struct LoadedModel {
  std::string file;
  nlohmann::json json;  // the parsed input, kept for writing derived models
  lpn::NetworkDescription network;
  std::unique_ptr<lpn::Model> model;
  lpn::SimulationSettings settings;
  OutputOptions output;
  std::vector<std::string> warnings;  // accepted but suspicious input (e.g. negative stenosis)
  std::vector<int> vessel_blocks;     // element indices of the vessel-based CSV's blocks, in order
};

// Parses a file; throws InputError naming file, JSON path and problem.
LoadedModel load_model_file(const std::string& path, lpn::ModelOptions options = {});
// Same from an already parsed document; `file` is used in messages.
LoadedModel load_model(const nlohmann::json& doc, const std::string& file,
                       lpn::ModelOptions options = {});
// Parses JSON text from a file with a clear error (shared by every config reader). Refuses, as
// InputError naming the file and JSON path, a file over kMaxJsonBytes (before reading it) and
// arrays or objects nested deeper than kMaxJsonDepth anywhere in the document (while parsing:
// the parser keeps no recursion, and nothing deeper ever reaches the recursive DOM code).
nlohmann::json read_json_file(const std::string& path);
// The same for JSON text already in memory (e.g. a file kessel wrote); `name` names it in errors.
nlohmann::json parse_json_text(const std::string& text, const std::string& name);
inline constexpr std::size_t kMaxJsonDepth = 200;            // svZeroDSolver files nest ≤ 5 deep
inline constexpr std::uintmax_t kMaxJsonBytes = 256u << 20;  // 256 MiB: a DOM of a few GiB

// Sets one element parameter of the block named `block` in a model document, where
// svZeroDSolver keeps it: bc_values (boundary conditions), zero_d_element_values (vessels),
// junction_values (junctions; `value` is then the whole list, one entry per outlet or port).
// `file` names the document in the InputError thrown when it has no such block.
void set_block_value(nlohmann::json& doc, const std::string& block, const std::string& parameter,
                     const nlohmann::json& value, const std::string& file);

// A number for messages: the shortest of %.15g / %.17g that reads back as v.
std::string format_number(double v);

}  // namespace kessel::io
