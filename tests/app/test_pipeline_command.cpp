// `kessel pipeline`'s high-fidelity mode "command" and its work-folder lock: the command runs with
// /dev/null as stdin, default signal actions and an empty signal mask, in a process group of its
// own, without kessel's descriptors; a stop, and kessel's death by SIGKILL, end that whole group
// (SIGKILL after kill_grace_seconds); results are used only from a command that exited 0 and
// left valid ones; quoted placeholders and bad grace periods are refused; of two simultaneous
// first runs on one new folder exactly one proceeds, with flock and with the exclusive-file lock
// that replaces it where flock fails.
#include <doctest/doctest.h>

#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <utility>

#include <nlohmann/json.hpp>

#include "../support/cli.hpp"
#include "../support/pipeline.hpp"
#include "app/command_template.hpp"
#include "io/input_error.hpp"

namespace {

using namespace kessel::test;
using nlohmann::json;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

fs::path command_config(const fs::path& dir, const std::string& command, double grace = 1.0) {
  return write_config(dir, {{"high_fidelity", {{"mode", "command"}, {"model", nullptr}, {"command", command},
                                               {"kill_grace_seconds", grace}}}});
}

std::vector<std::string> pipeline_args(const fs::path& config, const fs::path& work) {
  return {"pipeline", config.string(), "--workdir", work.string(), "--threads", "2"};
}

// The pid that the command's shell wrote to file ($$: also its process group's id), or 0.
pid_t wait_for_pid_file(const fs::path& file) {
  if (!wait_until([&] { return slurp(file).find('\n') != std::string::npos; }, 60)) return 0;
  return static_cast<pid_t>(std::stol(slurp(file)));
}

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

std::vector<std::string> lines_of(const fs::path& file) {
  std::istringstream in(slurp(file));
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// The pipelines started while it lives write no report (the interpreter is missing: a note), which
// would take seconds of Python and is tested elsewhere.
struct NoReport {
  NoReport() { setenv("KESSEL_REPORT_PYTHON", "/nonexistent/python3", 1); }
  ~NoReport() { unsetenv("KESSEL_REPORT_PYTHON"); }
};

// kessel with flock() failing (ENOLCK), as on a file system without locks.
void without_flock() {
  setenv("LD_PRELOAD", KESSEL_FLOCK_ENOLCK, 1);
  setenv("ASAN_OPTIONS", "verify_asan_link_order=0", 1);  // the sanitizer tree: a preload before its runtime
}

}  // namespace

TEST_CASE("pipeline command mode: /dev/null as stdin, default signals, an empty mask, its own group, no kessel descriptor") {
  const fs::path dir = scratch_dir("command_environment"), work = dir / "work", info = dir / "info";
  // The signal state as the shell passes it on: grep's own (the shell blocks signals while it waits).
  const std::string cmd = "{ readlink /proc/self/fd/0; if read -r line; then echo data; else echo eof; fi; echo $$; "
                          "cut -d' ' -f5 /proc/$$/stat; grep -E '^Sig(Blk|Ign):' /proc/self/status; ls -l /proc/$$/fd; } > " +
                          info.string() + "; exit 3";
  // kessel itself starts with SIGHUP and SIGQUIT ignored and SIGUSR2 and SIGALRM blocked.
  const auto odd_signals = [] {
    signal(SIGHUP, SIG_IGN);
    signal(SIGQUIT, SIG_IGN);
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGUSR2);
    sigaddset(&set, SIGALRM);
    sigprocmask(SIG_BLOCK, &set, nullptr);
  };
  ChildGuard child{start_kessel(pipeline_args(command_config(dir, cmd), work), dir / "run.log", odd_signals)};
  CHECK(wait_exit(std::exchange(child.pid, 0)) == 1);
  INFO(slurp(dir / "run.log"));
  CHECK(slurp(dir / "run.log").find("high_fidelity.command failed (status 3)") != std::string::npos);
  const std::vector<std::string> lines = lines_of(info);
  REQUIRE(lines.size() > 6);
  CHECK(lines[0] == "/dev/null");
  CHECK(lines[1] == "eof");
  CHECK(lines[3] == lines[2]);  // the shell leads a group of its own
  CHECK(std::stol(lines[3]) != getpgrp());  // not kessel's (= this test's) group
  CHECK(lines[4] == "SigBlk:\t0000000000000000");
  CHECK(lines[5] == "SigIgn:\t0000000000000000");
  CHECK(slurp(info).find("kessel-pipeline.lock") == std::string::npos);  // the descriptors (ls -l)
  CHECK(slurp(info).find("log.txt") == std::string::npos);
}

