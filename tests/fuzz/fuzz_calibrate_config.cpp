// libFuzzer target: `kessel calibrate` configs (app::read_calibration_problem: parameters, priors,
// observations, smc settings) against one fixed model document, so that mutations reach the
// config's checks instead of stopping at a model path.
#include "app/calibration_problem.hpp"
#include "harness.hpp"
#include "io/svzerod_model.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const nlohmann::json model = kessel::io::read_json_file(KESSEL_FUZZ_DATA "/pipeline/geometric.json");
  return kessel::fuzz::read_refusing(data, size, ".json", [](const std::string& p) {
    (void)kessel::app::read_calibration_problem(kessel::io::read_json_file(p), p, 1, &model);
  });
}
