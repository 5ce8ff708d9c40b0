// The transport on MPI (transport.hpp). Each call checks that MPI is running; MPI's own errors
// are fatal (its default handler), so no call returns a failure to check.
#include <mpi.h>

#include <climits>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>

#include "dist/launcher.hpp"
#include "dist/transport.hpp"

namespace kessel::dist::transport {

namespace {

bool g_started = false;  // MPI_Init_thread was called (a launcher started this process)
MPI_Comm g_comm = MPI_COMM_NULL;

int count_of(std::size_t bytes) {
  if (bytes > static_cast<std::size_t>(INT_MAX)) throw std::length_error("dist: a message over 2 GiB");
  return static_cast<int>(bytes);
}

void require_started() {
  if (!g_started) throw std::logic_error("dist: a message to another rank in a process of one rank");
}

}  // namespace

bool built_with_mpi() { return true; }

// Under an MPI launcher, or as one of several tasks of srun (which MPI must then join into one
// job: tasks that each see one rank would each run the whole command, so they are refused).
void start(int& argc, char**& argv) {
  const Launch l = launched_as();
  if (!l.mpi && l.processes <= 1) return;
  int provided = 0;
  MPI_Init_thread(&argc, &argv, MPI_THREAD_SERIALIZED, &provided);
  g_started = true;
  MPI_Comm_dup(MPI_COMM_WORLD, &g_comm);
  if (provided < MPI_THREAD_SERIALIZED)
    abort_job("this MPI library gives no MPI_THREAD_SERIALIZED support, which kessel's threads need", 1);
  if (l.processes > 1 && size() == 1) {
    if (l.index == 0)
      std::fprintf(stderr, "kessel: the launcher started %ld processes that MPI does not join into one job (each "
                           "would run the whole command); give srun the cluster's MPI plugin, e.g. --mpi=pmix\n",
                   l.processes);
    finish();
    std::exit(2);
  }
}

void finish() {
  if (!g_started) return;
  MPI_Comm_free(&g_comm);
  MPI_Finalize();
  g_started = false;
}

int rank() {
  if (!g_started) return 0;
  int r = 0;
  MPI_Comm_rank(g_comm, &r);
  return r;
}

int size() {
  if (!g_started) return 1;
  int s = 1;
  MPI_Comm_size(g_comm, &s);
  return s;
}

std::string node_name() {
  if (!g_started) return "localhost";
  char name[MPI_MAX_PROCESSOR_NAME] = {};
  int length = 0;
  MPI_Get_processor_name(name, &length);
  return std::string(name, static_cast<std::size_t>(length));
}

void abort_job(const std::string& message, int code) {
  std::fprintf(stderr, "kessel: %s\n", message.c_str());
  std::fflush(stderr);
  if (g_started) MPI_Abort(MPI_COMM_WORLD, code);
  std::exit(code);
}

void send(int dest, int tag, const void* data, std::size_t bytes) {
  require_started();
  MPI_Send(data, count_of(bytes), MPI_BYTE, dest, tag, g_comm);
}

std::vector<char> recv(int source, int tag) {
  require_started();
  MPI_Status status;
  MPI_Probe(source, tag, g_comm, &status);
  int bytes = 0;
  MPI_Get_count(&status, MPI_BYTE, &bytes);
  std::vector<char> data(static_cast<std::size_t>(bytes));
  MPI_Recv(data.data(), bytes, MPI_BYTE, source, tag, g_comm, MPI_STATUS_IGNORE);
  return data;
}

bool probe(int source, int* tag) {
  if (!g_started) return false;
  int flag = 0;
  MPI_Status status;
  MPI_Iprobe(source, MPI_ANY_TAG, g_comm, &flag, &status);
  if (flag != 0) *tag = status.MPI_TAG;
  return flag != 0;
}

struct Slots::Impl {
  std::vector<MPI_Request> requests;
};

Slots::Slots(int count) : impl_(std::make_unique<Impl>()) {
  impl_->requests.assign(static_cast<std::size_t>(count), MPI_REQUEST_NULL);
}

Slots::~Slots() {
  for (auto& r : impl_->requests)
    if (r != MPI_REQUEST_NULL) MPI_Wait(&r, MPI_STATUS_IGNORE);
}

void Slots::isend(int slot, int dest, int tag, const void* data, std::size_t bytes) {
  require_started();
  MPI_Isend(data, count_of(bytes), MPI_BYTE, dest, tag, g_comm, &impl_->requests.at(static_cast<std::size_t>(slot)));
}

void Slots::irecv(int slot, int source, int tag, void* data, std::size_t bytes) {
  require_started();
  MPI_Irecv(data, count_of(bytes), MPI_BYTE, source, tag, g_comm, &impl_->requests.at(static_cast<std::size_t>(slot)));
}

bool Slots::pending(int slot) const { return impl_->requests.at(static_cast<std::size_t>(slot)) != MPI_REQUEST_NULL; }

void Slots::wait(int slot) { MPI_Wait(&impl_->requests.at(static_cast<std::size_t>(slot)), MPI_STATUS_IGNORE); }

int Slots::test_any() {
  if (impl_->requests.empty()) return -1;
  int index = MPI_UNDEFINED, flag = 0;
  MPI_Testany(static_cast<int>(impl_->requests.size()), impl_->requests.data(), &index, &flag, MPI_STATUS_IGNORE);
  return flag != 0 && index != MPI_UNDEFINED ? index : -1;
}

int Slots::wait_any() {
  if (impl_->requests.empty()) return -1;
  int index = MPI_UNDEFINED;
  MPI_Waitany(static_cast<int>(impl_->requests.size()), impl_->requests.data(), &index, MPI_STATUS_IGNORE);
  return index != MPI_UNDEFINED ? index : -1;
}

}  // namespace kessel::dist::transport
