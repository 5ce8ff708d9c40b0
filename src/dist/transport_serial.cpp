// The transport of a build without MPI: one rank, and no other rank to send to.
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

#include "dist/launcher.hpp"
#include "dist/transport.hpp"

namespace kessel::dist::transport {

namespace {
[[noreturn]] void no_peer() { throw std::logic_error("dist: a message to another rank in a build without MPI"); }
}  // namespace

bool built_with_mpi() { return false; }

// Under a launcher of several processes each would run the whole command and write the same
// files: refused, by the first process alone saying why.
void start(int& /*argc*/, char**& /*argv*/) {
  const Launch l = launched_as();
  if (l.processes <= 1) return;
  if (l.index == 0)
    std::fprintf(stderr, "kessel: this kessel was built without MPI and cannot run as %ld ranks (install "
                         "libopenmpi-dev and rebuild, or run it without the launcher)\n", l.processes);
  std::exit(2);
}

void finish() {}
int rank() { return 0; }
int size() { return 1; }
std::string node_name() { return "localhost"; }

void abort_job(const std::string& message, int code) {
  std::fprintf(stderr, "kessel: %s\n", message.c_str());
  std::exit(code);
}

void send(int, int, const void*, std::size_t) { no_peer(); }
std::vector<char> recv(int, int) { no_peer(); }
bool probe(int, int*) { return false; }

struct Slots::Impl {};
Slots::Slots(int /*count*/) : impl_(std::make_unique<Impl>()) {}
Slots::~Slots() = default;
void Slots::isend(int, int, int, const void*, std::size_t) { no_peer(); }
void Slots::irecv(int, int, int, void*, std::size_t) { no_peer(); }
bool Slots::pending(int /*slot*/) const { return false; }
void Slots::wait(int /*slot*/) {}
int Slots::test_any() { return -1; }
int Slots::wait_any() { return -1; }

}  // namespace kessel::dist::transport
