#include "dist/launcher.hpp"

#include <algorithm>
#include <cstdlib>

namespace kessel::dist {

namespace {
long number(const char* name) {
  const char* v = std::getenv(name);
  return v != nullptr ? std::atol(v) : -1L;
}
}  // namespace

Launch launched_as() {
  Launch l;
  l.mpi = std::getenv("OMPI_COMM_WORLD_SIZE") != nullptr || std::getenv("PMIX_RANK") != nullptr ||
          std::getenv("PMI_RANK") != nullptr || std::getenv("PMI_SIZE") != nullptr;
  l.processes = std::max({1L, number("OMPI_COMM_WORLD_SIZE"), number("PMI_SIZE"), number("SLURM_STEP_NUM_TASKS")});
  l.index = std::max({0L, number("OMPI_COMM_WORLD_RANK"), number("PMI_RANK"), number("PMIX_RANK"), number("SLURM_PROCID")});
  if (l.index > 0) l.processes = std::max(l.processes, l.index + 1);
  return l;
}

}  // namespace kessel::dist
