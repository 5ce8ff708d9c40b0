#pragma once
// One `kessel pipeline` per work folder at a time. The lock is taken before anything in the
// folder is read or written (apart from a read-only look at whether a folder that exists was
// made by kessel) and held until the process ends:
//   DIR/kessel-pipeline.lock         flock(LOCK_EX) on this file, which is created once and never
//                                    replaced; it holds the holder's "pid N host H"
//   DIR/kessel-pipeline.lock.holder  where the file system refuses flock (ENOLCK, ENOSYS,
//                                    EINVAL, EOPNOTSUPP, …: e.g. NFS without a lock manager,
//                                    Lustre without -o flock), the lock is this file, created
//                                    with O_EXCL, holding "pid N host H", removed when the run
//                                    ends. One left behind by a killed run is stale if it names
//                                    this host and a pid that is not running: it is taken over.
//                                    One naming another host is never judged stale; the message
//                                    says to remove it once that run is known to be gone.
// A lock held by another run is refused with io::InputError naming the lock file and its
// holder; an error of the lock call is never reported as another run.
#include <filesystem>
#include <string>

namespace kessel::app {

inline constexpr const char* kLockFile = "kessel-pipeline.lock";
inline constexpr const char* kLockHolderFile = "kessel-pipeline.lock.holder";

class WorkdirLock {
 public:
  // Creates dir if missing and takes its lock, or throws io::InputError. note: set to a line
  // for the log when the exclusive-file lock was used, else left empty.
  WorkdirLock(const std::filesystem::path& dir, std::string& note);
  ~WorkdirLock();  // removes the exclusive-file lock; the flock ends with the process
  WorkdirLock(const WorkdirLock&) = delete;
  WorkdirLock& operator=(const WorkdirLock&) = delete;

 private:
  int fd_ = -1;               // the flock'ed file, kept open (close-on-exec) until the end
  std::string holder_file_;   // the exclusive-file lock, if that is the one taken
};

// "pid N host H": what a holder writes.
std::string lock_holder_text();

}  // namespace kessel::app
