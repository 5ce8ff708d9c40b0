// Benchmark of `kessel optimize` (0D model optimization from high-fidelity data): the
// three VMR calibrator inputs (0104_0001, 0140_2001, 0080_0001), each optimized R times
// in-process; prints a table of medians and the deviation from the peer's reference answer,
// then, as the last line, one JSON object.
//   optimize   optimize_document() on the parsed input (model build, data, LM, output JSON)
//   end-to-end read + parse the file, optimize, serialize the output (what the command does
//              minus process start-up and the final write)
// The peer's calibrator takes 0.46 s, 1.65 s and 59.6 s on these (cases/README.md); targets
// ≤ 30 ms, ≤ 100 ms and ≤ 1 s.
//
//   optimize_vmr [--repeats R] [--case NAME]
//   (default: every case, at least 5 runs each, more while a case took < 2 s in total)
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "app/optimize_command.hpp"
#include "io/svzerod_model.hpp"

namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

std::string case_file(const std::string& relative) {
  for (const std::string& root : {std::string(KESSEL_SHARED_CASES) + "/svzerod/",
                                  std::string(KESSEL_TEST_DATA) + "/svzerod/"})
    if (std::filesystem::exists(root + relative)) return root + relative;
  std::fprintf(stderr, "optimize_vmr: %s not found\n", relative.c_str());
  std::exit(2);
}

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Worst deviation from the reference: R and L relative (absolute 1e-9 where the reference is
// ~0), C and S relative to the largest reference value of their kind.
double deviation(const json& out, const json& ref) {
  double worst = 0.0;
  double cmax = 0.0, smax = 0.0;
  for (const auto& v : ref["vessels"]) {
    cmax = std::max(cmax, std::fabs(v["zero_d_element_values"]["C"].get<double>()));
    smax =
        std::max(smax, std::fabs(v["zero_d_element_values"]["stenosis_coefficient"].get<double>()));
  }
  for (std::size_t i = 0; i < ref["vessels"].size(); ++i) {
    const json& a = out["vessels"][i]["zero_d_element_values"];
    const json& b = ref["vessels"][i]["zero_d_element_values"];
    for (const char* k : {"R_poiseuille", "L"}) {
      const double x = a[k].get<double>(), y = b[k].get<double>();
      worst = std::max(worst, std::fabs(x - y) / std::max(std::fabs(y), 1e-3));
    }
    worst = std::max(worst, std::fabs(a["C"].get<double>() - b["C"].get<double>()) / cmax);
    worst = std::max(worst, std::fabs(a["stenosis_coefficient"].get<double>() -
                                      b["stenosis_coefficient"].get<double>()) /
                                smax);
  }
  return worst;
}

}  // namespace

int main(int argc, char** argv) {
  int repeats = 0;
  std::string only;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--repeats") == 0 && i + 1 < argc)
      repeats = std::atoi(argv[++i]);
    else if (std::strcmp(argv[i], "--case") == 0 && i + 1 < argc)
      only = argv[++i];
    else {
      std::fprintf(stderr, "usage: optimize_vmr [--repeats R] [--case NAME]\n");
      return 2;
    }
  }
  struct Row {
    std::string name;
    double target_ms, optimize_ms, end_to_end_ms, parse_ms, deviation;
    int iterations, parameters, runs;
    std::string termination;
  };
  std::vector<Row> rows;
  const std::vector<std::pair<std::string, double>> cases = {
      {"0104_0001", 30.0}, {"0140_2001", 100.0}, {"0080_0001", 1000.0}};
  for (const auto& [name, target] : cases) {
    if (!only.empty() && name != only) continue;
    const std::string input = case_file("vmr/input/" + name + "_calibrate_from_0d.json");
    const json ref =
        kessel::io::read_json_file(case_file("vmr/reference/" + name + "_optimal_from_0d.json"));
    std::vector<double> t_opt, t_e2e, t_parse;
    Row row{name, target, 0, 0, 0, 0, 0, 0, 0, ""};
    const auto start = Clock::now();
    for (int r = 0; repeats > 0 ? r < repeats : (r < 5 || (seconds_since(start) < 2.0 && r < 51));
         ++r) {
      auto t0 = Clock::now();
      const json doc = kessel::io::read_json_file(input);
      t_parse.push_back(seconds_since(t0));
      auto t1 = Clock::now();
      const auto outcome = kessel::app::optimize_document(doc, input);
      t_opt.push_back(seconds_since(t1));
      const std::string text = outcome.output.dump(4);
      t_e2e.push_back(seconds_since(t0));
      if (!outcome.summary.usable()) {
        std::fprintf(stderr, "optimize_vmr: %s: %s\n", name.c_str(),
                     outcome.summary.brief_report().c_str());
        return 1;
      }
      row.deviation = deviation(outcome.output, ref);
      row.iterations = outcome.summary.iterations;
      row.parameters = outcome.summary.parameters;
      row.termination = kessel::optim::to_string(outcome.summary.termination);
      row.runs = r + 1;
    }
    row.optimize_ms = 1e3 * median(t_opt);
    row.end_to_end_ms = 1e3 * median(t_e2e);
    row.parse_ms = 1e3 * median(t_parse);
    rows.push_back(row);
  }
  std::printf("%-10s %6s %6s %11s %9s %13s %9s %10s %12s  %s\n", "case", "params", "iters",
              "optimize_ms", "parse_ms", "end2end_ms", "target_ms", "runs", "max_dev_ref",
              "termination");
  for (const auto& r : rows)
    std::printf("%-10s %6d %6d %11.2f %9.2f %13.2f %9.0f %10d %12.2e  %s\n", r.name.c_str(),
                r.parameters, r.iterations, r.optimize_ms, r.parse_ms, r.end_to_end_ms, r.target_ms,
                r.runs, r.deviation, r.termination.c_str());
  json j = json::object();
  j["benchmark"] = "optimize_vmr";
  for (const auto& r : rows)
    j[r.name] = {{"optimize_ms", std::round(r.optimize_ms * 100) / 100},
                 {"end_to_end_ms", std::round(r.end_to_end_ms * 100) / 100},
                 {"target_ms", r.target_ms},
                 {"iterations", r.iterations},
                 {"max_deviation_from_reference", r.deviation},
                 {"runs", r.runs}};
  std::printf("%s\n", j.dump().c_str());
  return 0;
}