TEST_CASE("pipeline command mode: a stop ends the command's whole group, SIGKILL after the grace period, exit 75") {
  const fs::path dir = scratch_dir("command_stop"), work = dir / "work", pid_file = dir / "pid";
  // The shell and both of its children ignore SIGTERM: only the SIGKILL after 1 s ends them. The
  // partial results.json that the command leaves must not survive it.
  const std::string cmd = "trap '' TERM; sleep 1000 & printf '{\"y\": {\"p\": [1,' > {results}; echo $$ > " +
                          pid_file.string() + "; sleep 1000";
  const fs::path config = command_config(dir, cmd, 1.0);
  ChildGuard child{start_pipeline(config, work)};
  const pid_t group = wait_for_pid_file(pid_file);
  REQUIRE(group > 0);
  REQUIRE(wait_until([&] { return live_group_members(group).size() >= 3; }, 10));  // sh, 2 × sleep
  const auto t0 = Clock::now();
  kill(child.pid, SIGTERM);
  CHECK(wait_exit(std::exchange(child.pid, 0)) == 75);
  const double took = seconds_since(t0);
  CHECK(took > 0.9);  // SIGTERM alone did not end them
  CHECK(took < 1.0 + 5.0);
  CHECK(live_group_members(group).empty());
  const fs::path hf = work / "2-high-fidelity";
  INFO(slurp(dir / "background.log"));
  CHECK(slurp(dir / "background.log").find("stopped by signal 15 while high_fidelity.command ran") != std::string::npos);
  CHECK(slurp(hf / "command.log").find("SIGKILL sent to the command's process group") != std::string::npos);
  CHECK_FALSE(fs::exists(hf / "results.json"));
  CHECK(slurp(hf / "results.discarded.json") == "{\"y\": {\"p\": [1,");
}

TEST_CASE("pipeline command mode: SIGKILL of kessel ends the command's group, and its partial results are not used") {
  const fs::path dir = scratch_dir("command_sigkill"), work = dir / "work", hf = work / "2-high-fidelity";
  const NoReport no_report;
  for (const std::string trap : {"", "trap '' TERM; "}) {  // SIGTERM obeyed, then SIGTERM ignored
    INFO("command: ", trap, "...");
    const fs::path pid_file = dir / ("pid" + std::to_string(trap.size()));
    const std::string cmd = trap + "sleep 1000 & printf '{\"y\": {' > {results}; echo $$ > " + pid_file.string() +
                            "; sleep 1000";
    ChildGuard child{start_pipeline(command_config(dir, cmd, 1.0), work)};
    const pid_t group = wait_for_pid_file(pid_file);
    REQUIRE(group > 0);
    REQUIRE(wait_until([&] { return live_group_members(group).size() >= 3; }, 10));
    char state = 0;
    long keeper = 0, pgrp = 0;  // the shell's parent: the keeper, which holds the lock until the group is gone
    REQUIRE(proc_stat(group, state, keeper, pgrp));
    kill(child.pid, SIGKILL);
    CHECK(wait_exit(std::exchange(child.pid, 0)) == -SIGKILL);
    if (!trap.empty()) CHECK_FALSE(live_group_members(group).empty());  // the grace period runs
    CHECK(wait_until([&] { return live_group_members(group).empty(); }, trap.empty() ? 3.0 : 1.0 + 3.0));
    CHECK(wait_until([&] { return !process_running(static_cast<pid_t>(keeper)); }, 3.0));
    CHECK(slurp(hf / "results.json") == "{\"y\": {");  // kessel was gone: nothing moved it
  }
  // The rerun sets the partial file aside before the command runs (the command checks).
  const fs::path prepared = dir / "prepared.json";
  std::ofstream(prepared) << results_for_request(work).dump();
  const CommandResult r = pipeline(command_config(dir, "test ! -e {results} && cp " + prepared.string() + " {results}"),
                                   work, "rerun");
  INFO(r.out, r.err);
  CHECK(r.exit_code == 0);
  CHECK(r.err.find("was not left by a finished high_fidelity.command for this request") != std::string::npos);
  CHECK(slurp(hf / "results.discarded.json") == "{\"y\": {");
  CHECK(fs::exists(work / "4-smc-optimized/posterior.h5"));
}

