#pragma once
// Clean stops for long runs: SIGTERM and SIGUSR1 (what batch schedulers send before a time
// limit) and SIGINT set a flag; an SMC run checks it at every tempering-stage boundary, writes
// its checkpoint and exits with code 75. A second SIGINT kills at once (the default action).
#include <atomic>
#include <stdexcept>

namespace kessel::app {

void install_stop_handlers();
// The signal that asked for a stop, or 0.
int stop_requested();
// A stop asked for by `signal` elsewhere (another rank's), as if this process had received it.
void request_stop(int signal);

// Thrown out of a long loop that has no stop of its own (the pipeline's optimization and
// high-fidelity surrogate) when a stop was asked for; the pipeline then exits 75.
class StopRequest : public std::runtime_error {
 public:
  explicit StopRequest(int signal);
  int signal;
};
void throw_if_stop_requested();

}  // namespace kessel::app
