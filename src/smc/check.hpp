#pragma once
// Programmer-error checks for kessel::smc: a violated precondition is a bug in the caller, so it
// aborts with file, line and message (STYLE.md, "three error channels"). Bad user input is
// reported through SmcOptions::validate() and SmcSummary::status instead.

#include <cstdio>
#include <cstdlib>

#define KESSEL_SMC_CHECK(condition, message)                                                 \
  do {                                                                                       \
    if (!(condition)) {                                                                      \
      std::fprintf(stderr, "%s:%d: kessel::smc check failed: %s (%s)\n", __FILE__, __LINE__, \
                   #condition, message);                                                     \
      std::abort();                                                                          \
    }                                                                                        \
  } while (false)
