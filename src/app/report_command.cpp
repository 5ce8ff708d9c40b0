#include "app/report_command.hpp"

#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <vector>

#include "app/cli.hpp"
#include "io/input_error.hpp"

extern char** environ;

namespace kessel::app {

namespace fs = std::filesystem;

namespace {

constexpr const char* kUsage = "usage: kessel report POSTERIOR.h5|WORKDIR [--out DIR]";
constexpr const char* kInterpreter = "/usr/bin/python3";
constexpr const char* kPackages = "python3-numpy python3-h5py python3-matplotlib";
// kessel_report's own exit codes (python/kessel_report/__init__.py).
constexpr int kPythonBadInput = 2;
constexpr int kPythonMissingPackage = 3;

std::string interpreter() {
  const char* chosen = std::getenv("KESSEL_REPORT_PYTHON");
  return chosen != nullptr && *chosen != '\0' ? chosen : kInterpreter;
}

// The folder that holds kessel_report/: installed under the executable's prefix, else the
// source tree's (a build tree runs the sources it was built from).
std::string package_dir() {
  std::error_code ec;
  std::vector<fs::path> candidates;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) candidates.push_back(exe.parent_path().parent_path() / "share" / "kessel" / "python");
  candidates.emplace_back(KESSEL_PYTHON_DIR);
  for (const fs::path& dir : candidates)
    if (fs::exists(dir / "kessel_report" / "__main__.py", ec)) return dir.string();
  return {};
}

// kessel's environment with PYTHONPATH = dir alone: nothing on a user's path shadows Debian's
// packages.
std::vector<std::string> child_environment(const std::string& dir) {
  std::vector<std::string> env;
  for (char** e = environ; *e != nullptr; ++e)
    if (std::strncmp(*e, "PYTHONPATH=", 11) != 0) env.emplace_back(*e);
  env.push_back("PYTHONPATH=" + dir);
  return env;
}

std::vector<char*> pointers(std::vector<std::string>& strings) {
  std::vector<char*> p;
  for (auto& s : strings) p.push_back(s.data());
  p.push_back(nullptr);
  return p;
}

// Runs args[0] (no shell, no PATH search) and waits: its exit status, 128 + the signal that
// ended it, or −errno if it could not be started.
int run_child(std::vector<std::string> args, std::vector<std::string> env) {
  std::vector<char*> argv = pointers(args), envp = pointers(env);
  pid_t pid = 0;
  if (const int rc = posix_spawn(&pid, argv[0], nullptr, nullptr, argv.data(), envp.data());
      rc != 0)
    return -rc;
  int status = 0;
  while (waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return -errno;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

std::string default_out(const std::string& input) {
  std::error_code ec;
  if (fs::is_directory(input, ec)) return input;
  const std::string parent = fs::path(input).parent_path().string();
  return parent.empty() ? "." : parent;
}

}  // namespace

ReportOutcome write_report(const std::string& input, const std::string& out_dir) {
  const std::string python = interpreter();
  if (access(python.c_str(), X_OK) != 0)
    return {ReportStatus::kUnavailable,
            python + " not found (the report needs Debian's python3 with " + kPackages + ")"};
  const std::string dir = package_dir();
  if (dir.empty())
    return {ReportStatus::kUnavailable,
            std::string("the kessel_report Python package is not installed (looked in "
                        "<prefix>/share/kessel/python and ") +
                KESSEL_PYTHON_DIR + ")"};
  // -s: no user site-packages (a pip-installed matplotlib of another ABI); -B: no __pycache__
  // written into the source tree or an installed prefix.
  const int rc = run_child({python, "-s", "-B", "-m", "kessel_report", input, "--out", out_dir},
                           child_environment(dir));
  if (rc == 0) return {ReportStatus::kDone, ""};
  if (rc == kPythonMissingPackage) return {ReportStatus::kUnavailable, ""};
  if (rc == kPythonBadInput) return {ReportStatus::kBadInput, ""};
  if (rc < 0)
    return {ReportStatus::kUnavailable, "cannot run " + python + ": " + std::strerror(-rc)};
  return {ReportStatus::kFailed,
          python + " -m kessel_report ended with status " + std::to_string(rc)};
}

std::string report_help() {
  return std::string(kUsage) +
         "\n\n"
         "An HTML report of a posterior file (kessel calibrate's output) or of a kessel pipeline\n"
         "work folder: DIR/report.html, its figures in DIR/report/. It shows the corner plot of "
         "the\n"
         "posterior of θ with the MAP (and the truth, for synthetic data), the posterior "
         "predictive\n"
         "against the data, the SMC stages (ζ, β, ESS, acceptance, evaluations), a summary table "
         "and\n"
         "the resolved config; for a work folder also the high-fidelity mode, the state of every\n"
         "stage, the optimization's errors and both runs' marginals overlaid.\n\n"
         "options:\n"
         "  --out DIR   the folder to write into (default: the posterior file's folder, or "
         "WORKDIR)\n\n"
         "needs: /usr/bin/python3 with Debian's " +
         kPackages +
         "\n"
         "exit codes: 0 done, 1 the report failed, 2 bad input or a requirement missing\n"
         "reference: docs/report.md\n";
}

int report_command(int argc, char** argv) {
  const Arguments args = parse_arguments(argc, argv, {"--out"}, 1, kUsage);
  const std::string input = args.positional.empty() ? "" : args.positional[0], out = args.option("--out");
  if (input.empty()) {
    std::cerr << kUsage << "\n";
    return kExitBadInput;
  }
  std::error_code ec;
  if (!fs::exists(input, ec)) throw io::InputError(input, "", "no such file or folder");
  const ReportOutcome r = write_report(input, out.empty() ? default_out(input) : out);
  if (!r.message.empty()) std::cerr << "kessel: report: " << r.message << "\n";
  switch (r.status) {
    case ReportStatus::kDone:
      return kExitOk;
    case ReportStatus::kUnavailable:
    case ReportStatus::kBadInput:
      return kExitBadInput;
    case ReportStatus::kFailed:
      break;
  }
  return kExitNumerical;
}

}  // namespace kessel::app
