#pragma once
// The memory this process may still take: the least of the machine's physical memory, what is
// left of its address-space limit (RLIMIT_AS, `ulimit -v`, less what it has mapped) and of its
// control group's limit (cgroup v2 memory.max or v1 memory.limit_in_bytes, less the group's
// usage: what a batch scheduler such as SLURM grants a job). A run whose estimated
// memory exceeds kMemoryShare of it is refused before it allocates (exit 2, naming the key).
#include <string>

namespace kessel::io {

inline constexpr double kMemoryShare = 0.75;

// In bytes; 0 if not even the physical memory is known.
double usable_memory_bytes();

// Refuses a run whose estimate exceeds kMemoryShare of usable_memory_bytes(): throws
// InputError(file, path, "<what> would take about X GiB, more than 75 % of the Y GiB this process
// may use").
void require_memory(double bytes, const std::string& file, const std::string& path, const std::string& what);

}  // namespace kessel::io
