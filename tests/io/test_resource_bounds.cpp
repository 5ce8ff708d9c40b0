// Resource bounds of a model file: step counts that would overflow or run for days, Newton
// iteration caps, and a stored output larger than the machine's memory are refused before any
// allocation or time step, as exit 2 naming the JSON path.
#include <doctest/doctest.h>

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "../support/cli.hpp"
#include "io/input_error.hpp"
#include "io/svzerod_model.hpp"

namespace {

using nlohmann::json;
namespace fs = std::filesystem;
using kessel::test::slurp;

json small_model() {
  return json::parse(R"({
    "simulation_parameters": {"number_of_cardiac_cycles": 2, "number_of_time_pts_per_cardiac_cycle": 11},
    "boundary_conditions": [
      {"bc_name": "INFLOW", "bc_type": "FLOW", "bc_values": {"Q": [5.0, 7.0, 5.0], "t": [0.0, 0.5, 1.0]}},
      {"bc_name": "OUT", "bc_type": "RCR", "bc_values": {"Rp": 100.0, "C": 1e-4, "Rd": 1000.0, "Pd": 0.0}}
    ],
    "vessels": [{"vessel_id": 0, "vessel_name": "V0", "boundary_conditions": {"inlet": "INFLOW", "outlet": "OUT"},
                 "zero_d_element_type": "BloodVessel", "zero_d_element_values": {"R_poiseuille": 10.0}}]
  })");
}

// `kessel simulate` on doc: exit code and stderr; the output file must not appear.
int simulate(const json& doc, const std::string& stem, std::string& err) {
  const fs::path dir = fs::temp_directory_path() / ("kessel_test_bounds_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path in = dir / (stem + ".json"), out = dir / (stem + ".csv"), log = dir / (stem + ".err");
  std::ofstream(in) << doc.dump();
  const std::string cmd = std::string(KESSEL_BINARY) + " simulate " + in.string() + " " + out.string() + " 2> " +
                          log.string() + " > /dev/null";
  const int status = std::system(cmd.c_str());
  err = slurp(log);
  const int code = WEXITSTATUS(status);
  if (code != 0) CHECK_FALSE(fs::exists(out));
  return code;
}

}  // namespace

TEST_CASE("resource bounds: time steps, Newton iterations and the stored output") {
  std::string err;
  json m = small_model();
  m["simulation_parameters"]["number_of_cardiac_cycles"] = 1000000000;  // 1e10 steps: int overflow
  m["simulation_parameters"]["number_of_time_pts_per_cardiac_cycle"] = 11;
  CHECK(simulate(m, "steps", err) == 2);
  CHECK(err.find("simulation_parameters.number_of_cardiac_cycles: 1000000000 cycles of 11 points make 10000000001 "
                 "time steps; at most 1e9") != std::string::npos);
  m = small_model();
  m["simulation_parameters"]["number_of_time_pts_per_cardiac_cycle"] = 1e10;
  CHECK(simulate(m, "points", err) == 2);
  CHECK(err.find("number_of_time_pts_per_cardiac_cycle: must be an integer <= 1e9") != std::string::npos);
  m = small_model();
  m["simulation_parameters"]["maximum_nonlinear_iterations"] = 100000;
  CHECK(simulate(m, "newton", err) == 2);
  CHECK(err.find("maximum_nonlinear_iterations: must be at most 1000") != std::string::npos);
  // 1e9 stored times of 5 variables, about 380 GB: refused from the estimate, not run.
  m = small_model();
  m["simulation_parameters"]["number_of_cardiac_cycles"] = 1000000;
  m["simulation_parameters"]["number_of_time_pts_per_cardiac_cycle"] = 1000;
  m["simulation_parameters"]["output_all_cycles"] = true;
  CHECK(simulate(m, "output", err) == 2);
  CHECK(err.find("simulation_parameters.output_all_cycles: the output of") != std::string::npos);
  CHECK(err.find("GiB, more than 75 % of the ") != std::string::npos);
  CHECK(err.find("GiB this process may use") != std::string::npos);
  // Within the bounds the same model runs.
  m = small_model();
  m["simulation_parameters"]["maximum_nonlinear_iterations"] = 1000;
  CHECK(simulate(m, "fine", err) == 0);
}

// A model file of 2·10^7 numbers (40 MB, under the 256 MiB cap) read by a kessel whose address
// space is limited to 600 MB (`ulimit -v`): the DOM would need about 1 GB, so the parse stops
// where its estimate passes 3/4 of what is left, with exit 2 naming the path reached — instead
// of std::bad_alloc, which nlohmann's destructors turn into an abort. Without the limit the
// same file is read. (The sanitizer tree reserves terabytes of shadow memory: not run there.)
TEST_CASE("resource bounds: a JSON document larger than the memory left is refused while parsing, not aborted") {
#if defined(__SANITIZE_ADDRESS__)
  MESSAGE("address-space limits and AddressSanitizer do not mix: not exercised in this tree");
#else
  const fs::path dir = kessel::test::scratch_dir("json_memory");
  std::string text = kessel::test::slurp(kessel::test::case_file("pulsatileFlow_R_RCR.json"));
  text.resize(text.rfind('}'));
  text += ", \"_padding\": [1";
  for (int k = 1; k < 20000000; ++k) text += ",1";
  text += "]}";
  std::ofstream(dir / "big.json") << text;
  const auto limited = [&](const std::string& tag, long bytes) {
    const pid_t pid = kessel::test::start_kessel({"simulate", (dir / "big.json").string(), (dir / "out.csv").string()},
                                                 dir / (tag + ".log"), [bytes] {
                                                   const rlimit as{static_cast<rlim_t>(bytes), static_cast<rlim_t>(bytes)};
                                                   if (bytes > 0) setrlimit(RLIMIT_AS, &as);
                                                 });
    return kessel::test::wait_exit(pid);
  };
  CHECK(limited("limited", 600L << 20) == 2);
  const std::string log = kessel::test::slurp(dir / "limited.log");
  INFO(log);
  CHECK(log.find("big.json: _padding[") != std::string::npos);
  CHECK(log.find("this process may use") != std::string::npos);
  CHECK(limited("free", 0) == 0);
  fs::remove_all(dir);
#endif
}
