#include "io/hash.hpp"

#include <cstdio>
#include <fstream>
#include <sstream>

#include "io/csv_output.hpp"
#include "io/input_error.hpp"

namespace kessel::io {

std::string hex(std::uint64_t h) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

std::string read_file_bytes(const std::string& path) {
  check_input_file(path);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, "", "cannot read file");
  std::ostringstream bytes;
  bytes << in.rdbuf();
  if (in.bad()) throw InputError(path, "", "cannot read file");
  return bytes.str();
}

std::uint64_t hash_file(const std::string& path) { return fnv1a(read_file_bytes(path)); }

}  // namespace kessel::io
