// An LD_PRELOAD library for the tests of the pipeline's work-folder lock: flock() fails with
// ENOLCK, as it does on a file system without lock support (NFS without a lock manager).
#include <cerrno>

extern "C" int flock(int, int) {
  errno = ENOLCK;
  return -1;
}
