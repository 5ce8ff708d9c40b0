#include "io/memory_limit.hpp"

#include "io/input_error.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <string>

namespace kessel::io {

namespace {

// A limit file's value in bytes, or 0 if absent, "max" or unreadable.
double limit_in(const std::string& file) {
  std::ifstream in(file);
  std::string text;
  if (!(in >> text) || text.empty() || text.find_first_not_of("0123456789") != std::string::npos) return 0.0;
  return std::stod(text);
}

// The address space this process has mapped (/proc/self/statm), in bytes.
double mapped_bytes() {
  std::ifstream in("/proc/self/statm");
  double pages = 0.0;
  in >> pages;
  return pages * static_cast<double>(sysconf(_SC_PAGE_SIZE));
}

// What is left of the least limit of this process's control groups (0: none found).
double cgroup_limit() {
  std::ifstream in("/proc/self/cgroup");
  std::string line;
  double least = 0.0;
  auto take = [&](double v) { least = v > 0.0 && (least == 0.0 || v < least) ? v : least; };
  while (std::getline(in, line)) {
    const auto a = line.find(':'), b = line.find(':', a + 1);
    if (a == std::string::npos || b == std::string::npos) continue;
    const std::string controllers = line.substr(a + 1, b - a - 1), path = line.substr(b + 1);
    auto left = [&](const std::string& dir, const char* limit, const char* usage) {
      const double l = limit_in(dir + limit);
      if (l > 0.0) take(std::max(l - limit_in(dir + usage), 1.0));
    };
    if (controllers.empty()) {  // v2
      left("/sys/fs/cgroup" + path, "/memory.max", "/memory.current");
      left("/sys/fs/cgroup/unified" + path, "/memory.max", "/memory.current");
    } else if (controllers == "memory") {  // v1
      left("/sys/fs/cgroup/memory" + path, "/memory.limit_in_bytes", "/memory.usage_in_bytes");
    }
  }
  return least;
}

}  // namespace

double usable_memory_bytes() {
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
  double bytes = pages > 0 && page > 0 ? static_cast<double>(pages) * static_cast<double>(page) : 0.0;
  if (bytes == 0.0) return 0.0;
  rlimit as{};
  if (getrlimit(RLIMIT_AS, &as) == 0 && as.rlim_cur != RLIM_INFINITY)
    bytes = std::min(bytes, std::max(static_cast<double>(as.rlim_cur) - mapped_bytes(), 1.0));
  if (const double cg = cgroup_limit(); cg > 0.0) bytes = std::min(bytes, cg);
  return bytes;
}

void require_memory(double bytes, const std::string& file, const std::string& path, const std::string& what) {
  const double memory = usable_memory_bytes();
  if (memory <= 0.0 || bytes <= kMemoryShare * memory) return;
  char msg[160];
  std::snprintf(msg, sizeof msg, " would take about %.1f GiB, more than %.0f %% of the %.1f GiB this process may use",
                bytes / (1 << 30), 100 * kMemoryShare, memory / (1 << 30));
  throw InputError(file, path, what + msg);
}

}  // namespace kessel::io
