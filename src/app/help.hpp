#pragma once
// Per-command help (`kessel COMMAND --help`): usage, options, the keys of the command's config
// — taken from the parsers' own key lists, so the help cannot drift from what is accepted — and
// where the reference is.
#include <cstddef>
#include <set>
#include <string>

namespace kessel::app {

// True if an argument after the command is --help or -h.
bool wants_help(int argc, char** argv);

// "  label       before a, b, c after", the keys wrapped in their column.
std::string key_line(const std::string& label, const std::set<std::string>& keys,
                     const std::string& before = "", const std::string& after = "");

// The keys of parameters and observations (a `kessel calibrate` config, and `kessel pipeline`'s).
std::string problem_keys_help();
// Every section of a `kessel calibrate` config.
std::string calibrate_keys_help();

inline constexpr const char* kExitCodesHelp =
    "exit codes: 0 done, 1 numerical failure, 2 bad input or config, 75 stopped and resumable\n";

}  // namespace kessel::app
