#include "app/help.hpp"

#include <cstring>

#include "app/calibration_problem.hpp"

namespace kessel::app {

namespace {

constexpr std::size_t kLabelWidth = 18;  // the keys start in this column
constexpr std::size_t kWidth = 96;

}  // namespace

bool wants_help(int argc, char** argv) {
  for (int i = 2; i < argc; ++i)
    if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-h") == 0) return true;
  return false;
}

std::string key_line(const std::string& label, const std::set<std::string>& keys,
                     const std::string& before, const std::string& after) {
  std::string out = "  " + label;
  // A label too long for its column puts the keys on the next line.
  out += out.size() < kLabelWidth ? std::string(kLabelWidth - out.size(), ' ')
                                  : "\n" + std::string(kLabelWidth, ' ');
  out += before;
  std::size_t column = out.size() - (out.rfind('\n') + 1), k = 0;  // npos + 1 == 0
  for (const std::string& key : keys) {
    const std::string item = key + (++k < keys.size() ? ", " : after);
    if (column + item.size() > kWidth) {
      while (!out.empty() && out.back() == ' ') out.pop_back();
      out += "\n" + std::string(kLabelWidth, ' ');
      column = kLabelWidth;
    }
    out += item;
    column += item.size();
  }
  return out + "\n";
}

std::string problem_keys_help() {
  return key_line("parameters", kParameterKeys, "a list of {", "}, one per θ,") +
         key_line("", kParameterObjectKeys, "or the paper's object form {", "}") +
         key_line("observations", kObservationKeys) + key_line("  quantities[]", kQuantityKeys);
}

std::string calibrate_keys_help() {
  return key_line("top level", kCalibrateKeys) + problem_keys_help() + key_line("smc", kSmcKeys);
}

}  // namespace kessel::app
