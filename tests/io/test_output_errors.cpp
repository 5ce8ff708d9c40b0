// Outputs that cannot be written: a missing folder or a path through a file is found before a
// long run starts (exit 2, the system's error named, nothing sampled); a full disk fails the
// atomic writer with the system's error and leaves the previous file intact.
#include <doctest/doctest.h>

#include <fcntl.h>
#include <sys/mount.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "../support/cli.hpp"
#include "io/csv_output.hpp"
#include "io/hash.hpp"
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

// The names in a folder, sorted.
std::vector<std::string> entries(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// Runs kessel with kill_on_write preloaded: killed half-way through its first write of more
// than `bytes` bytes to a file in folder; returns its exit code (minus the signal).
int killed_while_writing(const std::vector<std::string>& args, const fs::path& log, long bytes,
                         const fs::path& folder) {
  const pid_t pid = kessel::test::start_kessel(args, log, [bytes, folder] {
    setenv("LD_PRELOAD", KESSEL_KILL_ON_WRITE, 1);
    setenv("KESSEL_KILL_ON_WRITE_IN", fs::canonical(folder).c_str(), 1);
    setenv("KESSEL_KILL_ON_WRITE", std::to_string(bytes).c_str(), 1);
    setenv("ASAN_OPTIONS", "verify_asan_link_order=0:detect_leaks=0", 1);  // the sanitizer tree
  });
  return kessel::test::wait_exit(pid);
}

}  // namespace

TEST_CASE("outputs: simulate and optimize killed while writing leave the previous output or none, never a partial file") {
  const fs::path dir = scratch_dir() / "killed";
  fs::create_directories(dir);
  if (const int probe = open(dir.c_str(), O_TMPFILE | O_WRONLY, 0644); probe < 0) {
    MESSAGE("no O_TMPFILE on this file system: the writer falls back to a named temporary file");
    return;
  } else {
    close(probe);
  }
  const std::string model = kessel::test::case_file("pulsatileFlow_R_RCR.json").string();
  const std::string input = kessel::test::case_file("steadyFlow_calibration.json").string();
  const struct {
    std::vector<std::string> args;
    std::string output;
  } runs[] = {{{"simulate", model, (dir / "out.csv").string()}, "out.csv"},
              {{"optimize", input, (dir / "optimized.json").string()}, "optimized.json"}};
  for (const auto& r : runs) {
    INFO(r.output);
    // No previous file: none afterwards. A previous one: it stays as it was.
    CHECK(killed_while_writing(r.args, dir.parent_path() / "killed.log", 1024, dir) == -SIGKILL);
    CHECK(entries(dir).empty());
    std::ofstream(dir / r.output) << "previous";
    CHECK(killed_while_writing(r.args, dir.parent_path() / "killed.log", 1024, dir) == -SIGKILL);
    CHECK(entries(dir) == std::vector<std::string>{r.output});
    CHECK(slurp(dir / r.output) == "previous");
    // The run without the kill writes the file and nothing else.
    CHECK(kessel::test::run_kessel(r.args[0] + " " + r.args[1] + " " + r.args[2], dir.parent_path() / "whole").exit_code == 0);
    CHECK(entries(dir) == std::vector<std::string>{r.output});
    CHECK(slurp(dir / r.output).size() > 1024);
    fs::remove(dir / r.output);
  }
  fs::remove_all(dir.parent_path());
}

// A read-only file system (a tmpfs remounted read-only; as root in CI): the run is refused
// before it starts, the writer names the error, and the previous checkpoint stays.
TEST_CASE("outputs: a read-only folder is refused before the run and keeps the previous checkpoint") {
  const fs::path dir = scratch_dir() / "readonly";
  fs::create_directories(dir);
  if (mount("tmpfs", dir.c_str(), "tmpfs", 0, "size=1m") != 0) {
    MESSAGE("cannot mount a tmpfs here (not root?): the read-only case is not exercised");
    return;
  }
  const std::string ckpt = (dir / "state.ckpt").string();
  kessel::io::write_file_atomically(ckpt, "previous");
  REQUIRE(mount("tmpfs", dir.c_str(), "tmpfs", MS_REMOUNT | MS_RDONLY, "size=1m") == 0);
  try {
    kessel::io::write_file_atomically(ckpt, "new");
    FAIL("wrote into a read-only file system");
  } catch (const kessel::io::InputError& e) {
    CHECK(std::string(e.what()).find("Read-only file system") != std::string::npos);
  }
  const json cfg = {{"model", kessel::test::case_file("pulsatileFlow_R_RCR.json").string()},
                    {"observations", {{"from_model", true}, {"snr", 100}}},
                    {"smc", {{"particles", 400}, {"seed", 7}}},
                    {"output", (dir.parent_path() / "posterior.h5").string()}};
  std::ofstream(dir.parent_path() / "c.json") << cfg.dump();
  const auto r = kessel::test::run_kessel("calibrate " + (dir.parent_path() / "c.json").string() + " --checkpoint " +
                                              (dir / "new.ckpt").string(),
                                          dir.parent_path() / "readonly");
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("Read-only file system") != std::string::npos);
  CHECK(r.out.find("stage") == std::string::npos);
  CHECK(slurp(ckpt) == "previous");
  umount(dir.c_str());
  fs::remove_all(dir.parent_path());
}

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
  CHECK(entries(dir) == std::vector<std::string>{"state.ckpt"});  // no temporary file left
  umount(dir.c_str());
  fs::remove_all(dir.parent_path());
}

