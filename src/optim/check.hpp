#pragma once
// Programmer-error checks for kessel::optim: a violated precondition is a bug in the caller, so
// it aborts with file, line and message (STYLE.md, "three error channels"). Bad options are
// reported by LmOptions::validate(), numerical outcomes by LmSummary::termination.
#include <cstdio>
#include <cstdlib>

#define KESSEL_OPTIM_CHECK(condition, message)                                                 \
  do {                                                                                         \
    if (!(condition)) {                                                                        \
      std::fprintf(stderr, "%s:%d: kessel::optim check failed: %s (%s)\n", __FILE__, __LINE__, \
                   #condition, message);                                                       \
      std::abort();                                                                            \
    }                                                                                          \
  } while (false)
