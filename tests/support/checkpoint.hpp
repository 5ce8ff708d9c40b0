#pragma once
// Waiting for a background run's SMC checkpoint (tests that interrupt runs).
#include <chrono>
#include <filesystem>
#include <thread>

#include "io/smc_checkpoint.hpp"

namespace kessel::test {

// True once the checkpoint file's first run holds at least `stage` completed stages (polls for
// ≤ 2 min).
inline bool wait_for_checkpoint_file(const std::filesystem::path& file, int stage) {
  for (int k = 0; k < 60000; ++k) {
    try {
      const auto c = io::read_smc_checkpoint(file.string());
      if (c && c->states.front().stage >= stage) return true;
    } catch (const std::exception&) {  // not yet there, or being replaced
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return false;
}

}  // namespace kessel::test
