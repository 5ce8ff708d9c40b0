// Outputs that cannot be written: a missing folder or a path through a file is found before a
// long run starts (exit 2, the system's error named, nothing sampled); a full disk fails the
// atomic writer with the system's error and leaves the previous file intact.
#include <doctest/doctest.h>

#include <sys/mount.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include <nlohmann/json.hpp>

#include "../support/cli.hpp"
#include "io/csv_output.hpp"
#include "io/input_error.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using kessel::test::slurp;

fs::path scratch_dir() {
  return kessel::test::scratch_dir("output_errors_" + std::to_string(::getpid()));
}

std::string problem_of(const std::string& path) {
  try {
    kessel::io::check_writable(path);
  } catch (const kessel::io::InputError& e) {
    return e.what();
  }
  return "writable";
}

}  // namespace

TEST_CASE("outputs: an unwritable place is refused before the run, naming the system's error") {
  const fs::path dir = scratch_dir();
  std::ofstream(dir / "a_file") << "x";
  CHECK(problem_of((dir / "missing" / "out.h5").string()).find("No such file or directory") != std::string::npos);
  CHECK(problem_of((dir / "a_file" / "out.h5").string()).find("Not a directory") != std::string::npos);
  CHECK(problem_of((dir / "out.h5").string()) == "writable");
  CHECK_FALSE(fs::exists(dir / ("out.h5.probe-" + std::to_string(::getpid()))));
  // calibrate: refused at once (no SMC stage printed), exit 2.
  const json cfg = {{"model", kessel::test::case_file("pulsatileFlow_R_RCR.json").string()},
                    {"observations", {{"from_model", true}, {"snr", 100}}},
                    {"smc", {{"particles", 400}, {"seed", 7}}},
                    {"output", (dir / "missing" / "posterior.h5").string()}};
  std::ofstream(dir / "c.json") << cfg.dump();
  const auto r = kessel::test::run_kessel("calibrate " + (dir / "c.json").string(), dir / "missing_out");
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("posterior.h5: cannot create files here: No such file or directory") != std::string::npos);
  CHECK(r.out.find("stage") == std::string::npos);
  json ok = cfg;
  ok["output"] = (dir / "posterior.h5").string();
  std::ofstream(dir / "c.json") << ok.dump();
  const auto through_file = kessel::test::run_kessel("calibrate " + (dir / "c.json").string() + " --checkpoint " +
                                                     (dir / "a_file" / "state.ckpt").string(),
                                                     dir / "through_file");
  CHECK(through_file.exit_code == 2);
  CHECK(through_file.err.find("state.ckpt: cannot create files here: Not a directory") != std::string::npos);
  fs::remove_all(dir);
}

// A full file system (a 64 KiB tmpfs; needs mount rights, as root in CI): the write fails with
// ENOSPC named, the previous version of the file stays, and no temporary file is left.
TEST_CASE("outputs: a full disk keeps the previous file and names the error") {
  const fs::path dir = scratch_dir() / "small";
  fs::create_directories(dir);
  if (mount("tmpfs", dir.c_str(), "tmpfs", 0, "size=64k") != 0) {
    MESSAGE("cannot mount a tmpfs here (not root?): the full-disk case is not exercised");
    return;
  }
  const std::string path = (dir / "state.ckpt").string();
  kessel::io::write_file_atomically(path, std::string(16 * 1024, 'a'));
  try {
    kessel::io::write_file_atomically(path, std::string(256 * 1024, 'b'));
    FAIL("a 256 KiB file fitted in 64 KiB");
  } catch (const kessel::io::InputError& e) {
    CHECK(std::string(e.what()).find("No space left on device") != std::string::npos);
  }
  CHECK(slurp(path) == std::string(16 * 1024, 'a'));
  CHECK_FALSE(fs::exists(path + ".tmp"));
  umount(dir.c_str());
  fs::remove_all(dir.parent_path());
}
