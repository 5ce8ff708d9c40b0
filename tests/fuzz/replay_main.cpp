// Without libFuzzer: runs a fuzz target once on every file of the folders or files given (the
// checked-in corpus and the inputs fuzzing once found), so that CTest replays them in every build.
// A file whose name starts with "bad_" must be refused (io::InputError), every other one read;
// anything else escaping, or a sanitizer report, fails too.
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "harness.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

int main(int argc, char** argv) {
  int inputs = 0, wrong = 0;
  for (int i = 1; i < argc; ++i) {
    std::vector<std::filesystem::path> files;
    if (std::filesystem::is_directory(argv[i])) {
      for (const auto& e : std::filesystem::directory_iterator(argv[i])) files.push_back(e.path());
    } else {
      files.emplace_back(argv[i]);
    }
    for (const auto& f : files) {
      std::ifstream in(f, std::ios::binary);
      const std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      LLVMFuzzerTestOneInput(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
      ++inputs;
      const bool bad = f.filename().string().rfind("bad_", 0) == 0;
      if (bad != kessel::fuzz::last_refused) {
        std::printf("%s: %s%s\n", f.string().c_str(), bad ? "accepted, expected refused" : "refused, expected read: ",
                    bad ? "" : kessel::fuzz::last_refusal.c_str());
        ++wrong;
      }
    }
  }
  std::printf("replayed %d inputs, %d with the wrong outcome\n", inputs, wrong);
  return inputs > 0 && wrong == 0 ? 0 : 1;
}
