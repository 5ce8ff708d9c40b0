#pragma once
// The command-line front end: parses the subcommand and turns every error channel into an
// exit code (0 done, 1 numerical failure, 2 bad input or config, 75 stopped and resumable).

namespace kessel::app {

inline constexpr int kExitOk = 0;
inline constexpr int kExitNumerical = 1;
inline constexpr int kExitBadInput = 2;
inline constexpr int kExitResumable = 75;

int run_cli(int argc, char** argv);

}  // namespace kessel::app
