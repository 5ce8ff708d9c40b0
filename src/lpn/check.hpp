#pragma once
// Programmer-error channel: KESSEL_CHECK aborts with file and line when an internal invariant
// breaks. Bad user input never reaches it (io validates); numerical failures are statuses.
#include <cstdio>
#include <cstdlib>

#define KESSEL_CHECK(cond)                                                               \
  do {                                                                                   \
    if (!(cond)) {                                                                       \
      std::fprintf(stderr, "%s:%d: internal check failed: %s\n", __FILE__, __LINE__, #cond); \
      std::abort();                                                                      \
    }                                                                                    \
  } while (0)
