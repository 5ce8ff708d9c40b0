#pragma once
// kessel's ranks and the messages between them: MPI when kessel is built with it
// (transport_mpi.cpp), else one rank and no messages (transport_serial.cpp). The build chooses
// one of the two files (src/dist/CMakeLists.txt); this is the one place that knows which.
//
// MPI is started only in a process launched by an MPI launcher (mpirun, mpiexec, srun set
// OMPI_COMM_WORLD_SIZE, PMIX_RANK or PMI_RANK); `kessel` run directly is one rank and pays no
// start-up. Every call comes from one thread at a time (MPI_THREAD_SERIALIZED). Errors of MPI
// end the job (MPI_ERRORS_ARE_FATAL): a rank that dies ends every rank with MPI's message.
// Messages are bytes on kessel's own communicator (a duplicate of MPI_COMM_WORLD).
#include <cstddef>
#include <memory>
#include <string>
#include <vector>

namespace kessel::dist::transport {

// True when this build can run on several ranks.
bool built_with_mpi();
// Starts the layer for the process (MPI_Init_thread under a launcher); once, before any other call.
void start(int& argc, char**& argv);
// Ends it (MPI_Finalize); collective over the ranks.
void finish();
int rank();
int size();
// A name of this rank's node (MPI_Get_processor_name), for messages.
std::string node_name();
// Ends every rank of the job with `code` after printing `message` (MPI_Abort).
[[noreturn]] void abort_job(const std::string& message, int code);

// Blocking messages. recv() takes a message of any size from `source` with `tag`.
void send(int dest, int tag, const void* data, std::size_t bytes);
std::vector<char> recv(int source, int tag);
// Whether a message from `source` waits (its tag in *tag), without receiving it.
bool probe(int source, int* tag);

// Non-blocking messages in numbered slots, each empty or holding one pending send or receive
// whose buffer the caller keeps alive until the slot completes.
class Slots {
 public:
  explicit Slots(int count);
  ~Slots();
  Slots(const Slots&) = delete;
  Slots& operator=(const Slots&) = delete;
  void isend(int slot, int dest, int tag, const void* data, std::size_t bytes);
  void irecv(int slot, int source, int tag, void* data, std::size_t bytes);
  bool pending(int slot) const;
  void wait(int slot);  // until the slot's operation completes (no-op if empty)
  int test_any();       // a completed slot (then empty), or −1 if none has completed
  int wait_any();       // a completed slot, or −1 if every slot is empty

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace kessel::dist::transport
