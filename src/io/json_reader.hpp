#pragma once
// The one reader of JSON inputs (model files, configs): typed reads that throw InputError naming
// the file, the JSON path and the rule broken. `path` is the value's own path ("smc.seed");
// the (obj, path, key) forms read obj[key] where obj sits at path.
#include <cmath>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "io/input_error.hpp"
#include "io/json_fields.hpp"

namespace kessel::io {

class JsonReader {
 public:
  using json = nlohmann::json;
  explicit JsonReader(std::string file) : file_(std::move(file)) {}

  [[noreturn]] void fail(const std::string& path, const std::string& problem) const {
    throw InputError(file_, path, problem);
  }
  void only_keys(const json& obj, const std::string& path,
                 const std::set<std::string>& keys) const {
    require_known_keys(obj, file_, path, keys);
  }
  const json& member(const json& obj, const std::string& path, const char* key) const {
    if (!obj.contains(key)) fail(path, std::string("missing required field '") + key + "'");
    return obj.at(key);
  }
  const json& object(const json& obj, const std::string& path, const char* key) const {
    const json& v = member(obj, path, key);
    if (!v.is_object()) fail(join(path, key), "must be an object");
    return v;
  }
  std::string string(const json& v, const std::string& path) const {
    if (!v.is_string()) fail(path, "must be a string");
    return v.get<std::string>();
  }
  std::string string(const json& obj, const std::string& path, const char* key) const {
    return string(member(obj, path, key), join(path, key));
  }
  double number(const json& v, const std::string& path) const {
    if (!v.is_number()) fail(path, "must be a number");
    const double x = v.get<double>();
    if (!std::isfinite(x)) fail(path, "must be finite");
    return x;
  }
  double number(const json& obj, const std::string& path, const char* key) const {
    return number(member(obj, path, key), join(path, key));
  }
  int integer(const json& v, const std::string& path, int min) const {
    if (!v.is_number_integer() &&
        !(v.is_number() && std::floor(v.get<double>()) == v.get<double>()))
      fail(path, "must be an integer");
    const double x = v.get<double>();
    if (x < min) fail(path, "must be an integer >= " + std::to_string(min));
    if (x > 1e9) fail(path, "must be an integer <= 1e9");
    return static_cast<int>(x);
  }
  bool boolean(const json& obj, const std::string& path, const char* key, bool fallback) const {
    if (!obj.contains(key)) return fallback;
    if (!obj.at(key).is_boolean()) fail(join(path, key), "must be true or false");
    return obj.at(key).get<bool>();
  }
  std::vector<double> numbers(const json& v, const std::string& path) const {
    if (!v.is_array() || v.empty()) fail(path, "must be a non-empty array of numbers");
    std::vector<double> out;
    for (std::size_t k = 0; k < v.size(); ++k)
      out.push_back(number(v[k], path + "[" + std::to_string(k) + "]"));
    return out;
  }
  const std::string& file() const { return file_; }
  static std::string join(const std::string& path, const std::string& key) {
    return path.empty() ? key : path + "." + key;
  }

 private:
  std::string file_;
};

}  // namespace kessel::io
