#pragma once
// The command-line front end: parses the subcommand and turns every error channel into an
// exit code (0 done, 1 numerical failure, 2 bad input or config, 75 stopped and resumable).

#include <map>
#include <string>
#include <vector>

namespace kessel::app {

inline constexpr int kExitOk = 0;
inline constexpr int kExitNumerical = 1;
inline constexpr int kExitBadInput = 2;
inline constexpr int kExitResumable = 75;

int run_cli(int argc, char** argv);
// What a rank other than 0 runs (dist/distributed.hpp): serves rank 0's likelihood batches, with
// the stop signals installed, and returns the exit code rank 0 ended the job with.
int serve_rank();

// At most this many OpenMP threads (`--threads`, smc.threads): far above any node's cores, far
// below what would exhaust the process limit.
inline constexpr int kMaxThreads = 4096;
// The value of `--threads`: an integer in [0, kMaxThreads] (0 = all cores); else io::InputError
// naming the option.
int parse_threads(const std::string& text);

// A subcommand's arguments after argv[1]: each of `options` ("--threads", ...) takes one value
// and is given at most once; anything else starting with "--" is refused, and at most
// `max_positional` other arguments are taken. io::InputError naming the argument, with `usage`.
struct Arguments {
  std::vector<std::string> positional;
  std::map<std::string, std::string> options;
  std::string option(const std::string& name) const;  // "" when not given
};
Arguments parse_arguments(int argc, char** argv, const std::vector<std::string>& options, std::size_t max_positional,
                          const std::string& usage);

}  // namespace kessel::app
