// libFuzzer target: `kessel pipeline` configs (app::read_pipeline_config: both runs' calibrate
// configs, high_fidelity, optimization). The config lands next to copies of the test network's
// geometric.json and surrogate.json (in this process's own folder), which the corpus's configs name.
#include <filesystem>

#include "app/pipeline_config.hpp"
#include "harness.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const bool models = [] {
    namespace fs = std::filesystem;
    for (const char* name : {"geometric.json", "surrogate.json"})
      fs::copy_file(fs::path(KESSEL_FUZZ_DATA "/pipeline") / name, kessel::fuzz::input_folder() / name,
                    fs::copy_options::overwrite_existing);
    return true;
  }();
  (void)models;
  return kessel::fuzz::read_refusing(data, size, ".json",
                                     [](const std::string& p) { (void)kessel::app::read_pipeline_config(p, 1); });
}