// The atomic writers replace what is at the path: a device or FIFO there is refused before the
// run (never turned into a regular file), a symlink is written through, a folder is refused.
TEST_CASE("outputs: a FIFO or folder as the output is refused, a symlink is written through") {
  const fs::path dir = scratch_dir() / "kinds";
  fs::create_directories(dir);
  const std::string model = kessel::test::case_file("steadyFlow_R_R.json").string();
  REQUIRE(mkfifo((dir / "fifo").c_str(), 0644) == 0);
  auto r = kessel::test::run_kessel("simulate " + model + " " + (dir / "fifo").string(), dir.parent_path() / "fifo");
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("fifo: exists and is not a regular file") != std::string::npos);
  CHECK(fs::is_fifo(dir / "fifo"));
  r = kessel::test::run_kessel("simulate " + model + " " + dir.string() + "/", dir.parent_path() / "folder");
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("names a folder, not a file") != std::string::npos);
  std::ofstream(dir / "target.csv") << "old";
  fs::create_symlink(dir / "target.csv", dir / "link.csv");
  r = kessel::test::run_kessel("simulate " + model + " " + (dir / "link.csv").string(), dir.parent_path() / "link");
  CHECK(r.exit_code == 0);
  CHECK(fs::is_symlink(dir / "link.csv"));
  CHECK(slurp(dir / "target.csv").rfind("name,time", 0) == 0);  // the CSV's header, through the link
  fs::remove_all(dir);
}

// calibrate refuses, before sampling, an output that is one of its inputs (here the model, and
// the model under the name of the output's MAP model) or an output of no file name.
TEST_CASE("outputs: calibrate refuses outputs that would overwrite its model, naming output") {
  const fs::path dir = scratch_dir() / "own_inputs";
  fs::create_directories(dir);
  fs::copy_file(kessel::test::case_file("pulsatileFlow_R_RCR.json"), dir / "m.json");
  const std::string model_bytes = slurp(dir / "m.json");
  for (const char* output : {"m.json", "m.h5", "", "."}) {
    INFO(output);
    // m.h5's MAP model is m_map.json; here the model is named so.
    if (std::string(output) == "m.h5") fs::copy_file(dir / "m.json", dir / "m_map.json", fs::copy_options::overwrite_existing);
    const json cfg = {{"model", std::string(output) == "m.h5" ? "m_map.json" : "m.json"},
                      {"observations", {{"from_model", true}, {"snr", 100}}},
                      {"smc", {{"particles", 100}, {"seed", 7}}},
                      {"output", output}};
    std::ofstream(dir / "c.json") << cfg.dump();
    const auto r = kessel::test::run_kessel("calibrate " + (dir / "c.json").string(), dir.parent_path() / "own");
    CHECK(r.exit_code == 2);
    CHECK(r.err.find("c.json: output: ") != std::string::npos);
    CHECK(r.out.find("stage") == std::string::npos);
    CHECK(slurp(dir / "m.json") == model_bytes);
  }
  fs::remove_all(dir);
}

// An input that is a FIFO would block the reader forever, a device such as /dev/zero would never
// end: every reader refuses anything but a regular file, naming it.
TEST_CASE("inputs: a FIFO or a device as an input file is refused, not read") {
  const fs::path dir = scratch_dir() / "inputs";
  fs::create_directories(dir);
  REQUIRE(mkfifo((dir / "model.json").c_str(), 0644) == 0);
  for (const std::string& input : {(dir / "model.json").string(), std::string("/dev/zero")}) {
    INFO(input);
    const auto r = kessel::test::run_kessel("simulate " + input + " " + (dir / "out.csv").string(), dir.parent_path() / "fifo_in");
    CHECK(r.exit_code == 2);
    CHECK(r.err.find(input + ": is not a regular file") != std::string::npos);
  }
  CHECK_THROWS_AS(kessel::io::read_file_bytes("/dev/zero"), kessel::io::InputError);
  fs::remove_all(dir);
}
