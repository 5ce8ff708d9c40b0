// libFuzzer target: svZeroDSolver model files (io::load_model_file: JSON, blocks, topology).
#include "harness.hpp"
#include "io/svzerod_model.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return kessel::fuzz::read_refusing(data, size, ".json", [](const std::string& p) { (void)kessel::io::load_model_file(p); });
}
