#include "app/cli.hpp"

#include <cstring>
#include <iostream>
#include <string>

namespace kessel::app {
namespace {

constexpr const char* kUsage = R"(kessel — Bayesian Windkessel calibration engine

usage:
  kessel simulate MODEL.json OUT.csv     forward 0D simulation (svZeroDSolver-compatible)
  kessel --help | --version

exit codes: 0 done, 1 numerical failure, 2 bad input or config, 75 stopped and resumable
)";

}  // namespace

int run_cli(int argc, char** argv) {
  if (argc < 2 || std::strcmp(argv[1], "--help") == 0 || std::strcmp(argv[1], "-h") == 0) {
    std::cout << kUsage;
    return argc < 2 ? kExitBadInput : kExitOk;
  }
  if (std::strcmp(argv[1], "--version") == 0) {
    std::cout << "kessel " << KESSEL_VERSION << "\n";
    return kExitOk;
  }
  std::cerr << "kessel: unknown command '" << argv[1] << "' (see kessel --help)\n";
  return kExitBadInput;
}

}  // namespace kessel::app
