#pragma once
// SMC checkpoints: the complete smc::SmcState after a completed tempering stage, in a small
// binary file, so that a run killed or stopped at any point resumes bit for bit (smc::resume).
//
// Layout (little-endian, doubles as IEEE-754 bit patterns, so nothing is rounded):
//   "KSLCKPT1" · u32 format version (5) · u64 identity · the state's fields (with the particles'
//   payloads and the run's options) · u64 FNV-1a of all preceding bytes.
// `identity` is the caller's hash of everything the run depends on (config, model, data): a
// checkpoint with another identity belongs to another run and is not resumed. Written
// atomically (temporary file, flush, rename), so a kill during the write leaves the previous
// checkpoint intact.
#include <cstdint>
#include <optional>
#include <string>

#include "smc/state.hpp"

namespace kessel::io {

void write_smc_checkpoint(const std::string& path, const smc::SmcState& state,
                          std::uint64_t identity);

struct SmcCheckpoint {
  smc::SmcState state;
  std::uint64_t identity = 0;
};

// Reads a checkpoint; std::nullopt if the file does not exist. A file that exists but is
// truncated, corrupt or of another format version throws io::InputError naming the file.
std::optional<SmcCheckpoint> read_smc_checkpoint(const std::string& path);

}  // namespace kessel::io
