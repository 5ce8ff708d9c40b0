#include "app/signals.hpp"

#include <atomic>
#include <csignal>
#include <string>

namespace kessel::app {

namespace {

// Lock-free, so that the handler (which may run on any thread) and the sampler's reads do not race.
std::atomic<int> g_stop_signal{0};
static_assert(std::atomic<int>::is_always_lock_free);

extern "C" void on_stop_signal(int signal) {
  g_stop_signal.store(signal, std::memory_order_relaxed);
  if (signal == SIGINT) std::signal(SIGINT, SIG_DFL);  // a second Ctrl-C ends the process
}

}  // namespace

void install_stop_handlers() {
  struct sigaction action {};
  action.sa_handler = on_stop_signal;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;
  for (int s : {SIGTERM, SIGUSR1, SIGINT}) sigaction(s, &action, nullptr);
}

int stop_requested() { return g_stop_signal.load(std::memory_order_relaxed); }

StopRequest::StopRequest(int s) : std::runtime_error("stopped by signal " + std::to_string(s)), signal(s) {}

void throw_if_stop_requested() {
  if (const int s = stop_requested(); s != 0) throw StopRequest(s);
}

void request_stop(int signal) {
  int none = 0;
  g_stop_signal.compare_exchange_strong(none, signal, std::memory_order_relaxed);
}

}  // namespace kessel::app
