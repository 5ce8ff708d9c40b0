#pragma once
// SMC checkpoints: the complete smc::SmcState after a completed tempering stage, in a small
// binary file, so that a run killed or stopped at any point resumes bit for bit (smc::resume).
//
// Layout (little-endian, doubles as IEEE-754 bit patterns, so nothing is rounded):
//   "KSLCKPT1" · u32 format version (7) · u64 identity · u32 number of runs · per run the
//   state's fields (with the particles' payloads and eves, and the run's options) · u64 FNV-1a
//   of all preceding bytes.
// Several runs: the states of smc::run_independent's runs, in run order (finished, current and
// not yet started ones alike).
// `identity` is the caller's hash of everything the run depends on (config, model, data): a
// checkpoint with another identity belongs to another run and is not resumed. Written
// atomically (temporary file, flush, rename), so a kill during the write leaves the previous
// checkpoint intact.
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "smc/state.hpp"

namespace kessel::io {

void write_smc_checkpoint(const std::string& path, const std::vector<const smc::SmcState*>& states,
                          std::uint64_t identity);
void write_smc_checkpoint(const std::string& path, const smc::SmcState& state, std::uint64_t identity);

struct SmcCheckpoint {
  std::vector<smc::SmcState> states;  // one per run, at least one
  std::uint64_t identity = 0;
};

// Whether the file at path starts as a kessel SMC checkpoint does (false if absent or shorter).
bool is_smc_checkpoint(const std::string& path);
// Reads a checkpoint; std::nullopt if the file does not exist. A file that exists but is
// truncated, corrupt, of another format version or holds impossible sizes or non-finite values
// throws io::InputError naming the file.
std::optional<SmcCheckpoint> read_smc_checkpoint(const std::string& path);

}  // namespace kessel::io
