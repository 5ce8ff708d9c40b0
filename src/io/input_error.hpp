#pragma once
// The bad-input channel: thrown only by io/ and the CLI layer, carrying the file and the JSON
// path of the offending value; main turns it into a one-line message and exit code 2. The
// message stays one line whatever the input holds: control characters are written as \xNN.
#include <stdexcept>
#include <string>

namespace kessel::io {

class InputError : public std::runtime_error {
 public:
  InputError(std::string file, std::string json_path, std::string problem)
      : std::runtime_error(format(file, json_path, problem)),
        file_(std::move(file)), json_path_(std::move(json_path)), problem_(std::move(problem)) {}
  const std::string& file() const { return file_; }
  const std::string& json_path() const { return json_path_; }
  const std::string& problem() const { return problem_; }

 private:
  static std::string format(const std::string& f, const std::string& p, const std::string& m) {
    return printable(f + (p.empty() ? "" : ": " + p) + ": " + m);
  }
  static std::string printable(const std::string& s) {
    static const char kHex[] = "0123456789abcdef";
    std::string out;
    for (const char ch : s) {
      const auto c = static_cast<unsigned char>(ch);
      if (c >= 0x20 && c != 0x7f) {
        out += ch;
      } else {
        out += "\\x";
        out += kHex[c >> 4];
        out += kHex[c & 15];
      }
    }
    return out;
  }
  std::string file_, json_path_, problem_;
};

}  // namespace kessel::io
