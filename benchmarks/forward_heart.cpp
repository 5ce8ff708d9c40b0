// Forward-solver speed on svZeroDSolver's heart cases (the `heart` list of the peer cases'
// manifest) against the peer, per cardiac cycle:
//  - kessel in-process: thread CPU time of lpn::simulate at the file's settings, no output;
//  - kessel and the peer as processes: the marginal CPU time of a cycle (user + sys of the child),
//    (T(2N) − T(N))/N for copies of the file run for N and 2N cycles with only the last cycle
//    written, so reading the file, the start and the output cancel out.
// The peer is svZeroDSolver's command-line solver (scripts/build_peer.sh). Cases kessel refuses
// are listed with its message. Last output line: one JSON object with the figures.
//   build/benchmarks/forward_heart [--peer PATH] [--repeats R] [--cycles N]
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "io/input_error.hpp"
#include "io/svzerod_model.hpp"
#include "lpn/simulation.hpp"
#include "lpn/workspace.hpp"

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

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

// CPU seconds (user + sys) of `argv` run as a child process, stdout and stderr to /dev/null;
// negative if it did not exit 0.
double child_cpu_seconds(const std::vector<std::string>& argv) {
  const pid_t pid = fork();
  if (pid == 0) {
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    if (std::freopen("/dev/null", "w", stdout) == nullptr || std::freopen("/dev/null", "w", stderr) == nullptr)
      _exit(127);
    execv(args[0], args.data());
    _exit(127);
  }
  int status = 0;
  rusage usage{};
  if (pid < 0 || wait4(pid, &status, 0, &usage) != pid) return -1.0;
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) return -1.0;
  auto seconds = [](const timeval& t) { return static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_usec); };
  return seconds(usage.ru_utime) + seconds(usage.ru_stime);
}

// The file's model run for `cycles` cycles, only the last one written.
fs::path with_cycles(const fs::path& file, int cycles, const fs::path& dir) {
  json doc = json::parse(std::ifstream(file));
  auto& s = doc["simulation_parameters"];
  s["number_of_cardiac_cycles"] = cycles;
  s["output_all_cycles"] = false;
  s["use_cycle_to_cycle_error"] = false;
  const fs::path out = dir / (file.stem().string() + "_" + std::to_string(cycles) + ".json");
  std::ofstream(out) << doc.dump();
  return out;
}

// Marginal CPU ms per cycle of a solver process: run(file) must give the argv.
template <class Argv>
double process_ms_per_cycle(const fs::path& file, int n, int repeats, const fs::path& dir, Argv argv) {
  const fs::path a = with_cycles(file, n, dir), b = with_cycles(file, 2 * n, dir);
  std::vector<double> ta, tb;
  for (int r = 0; r < repeats; ++r) {
    ta.push_back(child_cpu_seconds(argv(a)));
    tb.push_back(child_cpu_seconds(argv(b)));
    if (ta.back() < 0.0 || tb.back() < 0.0) return -1.0;
  }
  return 1e3 * (median(tb) - median(ta)) / n;
}

struct Row {
  std::string name, refused;
  int unknowns = 0, steps_per_cycle = 0;
  double in_process_ms = 0.0, kessel_ms = 0.0, peer_ms = -1.0;
  double newton_per_step = 0.0, lu_per_step = 0.0;
};

Row measure(const fs::path& file, const std::string& peer, int repeats, int n, const fs::path& dir) {
  Row row;
  row.name = file.stem().string();
  io::LoadedModel m;
  try {
    m = io::load_model_file(file.string());
  } catch (const io::InputError& e) {
    row.refused = e.what();
  }
  if (!peer.empty())
    row.peer_ms = process_ms_per_cycle(file, n, repeats, dir, [&](const fs::path& f) {
      return std::vector<std::string>{peer, f.string(), (dir / "peer.csv").string()};
    });
  if (!row.refused.empty()) return row;
  row.unknowns = m.model->num_variables();
  row.steps_per_cycle = m.settings.number_of_time_pts_per_cardiac_cycle - 1;
  std::vector<double> cpu;
  for (int r = 0; r < repeats; ++r) {
    lpn::Workspace ws(*m.model);
    NullObserver none;
    const double c0 = bench::thread_cpu_seconds();
    const auto summary = lpn::simulate(*m.model, m.settings, m.model->default_parameters().data(), ws, none);
    cpu.push_back((bench::thread_cpu_seconds() - c0) / summary.cycles);
    if (summary.status != lpn::SolveStatus::kOk) std::fprintf(stderr, "%s: %s\n", row.name.c_str(), summary.message().c_str());
    const auto steps = static_cast<double>(ws.counters.steps);
    row.newton_per_step = static_cast<double>(ws.counters.newton_iterations) / steps;
    row.lu_per_step = static_cast<double>(ws.counters.factorizations) / steps;
  }
  row.in_process_ms = 1e3 * median(cpu);
  row.kessel_ms = process_ms_per_cycle(file, n, repeats, dir, [&](const fs::path& f) {
    return std::vector<std::string>{KESSEL_BINARY, "simulate", f.string(), (dir / "kessel.csv").string()};
  });
  return row;
}

void print(const std::vector<Row>& rows, const std::string& peer) {
  std::printf("%-42s %8s %9s %9s %7s %12s %12s %12s %8s\n", "case", "unknowns", "steps/cyc", "newton/st", "LU/st",
              "in-process", "kessel proc", "peer proc", "peer/k");
  for (const Row& r : rows) {
    if (!r.refused.empty()) {
      std::printf("%-42s refused: %s", r.name.c_str(), r.refused.c_str());
      if (r.peer_ms >= 0.0) std::printf(" (peer %.3f ms per cycle)", r.peer_ms);
      std::printf("\n");
      continue;
    }
    std::printf("%-42s %8d %9d %9.2f %7.2f %12.4f %12.4f %12.4f %8.1f\n", r.name.c_str(), r.unknowns,
                r.steps_per_cycle, r.newton_per_step, r.lu_per_step, r.in_process_ms, r.kessel_ms, r.peer_ms, r.peer_ms > 0.0 ? r.peer_ms / r.kessel_ms : 0.0);
  }
  std::printf("ms per cardiac cycle (CPU); peer: %s\n{", peer.empty() ? "not given (--peer PATH)" : peer.c_str());
  bool first = true;
  for (const Row& r : rows) {
    if (!r.refused.empty()) continue;
    std::printf("%s\"%s\": {\"in_process_ms\": %.5f, \"kessel_ms\": %.5f, \"peer_ms\": %.5f}", first ? "" : ", ",
                r.name.c_str(), r.in_process_ms, r.kessel_ms, r.peer_ms);
    first = false;
  }
  std::printf("}\n");
}

}  // namespace

int main(int argc, char** argv) {
  int repeats = 5, n = 60;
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
