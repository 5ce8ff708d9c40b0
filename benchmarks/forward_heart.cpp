// Forward-solver speed on svZeroDSolver's heart cases (the `heart` list of the peer cases'
// manifest) against the peer, per cardiac cycle:
//  - kessel in-process: thread CPU time of lpn::simulate at the file's settings, no output;
//  - kessel and the peer as processes: the marginal CPU time of a cycle (user + sys of the child),
//    (T(2N) − T(N))/N for copies of the file run for N and 2N cycles with only the last cycle
//    written, so reading the file, the start and the output cancel out.
// The peer is svZeroDSolver's command-line solver (scripts/build_peer.sh). Cases kessel refuses
// are listed with its message. Last output line: one JSON object with the figures.
//   build/benchmarks/forward_heart [--peer PATH] [--repeats R] [--cycles N]
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "io/input_error.hpp"
#include "io/svzerod_model.hpp"
#include "lpn/simulation.hpp"
#include "lpn/workspace.hpp"

#include "peer_process.hpp"
#include "timing.hpp"

namespace {

using namespace kessel;
namespace fs = std::filesystem;
using nlohmann::json;

class NullObserver final : public lpn::StateObserver {
 public:
  void record(double, const double*, const double*) override {}
};

fs::path cases_dir() {
  const fs::path shared = fs::path(KESSEL_SHARED_CASES) / "svzerod";
  return fs::exists(shared / "manifest.json") ? shared : fs::path(KESSEL_TEST_DATA) / "svzerod";
}

struct Row {
  std::string name, refused;
  int unknowns = 0, steps_per_cycle = 0;
  double in_process_ms = 0.0, kessel_ms = 0.0, peer_ms = std::numeric_limits<double>::quiet_NaN();
  double newton_per_step = 0.0, lu_per_step = 0.0, updates_per_step = 0.0;
};

Row measure(const fs::path& file, const std::string& peer, int repeats, int n_min, const fs::path& dir) {
  Row row;
  row.name = file.stem().string();
  io::LoadedModel m;
  try {
    m = io::load_model_file(file.string());
  } catch (const io::InputError& e) {
    row.refused = e.what();
  }
  auto peer_argv = [&](const fs::path& f) {
    return std::vector<std::string>{peer, f.string(), (dir / "peer.csv").string()};
  };
  if (!row.refused.empty()) {
    if (!peer.empty()) row.peer_ms = bench::process_ms_per_cycle(file, n_min, repeats, dir, peer_argv);
    return row;
  }
  row.unknowns = m.model->num_variables();
  row.steps_per_cycle = m.settings.number_of_time_pts_per_cardiac_cycle - 1;
  std::vector<double> cpu;
  for (int r = 0; r < repeats; ++r) {
    lpn::Workspace ws(*m.model);
    NullObserver none;
    const double c0 = bench::thread_cpu_seconds();
    const auto summary = lpn::simulate(*m.model, m.settings, m.model->default_parameters().data(), ws, none);
    if (summary.status != lpn::SolveStatus::kOk) {
      row.refused = "fails: " + summary.message();
      return row;
    }
    cpu.push_back((bench::thread_cpu_seconds() - c0) / summary.cycles);
    const auto steps = static_cast<double>(ws.counters.steps);
    row.newton_per_step = static_cast<double>(ws.counters.newton_iterations) / steps;
    row.lu_per_step = static_cast<double>(ws.counters.factorizations) / steps;
    row.updates_per_step = static_cast<double>(ws.counters.updates) / steps;
  }
  row.in_process_ms = 1e3 * bench::median(cpu);
  // Enough cycles that kessel's N of them take ≥ 0.25 s, well above the spread of a process's
  // start-up and output (measured: 20 cycles of the smallest cases gave marginals off by 10×).
  const int n = std::max(n_min, static_cast<int>(std::ceil(250.0 / row.in_process_ms)));
  row.kessel_ms = bench::process_ms_per_cycle(file, n, repeats, dir, [&](const fs::path& f) {
    return std::vector<std::string>{KESSEL_BINARY, "simulate", f.string(), (dir / "kessel.csv").string()};
  });
  if (!peer.empty()) row.peer_ms = bench::process_ms_per_cycle(file, n, repeats, dir, peer_argv);
  return row;
}

void print(const std::vector<Row>& rows, const std::string& peer) {
  std::printf("%-42s %8s %9s %9s %7s %7s %12s %12s %12s %8s\n", "case", "unknowns", "steps/cyc",
              "newton/st", "LU/st", "upd/st", "in-process", "kessel proc", "peer proc", "peer/k");
  for (const Row& r : rows) {
    if (!r.refused.empty()) {
      std::printf("%-42s kessel: %s", r.name.c_str(), r.refused.c_str());
      if (!std::isnan(r.peer_ms)) std::printf(" (peer %.3f ms per cycle)", r.peer_ms);
      std::printf("\n");
      continue;
    }
    std::printf("%-42s %8d %9d %9.2f %7.2f %7.2f %12.4f %12.4f %12.4f %8.1f%s\n", r.name.c_str(),
                r.unknowns, r.steps_per_cycle, r.newton_per_step, r.lu_per_step, r.updates_per_step,
                r.in_process_ms, r.kessel_ms, r.peer_ms, r.peer_ms / r.kessel_ms,
                std::isnan(r.peer_ms) ? "  (the peer failed)" : "");
  }
  std::printf("ms per cardiac cycle (CPU); peer: %s\n{", peer.empty() ? "not given (--peer PATH)" : peer.c_str());
  bool first = true;
  for (const Row& r : rows) {
    if (!r.refused.empty()) continue;
    std::printf("%s\"%s\": {\"in_process_ms\": %.5f, \"kessel_ms\": %s, \"peer_ms\": %s}", first ? "" : ", ",
                r.name.c_str(), r.in_process_ms, bench::json_number(r.kessel_ms).c_str(),
                bench::json_number(r.peer_ms).c_str());
    first = false;
  }
  std::printf("}\n");
}

}  // namespace

int main(int argc, char** argv) {
  int repeats = 5, n = 20;
  std::string peer = fs::exists("build/peer/svzerodsolver") ? "build/peer/svzerodsolver" : "";
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string key = argv[i];
    if (key == "--repeats") repeats = std::stoi(argv[i + 1]);
    else if (key == "--cycles") n = std::stoi(argv[i + 1]);
    else if (key == "--peer") peer = argv[i + 1];
    else {
      std::fprintf(stderr, "usage: forward_heart [--peer PATH] [--repeats R] [--cycles N]\n");
      return 2;
    }
  }
  if (!peer.empty()) peer = fs::absolute(peer).string();
  const fs::path dir = fs::temp_directory_path() / ("forward_heart." + std::to_string(getpid()));
  fs::create_directories(dir);
  const json manifest = json::parse(std::ifstream(cases_dir() / "manifest.json"));
  std::vector<Row> rows;
  for (const auto& c : manifest.at("heart"))
    rows.push_back(measure(cases_dir() / c.at("input").get<std::string>(), peer, repeats, n, dir));
  fs::remove_all(dir);
  print(rows, peer);
  return 0;
}
