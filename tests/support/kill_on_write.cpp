// An LD_PRELOAD library for the tests of kessel's atomic writers: the process is killed
// (SIGKILL) half-way through its first write(2) of more than KESSEL_KILL_ON_WRITE bytes to a
// file in the folder KESSEL_KILL_ON_WRITE_IN (named or unnamed), as a scheduler's kill or a power
// cut ends a run while it writes its output.
#include <dlfcn.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <string>

namespace {

// Whether fd's file lies in folder (/proc/self/fd names it, also an unnamed O_TMPFILE one).
bool in_folder(int fd, const char* folder) {
  char target[4096];
  const std::string link = "/proc/self/fd/" + std::to_string(fd);
  const ssize_t n = readlink(link.c_str(), target, sizeof target - 1);
  if (n <= 0) return false;
  target[n] = '\0';
  const std::size_t len = std::strlen(folder);
  return std::strncmp(target, folder, len) == 0 && target[len] == '/';
}

}  // namespace

extern "C" ssize_t write(int fd, const void* buf, size_t n) {
  using Write = ssize_t (*)(int, const void*, size_t);
  static const Write real = reinterpret_cast<Write>(dlsym(RTLD_NEXT, "write"));
  static const long limit = [] {
    const char* v = std::getenv("KESSEL_KILL_ON_WRITE");
    return v != nullptr ? std::atol(v) : -1L;
  }();
  static const char* folder = std::getenv("KESSEL_KILL_ON_WRITE_IN");
  struct stat st {};
  if (limit >= 0 && folder != nullptr && n > static_cast<size_t>(limit) && fstat(fd, &st) == 0 &&
      S_ISREG(st.st_mode) && in_folder(fd, folder)) {
    (void)real(fd, buf, n / 2);
    raise(SIGKILL);
  }
  return real(fd, buf, n);
}
