#pragma once
// The bad-input channel: thrown only by io/ and the CLI layer, carrying the file and the JSON
// path of the offending value; main turns it into a one-line message and exit code 2.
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
    return f + (p.empty() ? "" : ": " + p) + ": " + m;
  }
  std::string file_, json_path_, problem_;
};

}  // namespace kessel::io
