// libFuzzer target: high-fidelity results files (app::validate_results: y and dy, variable name ->
// samples), as the pipeline reads them from a 3D job.
#include "app/high_fidelity.hpp"
#include "harness.hpp"
#include "io/svzerod_model.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return kessel::fuzz::read_refusing(data, size, ".json", [](const std::string& p) {
    kessel::app::validate_results(kessel::io::read_json_file(p), p);
  });
}
