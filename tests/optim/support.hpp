#pragma once
// Shared helpers of the optim tests: peer case files (../shared/cases when present, else the
// project's copies in tests/data), forward runs, parameter tables of models.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "io/csv_output.hpp"
#include "io/svzerod_model.hpp"
#include "lpn/simulation.hpp"
#include "lpn/workspace.hpp"

namespace kessel::test {

using nlohmann::json;

inline std::string case_path(const std::string& relative) {
  namespace fs = std::filesystem;
  for (const fs::path& root :
       {fs::path(KESSEL_SHARED_CASES) / "svzerod", fs::path(KESSEL_TEST_DATA) / "svzerod"})
    if (fs::exists(root / relative)) return (root / relative).string();
  FAIL("case file not found: " << relative);
  return "";
}

inline json read_case(const std::string& relative) {
  return io::read_json_file(case_path(relative));
}

inline const char* const kVmrCases[] = {"0104_0001", "0140_2001", "0080_0001"};

// The stored states of a forward run with the model's own file settings.
inline io::StateRecorder simulate(const io::LoadedModel& m) {
  lpn::Workspace ws(*m.model);
  io::StateRecorder states(m.model->num_variables());
  const auto summary =
      lpn::simulate(*m.model, m.settings, m.model->default_parameters().data(), ws, states);
  REQUIRE_MESSAGE(summary.status == lpn::SolveStatus::kOk, summary.message());
  return states;
}

// One parameter kind of every vessel, in file order.
inline std::vector<double> vessel_values(const json& model, const char* key) {
  std::vector<double> out;
  for (const auto& v : model.at("vessels"))
    out.push_back(v.at("zero_d_element_values").at(key).get<double>());
  return out;
}

inline double max_abs(const std::vector<double>& v) {
  double m = 0.0;
  for (double x : v) m = std::max(m, std::fabs(x));
  return m;
}

// Coefficient of determination of x against the reference values.
inline double r_squared(const std::vector<double>& x, const std::vector<double>& ref) {
  double mean = 0.0;
  for (double r : ref) mean += r;
  mean /= static_cast<double>(ref.size());
  double ss_res = 0.0, ss_tot = 0.0;
  for (std::size_t i = 0; i < ref.size(); ++i) {
    ss_res += (x[i] - ref[i]) * (x[i] - ref[i]);
    ss_tot += (ref[i] - mean) * (ref[i] - mean);
  }
  return 1.0 - ss_res / ss_tot;
}

}  // namespace kessel::test