TEST_CASE("pipeline command mode: results are used only from a command that exited 0 and left valid ones") {
  const fs::path dir = scratch_dir("command_results"), work = dir / "work", hf = work / "2-high-fidelity";
  const NoReport no_report;
  REQUIRE(pipeline(command_config(dir, "exit 3"), work, "first").exit_code == 1);
  const fs::path prepared = dir / "prepared.json";
  const std::string good = results_for_request(work).dump();
  std::ofstream(prepared) << good;
  // Valid results for this request, there before a failing command: not used.
  std::ofstream(hf / "results.json") << good;
  CommandResult r = pipeline(command_config(dir, "exit 3"), work, "before");
  CHECK(r.exit_code == 1);
  CHECK(r.err.find("was not left by a finished high_fidelity.command") != std::string::npos);
  CHECK_FALSE(fs::exists(hf / "results.json"));
  CHECK(slurp(hf / "results.discarded.json") == good);
  CHECK_FALSE(fs::exists(work / "3-optimization/optimized_model.json"));
  // Results written by a command that then fails: not used.
  r = pipeline(command_config(dir, "cp " + prepared.string() + " {results}; exit 4"), work, "fails");
  CHECK(r.exit_code == 1);
  CHECK(r.err.find("failed (status 4)") != std::string::npos);
  CHECK(r.err.find("moved to results.discarded.json, unused") != std::string::npos);
  CHECK_FALSE(fs::exists(hf / "results.json"));
  // Exit 0 with results of the wrong shape: refused naming the file; the next run runs the command again.
  r = pipeline(command_config(dir, "printf '{\"y\": 1}' > {results}"), work, "shape");
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("results.json: y: missing") != std::string::npos);
  r = pipeline(command_config(dir, "cp " + prepared.string() + " {results}"), work, "good");
  INFO(r.out, r.err);
  CHECK(r.exit_code == 0);
  CHECK(r.out.find("[2-high-fidelity] running") != std::string::npos);
  CHECK(fs::exists(work / "4-smc-optimized/posterior.h5"));
  // Accepted results answer the request: another command is not run, another grace changes nothing.
  r = pipeline(command_config(dir, "exit 9"), work, "accepted");
  CHECK(r.exit_code == 0);
  CHECK(r.out.find("answers this request: the command is not run again") != std::string::npos);
  r = pipeline(command_config(dir, "exit 9", 7.5), work, "grace");
  CHECK(r.exit_code == 0);
  CHECK(r.out.find("[2-high-fidelity] unchanged, skipped") != std::string::npos);
}

