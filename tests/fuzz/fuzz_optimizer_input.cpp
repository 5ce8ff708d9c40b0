// libFuzzer target: `kessel optimize` inputs (app::check_optimization_input: the model, y and dy,
// calibration_parameters, the least-squares problem built from them; the optimizer is not run).
#include "app/optimize_command.hpp"
#include "harness.hpp"
#include "io/svzerod_model.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return kessel::fuzz::read_refusing(data, size, ".json", [](const std::string& p) {
    kessel::app::check_optimization_input(kessel::io::read_json_file(p), p);
  });
}
