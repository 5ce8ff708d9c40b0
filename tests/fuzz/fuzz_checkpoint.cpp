// libFuzzer target: SMC checkpoints (io::read_smc_checkpoint: sizes, checksums, values).
#include "harness.hpp"
#include "io/smc_checkpoint.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return kessel::fuzz::read_refusing(data, size, ".ckpt", [](const std::string& p) { (void)kessel::io::read_smc_checkpoint(p); });
}