TEST_CASE("pipeline config: quoted placeholders and bad kill_grace_seconds are refused with exit 2") {
  const fs::path dir = scratch_dir("command_config"), work = dir / "work";
  const auto hf = [](const std::string& command, const json& grace) {
    return json{{"high_fidelity", {{"mode", "command"}, {"model", nullptr}, {"command", command}, {"kill_grace_seconds", grace}}}};
  };
  const struct {
    json changes;
    std::string message;
  } cases[] = {
      {hf("cp out.json '{results}'", 1), "high_fidelity.command: {results} stands inside '...'"},
      {hf("run_3d \"{rcrt}\" out", 1), "high_fidelity.command: {rcrt} stands inside \"...\""},
      {hf("cat \"$(ls {dir})\"", 1), "high_fidelity.command: {dir} stands inside \"...\""},
      {hf("cp x \\{results}", 1), "high_fidelity.command: {results} stands after a backslash"},
      {hf("true", -1), "high_fidelity.kill_grace_seconds: must be a number of seconds from 0 to 3600, got -1"},
      {hf("true", 1e9), "high_fidelity.kill_grace_seconds: must be a number of seconds from 0 to 3600"},
      {hf("true", "30"), "high_fidelity.kill_grace_seconds: must be a number of seconds from 0 to 3600, got \"30\""},
      {hf("true", true), "high_fidelity.kill_grace_seconds: must be a number"},
      {{{"high_fidelity", {{"kill_grace_seconds", 5}}}}, "high_fidelity.kill_grace_seconds: not used with mode \"surrogate\""},
  };
  for (const auto& c : cases) {
    const CommandResult r = pipeline(write_config(dir, c.changes), work, "bad");
    INFO(c.message, " | ", r.err);
    CHECK(r.exit_code == 2);
    CHECK(r.err.find("pipeline.json: " + c.message) != std::string::npos);
    CHECK_FALSE(fs::exists(work));
  }
  for (const char* fine : {"awk '{print $1}' {rcrt} > {results}", "echo \"it's\" {results}", "x={dir}/sub; run $x",
                           "run {map_model} # writes '{results}'", "cp \"a b\" {results}", "cp $(cat {dir}/list) {results}", "echo ${HOME} {results}",
                           "f() { run {rcrt}; }; f > {results}", "run {map_model} # not {resluts}"}) {
    INFO(fine);
    CHECK_NOTHROW(kessel::app::check_command_template(fine, "f", "high_fidelity.command"));
  }
  CHECK_THROWS_AS(kessel::app::check_command_template("echo 'a' '{dir}'", "f", "c"), kessel::io::InputError);
  // A mistyped placeholder would reach the shell as a literal word: refused, naming it.
  try {
    kessel::app::check_command_template("run {map_modle} > {results}", "f", "high_fidelity.command");
    FAIL("a mistyped placeholder was accepted");
  } catch (const kessel::io::InputError& e) {
    CHECK(std::string(e.what()).find("high_fidelity.command: {map_modle} is not a placeholder") != std::string::npos);
  }
}

TEST_CASE("pipeline command template: each path reaches the shell as one word, spaces and quotes included") {
  const fs::path dir = scratch_dir("command_quoting") / "it's a \"dir\" $HOME";
  fs::create_directories(dir);
  const std::string cmd = kessel::app::expand_command("printf '%s\\n' {results} {rcrt} {dir} > {dir}/out.txt", dir);
  REQUIRE(std::system(cmd.c_str()) == 0);
  CHECK(slurp(dir / "out.txt") == (dir / "results.json").string() + "\n" + (dir / "rcrt.dat").string() + "\n" +
                                      dir.string() + "\n");
}

