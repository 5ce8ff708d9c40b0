#pragma once
// Timing a solver as a process (kessel or the peer, svZeroDSolver's command-line solver from
// scripts/build_peer.sh) on a model file: the marginal CPU time of a cardiac cycle, so that
// start-up, reading and writing cancel out.
#include <fcntl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace kessel::bench {

namespace fs = std::filesystem;
using nlohmann::json;

// v for a JSON object: null if it is not a number (a failed run).
inline std::string json_number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.5f", v);
  return std::isfinite(v) ? std::string(buf) : std::string("null");
}

inline double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

// Wall and CPU seconds (user + sys) of `argv` run as a child process, stdout and stderr to
// /dev/null (or stdout to `out`); NaN both if it did not exit 0.
struct ChildTimes {
  double wall, cpu;
};
inline ChildTimes child_times(const std::vector<std::string>& argv,
                              const std::string& out = "/dev/null") {
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const auto t0 = std::chrono::steady_clock::now();
  const pid_t pid = fork();
  if (pid == 0) {  // only async-signal-safe calls here
    const int null = open("/dev/null", O_WRONLY);
    const int to = open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (null < 0 || to < 0 || dup2(to, 1) < 0 || dup2(null, 2) < 0) _exit(127);
    execv(args[0], args.data());
    _exit(127);
  }
  int status = 0;
  rusage usage{};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (pid < 0 || wait4(pid, &status, 0, &usage) != pid) return {nan, nan};
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) return {nan, nan};
  auto seconds = [](const timeval& t) { return static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_usec); };
  return {wall, seconds(usage.ru_utime) + seconds(usage.ru_stime)};
}

// CPU seconds (user + sys) of `argv` run as a child process; NaN if it did not exit 0.
inline double child_cpu_seconds(const std::vector<std::string>& argv) {
  return child_times(argv).cpu;
}

// The file's model run for `cycles` cycles, only the last one written.
inline fs::path with_cycles(const fs::path& file, int cycles, const fs::path& dir) {
  json doc = json::parse(std::ifstream(file));
  auto& s = doc["simulation_parameters"];
  s["number_of_cardiac_cycles"] = cycles;
  s["output_all_cycles"] = false;
  s["use_cycle_to_cycle_error"] = false;
  const fs::path out = dir / (file.stem().string() + "_" + std::to_string(cycles) + ".json");
  std::ofstream(out) << doc.dump();
  return out;
}

// (T(2N) − T(N))/N in ms for copies of the file run for N and 2N cycles, only the last cycle
// written, medians of `repeats`; argv(file) gives the command line. NaN if a run failed.
template <class Argv>
double process_ms_per_cycle(const fs::path& file, int n, int repeats, const fs::path& dir, Argv argv) {
  const fs::path a = with_cycles(file, n, dir), b = with_cycles(file, 2 * n, dir);
  std::vector<double> ta, tb;
  for (int r = 0; r < repeats; ++r) {
    ta.push_back(child_cpu_seconds(argv(a)));
    tb.push_back(child_cpu_seconds(argv(b)));
    if (std::isnan(ta.back()) || std::isnan(tb.back())) return std::numeric_limits<double>::quiet_NaN();
  }
  return 1e3 * (median(tb) - median(ta)) / n;
}

}  // namespace kessel::bench
