#pragma once
// A fuzz input handed to one of kessel's file readers: the bytes go to a file of this process
// (the readers take paths, so the whole path from the file on is exercised). A refusal
// (io::InputError) is the expected outcome of a bad input; anything else that escapes — another
// exception, a crash, a sanitizer report, a hang — is a bug.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "io/input_error.hpp"

namespace kessel::fuzz {

// This process's own folder for its inputs (and the files they name).
inline const std::filesystem::path& input_folder() {
  static const std::filesystem::path dir = [] {
    auto d = std::filesystem::temp_directory_path() / ("kessel_fuzz_" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

inline std::string input_file(const std::uint8_t* data, std::size_t size, const char* extension) {
  static const std::string path = (input_folder() / (std::string("input") + extension)).string();
  std::ofstream(path, std::ios::binary | std::ios::trunc).write(reinterpret_cast<const char*>(data),
                                                                static_cast<std::streamsize>(size));
  return path;
}

// Whether the last input was refused, and why (read by the corpus replay, replay_main.cpp).
inline bool last_refused = false;
inline std::string last_refusal;

template <class Read>
int read_refusing(const std::uint8_t* data, std::size_t size, const char* extension, Read read) {
  last_refused = false;
  try {
    read(input_file(data, size, extension));
  } catch (const io::InputError& e) {
    last_refused = true;
    last_refusal = e.what();
  }
  return 0;
}

}  // namespace kessel::fuzz