namespace {

// Two kessel pipelines on one new folder, released at once from one pipe; true if exactly one
// proceeds (reaches its first stage) and the other is refused, naming the lock.
bool exactly_one_proceeds(const fs::path& config, const fs::path& work, const fs::path& lock,
                          void (*environment)(), const std::string& tag) {
  int gate[2];
  REQUIRE(pipe(gate) == 0);
  const auto wait_at_gate = [&] {
    close(gate[1]);
    char c;
    if (read(gate[0], &c, 1) < 0) _exit(97);
    close(gate[0]);
    if (environment) environment();
  };
  const fs::path logs[2] = {work.string() + "-a.log", work.string() + "-b.log"};
  ChildGuard runs[2] = {{start_kessel(pipeline_args(config, work), logs[0], wait_at_gate)},
                        {start_kessel(pipeline_args(config, work), logs[1], wait_at_gate)}};
  close(gate[0]);
  close(gate[1]);  // both go
  std::optional<int> codes[2];
  const auto one_ended = [&] {
    for (int k = 0; k < 2; ++k)
      if (!codes[k] && (codes[k] = poll_exit(runs[k].pid))) runs[k].pid = 0;
    return codes[0] || codes[1];
  };
  REQUIRE(wait_until(one_ended, 60));
  const int loser = codes[0] ? 0 : 1, winner = 1 - loser;
  const bool refused = codes[loser] == 2 &&
                       slurp(logs[loser]).find("another kessel pipeline holds " + lock.string()) != std::string::npos;
  const bool proceeded = wait_until([&] { return slurp(logs[winner]).find("[1-smc-geometric] SMC") != std::string::npos; }, 60);
  INFO(tag, " winner: ", slurp(logs[winner]), " loser: ", slurp(logs[loser]));
  CHECK(refused);
  CHECK(proceeded);
  CHECK((codes[winner] == std::nullopt || codes[winner] == 0));
  return refused && proceeded;
}

}  // namespace

TEST_CASE("pipeline lock: of two simultaneous first runs on one new folder exactly one proceeds, 20 of 20") {
  const fs::path dir = scratch_dir("lock_race");
  const fs::path config = write_config(dir);
  for (const bool flock_works : {true, false}) {
    int proceeded = 0;
    for (int trial = 0; trial < 20; ++trial) {
      const fs::path work = dir / ("work" + std::to_string(flock_works) + "-" + std::to_string(trial));
      const fs::path lock = work / (flock_works ? "kessel-pipeline.lock" : "kessel-pipeline.lock.holder");
      proceeded += exactly_one_proceeds(config, work, lock, flock_works ? nullptr : without_flock,
                                        "trial " + std::to_string(trial));
    }
    INFO("flock works: ", flock_works);
    CHECK(proceeded == 20);
  }
}

TEST_CASE("pipeline lock: where flock fails, an exclusive lock file, and a stale one of this host is taken over") {
  const fs::path dir = scratch_dir("lock_fallback"), work = dir / "work", holder = work / "kessel-pipeline.lock.holder";
  const fs::path config = write_config(dir, {{"high_fidelity", {{"mode", "external"}, {"model", nullptr}}}});
  char host[256] = {};
  REQUIRE(gethostname(host, sizeof host - 1) == 0);
  const pid_t gone = fork();  // a pid that is not running
  if (gone == 0) _exit(0);
  REQUIRE(wait_exit(gone) == 0);
  fs::create_directories(work);
  std::ofstream(holder) << "pid " << gone << " host " << host << "\n";  // left by a killed run
  const auto run = [&](const std::string& tag) {
    ChildGuard child{start_kessel(pipeline_args(config, work), dir / (tag + ".log"), without_flock)};
    return wait_exit(std::exchange(child.pid, 0));
  };
  CHECK(run("stale") == 75);  // waits for the external results after stage 1
  INFO(slurp(dir / "stale.log"));
  CHECK(slurp(dir / "stale.log").find("refuses flock on " + (work / "kessel-pipeline.lock").string() +
                                      " (No locks available)") != std::string::npos);
  CHECK_FALSE(fs::exists(holder));  // removed at the end of the run
  // One that names another host is never judged stale.
  std::ofstream(holder) << "pid " << gone << " host elsewhere.invalid\n";
  CHECK(run("elsewhere") == 2);
  CHECK(slurp(dir / "elsewhere.log").find("another kessel pipeline holds " + holder.string() + " (pid " +
                                          std::to_string(gone) + " host elsewhere.invalid)") != std::string::npos);
  CHECK(fs::exists(holder));
}
