#pragma once
// Shared by the tests that drive the kessel binary: test data paths, scratch folders, running a
// command and reading its output.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace kessel::test {

namespace fs = std::filesystem;

// The peer cases' svzerod folder: ../shared/cases when present, else the project's own copies.
inline fs::path cases_root() {
  const fs::path shared = fs::path(KESSEL_SHARED_CASES) / "svzerod";
  if (fs::exists(shared / "manifest.json")) return shared;
  return fs::path(KESSEL_TEST_DATA) / "svzerod";
}

// One file of the peer cases, from ../shared/cases when it has it, else the project's copy.
inline fs::path case_file(const std::string& rel) {
  const fs::path shared = fs::path(KESSEL_SHARED_CASES) / "svzerod" / rel;
  return fs::exists(shared) ? shared : fs::path(KESSEL_TEST_DATA) / "svzerod" / rel;
}

inline fs::path test_data(const std::string& rel) { return fs::path(KESSEL_TEST_DATA) / rel; }

// An empty folder under the temporary directory (removed first if it exists).
inline fs::path scratch_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("kessel_test_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

inline std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

struct CommandResult {
  int exit_code = -1;  // -1 if it did not exit normally
  std::string out, err;
};

// Runs `kessel ARGS` with stdout and stderr captured in files next to `log_stem`.
// Whether a temporary file of an atomic writer (FILE.tmp…) is left next to file.
inline bool temporary_left(const fs::path& file) {
  std::error_code ec;
  const std::string prefix = file.filename().string() + ".tmp";
  for (const auto& e : fs::directory_iterator(file.parent_path(), ec))
    if (e.path().filename().string().rfind(prefix, 0) == 0) return true;
  return false;
}

inline CommandResult run_kessel(const std::string& args, const fs::path& log_stem) {
  const std::string out = log_stem.string() + ".stdout", err = log_stem.string() + ".stderr";
  const std::string cmd = std::string(KESSEL_BINARY) + " " + args + " > " + out + " 2> " + err;
  const int status = std::system(cmd.c_str());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, slurp(out), slurp(err)};
}

// Starts `kessel ARGS...` without waiting (stdout and stderr appended to log); returns its pid.
// in_child, if given, runs in the child just before the exec (signal settings, a start gate).
inline pid_t start_kessel(const std::vector<std::string>& args, const fs::path& log,
                          const std::function<void()>& in_child = {}) {
  const pid_t pid = fork();
  if (pid == 0) {
    if (!std::freopen(log.c_str(), "a", stdout) || !std::freopen(log.c_str(), "a", stderr)) _exit(99);
    if (in_child) in_child();
    std::vector<char*> argv{const_cast<char*>(KESSEL_BINARY)};
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(KESSEL_BINARY, argv.data());
    _exit(98);
  }
  return pid;
}

// Kills a background child that a failed assertion left running (and reaps it).
struct ChildGuard {
  pid_t pid = 0;
  ~ChildGuard() {
    if (pid > 0) {
      kill(pid, SIGKILL);
      waitpid(pid, nullptr, 0);
    }
  }
};

// The exit code of a child, or minus the signal that ended it.
inline int wait_exit(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
}

// As wait_exit, or std::nullopt if the child is still running.
inline std::optional<int> poll_exit(pid_t pid) {
  int status = 0;
  if (waitpid(pid, &status, WNOHANG) != pid) return std::nullopt;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
}

// Polls pred every 10 ms until it holds or `seconds` have passed; returns its last value.
inline bool wait_until(const std::function<bool()>& pred, double seconds) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!pred()) {
    if (std::chrono::steady_clock::now() > end) return pred();
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return true;
}

// Fields 3 to 5 of /proc/PID/stat (state, ppid, pgrp), or false if the process is gone.
inline bool proc_stat(pid_t pid, char& state, long& ppid, long& pgrp) {
  const std::string stat = slurp(fs::path("/proc") / std::to_string(pid) / "stat");  // pid (comm) state ...
  const std::size_t close = stat.rfind(')');
  if (close == std::string::npos) return false;
  std::istringstream rest(stat.substr(close + 1));
  return static_cast<bool>(rest >> state >> ppid >> pgrp);
}

// True while pid runs (a zombie has ended).
inline bool process_running(pid_t pid) {
  char state = 0;
  long ppid = 0, pgrp = 0;
  return proc_stat(pid, state, ppid, pgrp) && state != 'Z' && state != 'X';
}

// The processes of process group pgid that are still running (zombies not counted), from /proc.
inline std::vector<pid_t> live_group_members(pid_t pgid) {
  std::vector<pid_t> members;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator("/proc", ec)) {
    const std::string name = entry.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    const auto pid = static_cast<pid_t>(std::stol(name));
    char state = 0;
    long ppid = 0, pgrp = 0;
    if (proc_stat(pid, state, ppid, pgrp) && pgrp == pgid && state != 'Z' && state != 'X') members.push_back(pid);
  }
  return members;
}

}  // namespace kessel::test
