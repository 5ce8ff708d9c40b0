#include <doctest/doctest.h>

#include <cmath>
#include <string>
#include <vector>

#include "io/csv_output.hpp"
#include "io/svzerod_model.hpp"
#include "lpn/model.hpp"
#include "lpn/simulation.hpp"
#include "lpn/workspace.hpp"

using namespace kessel;

namespace {

const std::string kModel =
    std::string(KESSEL_TEST_DATA) + "/svzerod/vmr/reference/0104_0001_optimal_from_0d.json";

// The file's NORMAL_JUNCTIONs of one inlet and one outlet vessel, counted from the JSON.
int one_to_one_junctions(const nlohmann::json& doc) {
  int n = 0;
  for (const auto& j : doc.at("junctions"))
    n += j.at("junction_type") == "NORMAL_JUNCTION" && j.at("inlet_vessels").size() == 1 &&
         j.at("outlet_vessels").size() == 1;
  return n;
}

io::StateRecorder run(const io::LoadedModel& m) {
  lpn::Workspace ws(*m.model);
  io::StateRecorder states(m.model->num_variables());
  REQUIRE(lpn::simulate(*m.model, m.settings, m.model->default_parameters().data(), ws, states)
              .status == lpn::SolveStatus::kOk);
  return states;
}

}  // namespace

// lpn::ModelOptions: the merged model has 2 unknowns fewer per such junction, answers to every
// name of the unmerged one in the same order, and solves to the same states.
TEST_CASE(
    "model: a one-to-one junction's two nodes share one unknown pair and the solution stays") {
  const nlohmann::json doc = io::read_json_file(kModel);
  io::LoadedModel merged = io::load_model(doc, kModel);
  io::LoadedModel kept = io::load_model(doc, kModel, {.merge_connections = false});
  const int junctions = one_to_one_junctions(doc);
  REQUIRE(junctions == 10);
  CHECK(merged.model->num_variables() == kept.model->num_variables() - 2 * junctions);
  const auto& named = merged.model->named_variables();
  REQUIRE(named.size() == kept.model->variable_names().size());
  for (std::size_t i = 0; i < named.size(); ++i)
    CHECK(named[i].name == kept.model->variable_names()[i]);
  for (int node = 0; node < static_cast<int>(merged.model->node_names().size());
       ++node) {  // names, nodes agree
    CHECK(merged.model->variable_index(merged.model->pressure_name(node)) ==
          merged.model->node_pressure(node));
    CHECK(merged.model->variable_index(merged.model->flow_name(node)) ==
          merged.model->node_flow(node));
  }
  int shared = 0;  // names whose unknown another name has too
  for (const auto& a : named)
    for (const auto& b : named) shared += a.index == b.index && a.name != b.name;
  CHECK(shared == 2 * 2 * junctions);  // P and Q of each junction, under both names

  for (auto* m : {&merged, &kept}) {
    m->settings.number_of_cardiac_cycles = 2;
    m->settings.output_all_cycles = true;
  }
  const io::StateRecorder a = run(merged), b = run(kept);
  REQUIRE(a.size() == b.size());
  double worst = 0.0;
  for (int k = 0; k < a.size(); ++k)
    for (std::size_t i = 0; i < named.size(); ++i) {
      const double x = a.y(k)[named[i].index], y = b.y(k)[i];
      worst = std::max(worst, std::fabs(x - y) / (1.0 + std::fabs(y)));
    }
  CHECK(worst < 1e-10);
}

// An initial condition that gives one node of such a junction a value and not the other keeps
// the two apart (merged, they could not start apart); the other junctions are merged still.
TEST_CASE("model: an initial condition that tells a junction's nodes apart keeps them apart") {
  nlohmann::json doc = io::read_json_file(kModel);
  const io::LoadedModel plain = io::load_model(doc, kModel);
  std::string node;
  for (const auto& j : doc.at("junctions"))
    if (j.at("inlet_vessels").size() == 1 && j.at("outlet_vessels").size() == 1 && node.empty())
      node = j.at("junction_name").get<std::string>();
  REQUIRE(!node.empty());
  int outlet = -1;  // the node from the junction to its outlet vessel
  for (std::size_t i = 0; i < plain.network.node_names.size(); ++i)
    if (plain.network.node_names[i].rfind(node + ":", 0) == 0) outlet = static_cast<int>(i);
  REQUIRE(outlet >= 0);
  doc["initial_condition"] = {{plain.model->pressure_name(outlet), 80.0}};
  const io::LoadedModel apart = io::load_model(doc, kModel);
  CHECK(apart.model->num_variables() == plain.model->num_variables() + 2);
  CHECK(apart.settings.initial_y[static_cast<std::size_t>(
            apart.model->variable_index(apart.model->pressure_name(outlet)))] == 80.0);
  doc["initial_condition"] = {{"pressure_all", 80.0}};  // the same for both: merged
  CHECK(io::load_model(doc, kModel).model->num_variables() == plain.model->num_variables());
}
