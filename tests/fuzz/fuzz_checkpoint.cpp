// libFuzzer target: SMC checkpoints (io::read_smc_checkpoint: sizes, values, runs). The input's
// last 8 bytes are replaced by the checksum of the rest, so that mutations reach the body's
// parser instead of stopping at the checksum.
#include <cstring>
#include <string>

#include "harness.hpp"
#include "io/hash.hpp"
#include "io/smc_checkpoint.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::string bytes(reinterpret_cast<const char*>(data), size);
  if (bytes.size() >= 16) {
    const std::uint64_t sum = kessel::io::fnv1a(std::string_view(bytes).substr(0, bytes.size() - 8));
    std::memcpy(bytes.data() + bytes.size() - 8, &sum, 8);
  }
  return kessel::fuzz::read_refusing(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size(), ".ckpt",
                                     [](const std::string& p) { (void)kessel::io::read_smc_checkpoint(p); });
}
