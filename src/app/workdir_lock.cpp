#include "app/workdir_lock.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

#include "io/input_error.hpp"

namespace kessel::app {

namespace fs = std::filesystem;

namespace {

std::string host_name() {
  char name[256] = {};
  if (gethostname(name, sizeof name - 1) != 0) return "unknown";
  return name;
}

std::string first_line(const fs::path& file) {
  std::ifstream in(file);
  std::string line;
  std::getline(in, line);
  return line;
}

// A holder text naming this host and a pid that is not running: its run was killed.
bool holder_ended_here(const std::string& holder) {
  std::istringstream in(holder);
  std::string pid_word, host_word, host;
  long pid = 0;
  if (!(in >> pid_word >> pid >> host_word >> host) || pid_word != "pid" || host_word != "host" || pid <= 0)
    return false;  // unreadable, or still being written: not judged
  return host == host_name() && kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH;
}

// A flock outlives its run while the run's high-fidelity command is being stopped: the command's
// keeper (app/command_process.hpp), a fork of the run, holds the lock until the command's group is gone.
[[noreturn]] void refuse_held(const fs::path& dir, const fs::path& lock, const std::string& holder,
                              bool flocked = false) {
  std::string who = holder.empty() ? std::string("its holder not recorded yet") : holder;
  if (flocked && holder_ended_here(holder))
    who += ", which has ended; the high-fidelity command it started is still being stopped "
           "(for high_fidelity.kill_grace_seconds at most)";
  throw io::InputError(dir.string(), "",
                       "another kessel pipeline holds " + lock.string() + " (" + who + "); wait for it to end or stop it");
}

// Moves a stale holder file out of the way; false if it turned out to be another run's fresh
// one (it is put back).
bool remove_stale(const fs::path& holder, const std::string& text) {
  const std::string aside = holder.string() + ".stale-" + std::to_string(getpid());
  if (std::rename(holder.c_str(), aside.c_str()) != 0) return errno == ENOENT;  // gone: try again
  const bool same = first_line(aside) == text;
  if (!same && link(aside.c_str(), holder.c_str()) != 0) return false;
  unlink(aside.c_str());
  return same;
}

bool write_text(int fd, const std::string& text) {
  return ftruncate(fd, 0) == 0 && pwrite(fd, text.data(), text.size(), 0) == static_cast<ssize_t>(text.size());
}

// The exclusive-file lock: created with O_EXCL; a stale one is taken over (twice at most).
std::string take_holder_file(const fs::path& dir) {
  const fs::path holder = dir / kLockHolderFile;
  for (int attempt = 0; attempt < 3; ++attempt) {
    const int fd = open(holder.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd >= 0) {
      const bool written = write_text(fd, lock_holder_text() + "\n");
      close(fd);
      if (!written) {
        unlink(holder.c_str());
        throw io::InputError(holder.string(), "", "cannot write the work folder's lock file");
      }
      return holder.string();
    }
    if (errno != EEXIST)
      throw io::InputError(holder.string(), "", std::string("cannot create the work folder's lock file: ") +
                                                    std::strerror(errno));
    const std::string text = first_line(holder);
    if (!holder_ended_here(text)) break;
    if (!remove_stale(holder, text)) break;
  }
  refuse_held(dir, holder, first_line(holder));
}

}  // namespace

std::string lock_holder_text() { return "pid " + std::to_string(getpid()) + " host " + host_name(); }

WorkdirLock::WorkdirLock(const fs::path& dir, std::string& note) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw io::InputError(dir.string(), "", "cannot create the workdir: " + ec.message());
  const fs::path lock = dir / kLockFile;
  const int fd = open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0)
    throw io::InputError(lock.string(), "", std::string("cannot open the work folder's lock file: ") + std::strerror(errno));
  if (flock(fd, LOCK_EX | LOCK_NB) == 0) {
    fd_ = fd;
    write_text(fd_, lock_holder_text() + "\n");  // for the message of a run refused; not the lock itself
    return;
  }
  const int error = errno;
  close(fd);
  if (error == EWOULDBLOCK) refuse_held(dir, lock, first_line(lock), true);
  holder_file_ = take_holder_file(dir);
  note = "kessel: note: the file system refuses flock on " + lock.string() + " (" + std::strerror(error) +
         "); the lock is " + holder_file_ + ", created exclusively";
}

WorkdirLock::~WorkdirLock() {
  if (!holder_file_.empty() && first_line(holder_file_) == lock_holder_text()) unlink(holder_file_.c_str());
  if (fd_ >= 0) {
    write_text(fd_, "");  // a run refused in the instant before the next holder writes sees no old pid
    close(fd_);
  }
}

}  // namespace kessel::app
