// libFuzzer target: measurement CSV files of `kessel calibrate` (io::read_measurements).
#include "harness.hpp"
#include "io/measurements.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return kessel::fuzz::read_refusing(data, size, ".csv", [](const std::string& p) { (void)kessel::io::read_measurements(p); });
}
