#pragma once
// Likelihood batches spread over ranks: a master–worker queue on rank 0. Rank 0 runs the SMC
// engine on a DistributedLikelihood, which stands for the local likelihood; each of its
// evaluate_batch() calls (ℓ, or the surrogate ℓ̃, with payloads and handoffs) hands chunks of
// columns to the other ranks, which evaluate them with their own copy of the likelihood on their
// own OpenMP threads, while rank 0's threads take columns one at a time from the same queue.
// The engine stays unaware of ranks (smc/likelihood.hpp's batch interface is all it sees).
//
// Reproducibility: ℓ(θ) is a function of θ (and of the handoff the engine passes), so which rank
// evaluated a column does not change its value; the chunks only decide the speed.
//
// Load balance: a chunk is 2 × the rank's threads columns (fewer in a batch too small to keep
// every rank's queue short: chunk_columns()), and every rank keeps `depth` chunks queued (the
// first ones handed out leave at least half of the batch to the queue), so a rank does not wait
// for rank 0 to hand it the next. Rank 0's thread 0 serves the queue: alone when rank 0 has more
// threads, else between its own columns.
//
// Stops: a rank's stop signal (SIGTERM, SIGUSR1 on any rank, as SLURM signals every task) rides
// back with its next result and is passed to Options::on_stop on rank 0, whose engine then stops
// at its next stage boundary as for its own signal.
//
// The other ranks run serve() (below) for the whole process: they hold no files open and print
// nothing but a fatal error. The copy of the likelihood a rank builds comes from the
// `description` rank 0 sends (the whole problem as text, with no file to read) and serve()'s
// factory. A rank whose factory throws ends the job: every rank builds the same problem or none.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "smc/likelihood.hpp"

namespace kessel::dist {

// How this process's ranks are placed: rank 0 runs the program, the others serve.
int rank();
int ranks();

// The columns of one chunk for a rank of `threads` threads in a batch of n columns over `ranks`
// ranks that keep `depth` chunks queued: 2 × threads, at most n / (2 · ranks · depth) so that the
// first chunks handed out leave at least half of the batch to the dynamic queue; at least 1.
long chunk_columns(long n, int ranks, int threads, int depth);

// One rank's share of a DistributedLikelihood's life.
struct RankLoad {
  std::string node;
  int threads = 1;
  int cores = 1;              // CPUs its binding lets it use
  int node_cores = 1;         // CPUs of its node
  long evaluations = 0;       // columns it evaluated
  double busy_seconds = 0.0;  // wall time its threads spent evaluating, per thread
  double idle_fraction(double seconds) const { return seconds > 0 ? 1.0 - busy_seconds / seconds : 0.0; }
};

struct SpreadStats {
  double seconds = 0.0;          // since the ranks built their copies
  long batches = 0;              // evaluate_batch() calls
  long chunks = 0;               // chunks sent to other ranks
  double batch_seconds = 0.0;    // wall time inside evaluate_batch() on rank 0
  double service_seconds = 0.0;  // of which rank 0's thread 0 spent serving the queue between columns
  double tail_seconds = 0.0;     // ... and waiting for the last chunks after its own columns
  std::vector<RankLoad> loads;   // one per rank, rank 0 first
};

class DistributedLikelihood {
 public:
  struct Options {
    int threads = 1;                 // rank 0's OpenMP threads (those of the batches)
    int depth = 3;                   // chunks kept queued per rank
    std::function<void(int)> on_stop;  // a rank's stop signal arrived (rank 0's thread 0)
  };
  // Sends `description` to every other rank and waits for each to build its copy; throws
  // std::runtime_error naming the rank if one cannot. `local` must outlive this object.
  DistributedLikelihood(const smc::LogLikelihood& local, const std::string& description, Options options);
  ~DistributedLikelihood();  // the other ranks drop their copies
  DistributedLikelihood(const DistributedLikelihood&) = delete;
  DistributedLikelihood& operator=(const DistributedLikelihood&) = delete;

  // The likelihood to give the engine: `local`, with batches spread over the ranks.
  const smc::LogLikelihood& likelihood() const;
  SpreadStats stats() const;
  // Warnings about the placement, e.g. more threads on a node than its cores.
  const std::vector<std::string>& warnings() const;

  struct Shared;

 private:
  std::unique_ptr<Shared> shared_;
};

// A rank's copy of the likelihood, and the OpenMP threads its batches use (those its per-thread
// workspaces were made for).
struct LocalCopy {
  std::unique_ptr<smc::LogLikelihood> likelihood;
  int threads = 1;
};
// What the other ranks run: serves rank 0's requests until it ends the job, and returns the exit
// code it sent. make(description) builds a rank's copy of the likelihood (an exception ends the
// job with its message); stop_signal() is this rank's pending stop signal, or 0.
using LikelihoodFactory = std::function<LocalCopy(const std::string& description)>;
int serve(const LikelihoodFactory& make, const std::function<int()>& stop_signal);

// Rank 0, at the end of the program: every other rank returns `code` from serve().
void end_job(int code);

// This process's part in the job, for main(): starts MPI under a launcher (transport.hpp), ends
// it when destroyed.
class Job {
 public:
  Job(int& argc, char**& argv);
  ~Job();
  Job(const Job&) = delete;
  Job& operator=(const Job&) = delete;
};

}  // namespace kessel::dist
