// ranks_vmr — `kessel calibrate` of 0104_0001 on 1 rank × 2 threads against 2 ranks × 1 thread
// (mpirun), the same config and seed: SMC wall time of each, the posterior bytes compared, and
// what the ranks' queue cost (rank 0's time serving it, per batch and per chunk; the wait for
// the last chunks; each rank's idle share).
//
//   ranks_vmr [--particles N] [--repeats R] [--model FILE] [--mpirun PATH]
//
// N = 10⁴ (the default calibration: 4 runs of N/4, SNR 100, synthetic data from the file,
// seed 1). The two layouts alternate, R times (default 1). Needs a build with MPI.
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "dist/transport.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

struct Layout {
  std::string name;
  int ranks = 1, threads = 2;
  std::vector<double> seconds;  // SMC wall time per repeat
  std::string bytes;
  std::string log;
};

double number_after(const std::string& log, const std::string& pattern, int group = 1) {
  std::smatch m;
  return std::regex_search(log, m, std::regex(pattern)) ? std::stod(m[group]) : -1.0;
}

void run(Layout& l, const fs::path& dir, const std::string& mpirun) {
  const fs::path out = dir / (l.name + ".log");
  fs::remove(dir / "posterior.h5");
  std::string cmd = std::string(KESSEL_BINARY) + " calibrate " + (dir / "calibrate.json").string() + " --threads " +
                    std::to_string(l.threads) + " > " + out.string() + " 2>&1";
  if (l.ranks > 1) cmd = mpirun + " --oversubscribe --allow-run-as-root -n " + std::to_string(l.ranks) + " " + cmd;
  const int status = std::system(cmd.c_str());
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    std::fprintf(stderr, "ranks_vmr: %s failed (%s)\n", cmd.c_str(), out.c_str());
    std::exit(1);
  }
  l.log = slurp(out);
  l.seconds.push_back(number_after(l.log, R"(likelihood evaluations \([0-9]+ failed\), ([0-9.]+) s)"));
  l.bytes = slurp(dir / "posterior.h5");
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  int particles = 10000, repeats = 1;
  std::string model = std::string(KESSEL_EXAMPLES) + "/0104_0001/model.json", mpirun = "mpirun";
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--particles") particles = std::atoi(argv[i + 1]);
    else if (a == "--repeats") repeats = std::atoi(argv[i + 1]);
    else if (a == "--model") model = argv[i + 1];
    else if (a == "--mpirun") mpirun = argv[i + 1];
  }
  if (!kessel::dist::transport::built_with_mpi()) {
    std::fprintf(stderr, "ranks_vmr: this build has no MPI (install libopenmpi-dev and rebuild)\n");
    return 1;
  }
  const fs::path dir = fs::temp_directory_path() / ("kessel_ranks_vmr_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const json cfg = {{"model", fs::absolute(model).string()},
                    {"observations", {{"from_model", true}, {"snr", 100}}},
                    {"smc", {{"particles", particles}, {"seed", 1}}},
                    {"output", "posterior.h5"}};
  std::ofstream(dir / "calibrate.json") << cfg.dump(2);
  Layout one, two;
  one.name = "1x2", one.ranks = 1, one.threads = 2;
  two.name = "2x1", two.ranks = 2, two.threads = 1;
  for (int k = 0; k < repeats; ++k) {
    run(one, dir, mpirun);
    run(two, dir, mpirun);
  }
  const std::string& log = two.log;
  const double batches = number_after(log, R"(ranks: ([0-9]+) batches)");
  const double chunks = number_after(log, R"(batches in [0-9.]+ s, ([0-9]+) chunks)");
  const double service = number_after(log, R"(rank 0 served the queue ([0-9.]+) s)");
  const double tail = number_after(log, R"(waited ([0-9.]+) s for the last chunks)");
  const double idle0 = number_after(log, R"(rank 0 \([^)]*\): [0-9]+ thread\(s\), [0-9]+ evaluations, idle ([0-9]+) %)");
  const double idle1 = number_after(log, R"(rank 1 \([^)]*\): [0-9]+ thread\(s\), [0-9]+ evaluations, idle ([0-9]+) %)");
  const double t1 = median(one.seconds), t2 = median(two.seconds);
  const bool same = one.bytes == two.bytes && !one.bytes.empty();
  std::printf("kessel calibrate of %s, %d particles, %d repeat(s)\n\n", model.c_str(), particles, repeats);
  std::printf("| layout | SMC wall (median) | vs 1 rank × 2 threads | posterior bytes |\n|---|---|---|---|\n");
  std::printf("| 1 rank × 2 threads | %.1f s | 1.000 | — |\n", t1);
  std::printf("| 2 ranks × 1 thread | %.1f s | %.3f | %s |\n\n", t2, t2 / t1, same ? "identical" : "DIFFER");
  std::printf("2 ranks: %.0f batches, %.0f chunks; rank 0 served the queue %.3f s (%.2f ms per batch, %.1f µs per "
              "chunk), waited %.2f s for last chunks (%.1f ms per batch); idle rank 0 %.0f %%, rank 1 %.0f %%\n",
              batches, chunks, service, 1e3 * service / batches, 1e6 * service / chunks, tail, 1e3 * tail / batches,
              idle0, idle1);
  const json out = {{"benchmark", "ranks_vmr"}, {"particles", particles}, {"repeats", repeats},
                    {"seconds_1x2", one.seconds}, {"seconds_2x1", two.seconds}, {"ratio", t2 / t1},
                    {"identical", same}, {"batches", batches}, {"chunks", chunks},
                    {"service_seconds", service}, {"tail_seconds", tail},
                    {"idle_percent", {idle0, idle1}}};
  std::printf("%s\n", out.dump().c_str());
  fs::remove_all(dir);
  return same ? 0 : 1;
}
