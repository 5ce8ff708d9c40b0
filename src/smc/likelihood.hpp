#pragma once
// The log-likelihood ℓ(θ) = log p(y_obs | θ) seen by the SMC engine (paper eq. (likelihood)).
//
// The engine asks for a whole batch at once — one call per stage and MCMC move, holding every
// proposal that lies inside the prior support — so that a later layer (MPI) can spread a batch
// over ranks by overriding evaluate_batch() without touching the algorithm. The default
// evaluate_batch() runs an OpenMP `parallel for schedule(dynamic, 1)` over the columns and calls
// the per-particle evaluate_with_payload() (by default evaluate()) from each thread.
//
// Failure: a non-finite value (−∞, NaN, +∞) or an exception thrown by evaluate() marks a failed
// evaluation. The engine counts it and treats it as ℓ = −∞ (zero likelihood: the particle gets
// zero weight, the proposal is rejected); it never aborts a run. No exception crosses the OpenMP
// region: the default evaluate_batch() catches inside the loop.
//
// ℓ must include the likelihood's normalizing constant if the log-evidence is to be meaningful.
//
// Thread safety and workspaces: evaluate() is called concurrently from several threads (and, on
// several MPI ranks, dist/distributed.hpp, on copies of the likelihood). It must not write shared
// state: what an evaluation writes (a forward solver's state vectors, Jacobian, LU) lives in a
// Workspace that the likelihood makes (make_workspace()) and the caller owns, one per thread
// (WorkspacePool): each call gets its thread's, or null when the likelihood makes none.

#include <Eigen/Core>
#include <functional>
#include <memory>
#include <utility>
#include <vector>

namespace kessel::smc {

// Payloads (optional). A likelihood that keeps something of each evaluation with its particle
// (the forward model's observables behind ℓ, for a posterior predictive without a second solve)
// declares payload_size() > 0. The engine then keeps one payload per particle
// (ParticleCloud::payload, zeros = none): every evaluation of ℓ writes its θ's, an accepted
// proposal's replaces its particle's, resampling copies payloads with the particles, and
// checkpoints store them. No evaluation reads a payload: ℓ(θ) depends on θ alone.
struct BatchPayloads {
  Eigen::MatrixXd* out = nullptr;  // payload_size × n: column j writes its own; or null
  // Delayed acceptance's handoff (below): column j is what the surrogate's evaluation of the same
  // θ left for this one (handoff_size × n), or null.
  const Eigen::MatrixXd* handoff = nullptr;
};

class LogLikelihood;

// One thread's scratch for a likelihood's evaluations, made by LogLikelihood::make_workspace().
class Workspace {
 public:
  virtual ~Workspace() = default;
};

// The workspaces of the threads of one team, per likelihood: thread t's for f is made by
// f.make_workspace() at its first use and kept for the pool's life, so a run allocates them once.
// Thread t touches slot t alone (no locks); a likelihood must outlive the pools that hold its
// workspaces.
class WorkspacePool {
 public:
  explicit WorkspacePool(int threads) : slots_(static_cast<std::size_t>(threads)) {}
  int threads() const { return static_cast<int>(slots_.size()); }
  // Thread `thread`'s workspace for f (null if f makes none); thread < threads().
  Workspace* get(const LogLikelihood& f, int thread);

 private:
  std::vector<std::vector<std::pair<const LogLikelihood*, std::unique_ptr<Workspace>>>> slots_;
};

struct BatchContext {
  int stage = 0;    // SMC stage (0 = the prior draws)
  int move = -1;    // MCMC move inside the stage, −1 for the prior draws
  int threads = 1;  // OpenMP threads the batch may use
  BatchPayloads payloads = {};
  // The caller's workspaces for the batch's threads (≥ threads of them), or null: the batch then
  // makes its own for the call.
  WorkspacePool* workspaces = nullptr;
};

class LogLikelihood {
 public:
  virtual ~LogLikelihood() = default;

  // ℓ(θ) for one parameter vector theta[0..d), with this thread's workspace (see above; null if
  // the likelihood makes none, or where a caller has none to give: then it makes its own).
  virtual double evaluate(const double* theta, int d, Workspace* workspace) const = 0;
  // A new workspace for one thread's evaluations; null (the default): evaluations need none.
  virtual std::unique_ptr<Workspace> make_workspace() const { return nullptr; }

  // Payloads (see BatchPayloads): values per payload, 0 = none.
  virtual int payload_size() const { return 0; }
  // ℓ(θ) that writes this evaluation's payload to `payload` (if not null; zeros when it has none
  // to give) and may start from `handoff`, the surrogate's handoff for the same θ (if not null;
  // below). Default: evaluate(), zero payload.
  virtual double evaluate_with_payload(const double* theta, int d, Workspace* workspace, double* payload,
                                       const double* handoff) const;

  // Delayed acceptance (optional; mcmc.hpp): a cheap approximation ℓ̃ of ℓ — any deterministic
  // function of θ, e.g. the same forward model on a coarser time grid — that screens MCMC
  // proposals before ℓ is computed. The kernel stays π_ζ-invariant whatever ℓ̃'s error; a good ℓ̃ only
  // makes the screening efficient. Null: none. The surrogate must outlive this object; its
  // workspaces are its own (its make_workspace()).
  virtual const LogLikelihood* surrogate() const { return nullptr; }
  // Cost of one ℓ̃ evaluation relative to one of ℓ (the mixture kernel's cost per jump).
  virtual double surrogate_cost() const { return 1.0; }
  // Handoff (optional, on a surrogate): ℓ̃(θ) may leave handoff_size() doubles (written where a
  // payload goes: its evaluate_with_payload()'s payload, BatchPayloads::out) from which ℓ(θ) of
  // the same θ is cheaper — a forward model's coarse-grid periodic state that starts the fine
  // solve. ℓ may depend on it only within the solver's tolerance, and must give the same ℓ(θ) for
  // the same handoff. The engine zeroes the handoff before every call of ℓ̃: zeros = none.
  virtual int handoff_size() const { return 0; }

  // theta: d × n, column j is one parameter vector. Writes ℓ of column j to loglik[j].
  virtual void evaluate_batch(const Eigen::Ref<const Eigen::MatrixXd>& theta,
                              Eigen::Ref<Eigen::VectorXd> loglik, const BatchContext& ctx) const;
};

// ℓ of column j of theta as the default evaluate_batch() computes it, with a thread's workspace:
// evaluate_with_payload() with column j of the payloads; an exception gives NaN and a zero payload.
double evaluate_column(const LogLikelihood& loglik, const Eigen::Ref<const Eigen::MatrixXd>& theta,
                       Eigen::Index j, Workspace* workspace, const BatchPayloads& payloads);

// Adapter for a thread-safe callable double(const double* theta, int d) that needs no workspace.
class FunctionLogLikelihood final : public LogLikelihood {
 public:
  using Function = std::function<double(const double* theta, int d)>;
  explicit FunctionLogLikelihood(Function f) : f_(std::move(f)) {}
  double evaluate(const double* theta, int d, Workspace* /*workspace*/) const override { return f_(theta, d); }

 private:
  Function f_;
};

// Number of OpenMP threads a run uses: `requested` if > 0, else omp_get_max_threads().
int resolve_threads(int requested);

}  // namespace kessel::smc

namespace kessel::smc {

// What the engine tallies around each batch call.
struct BatchTally {
  long evaluations = 0;   // columns evaluated
  long failed = 0;        // of which non-finite (or threw)
  double seconds = 0.0;   // wall time inside evaluate_batch()
};

// Calls loglik.evaluate_batch() (timed), then replaces every non-finite result by −∞ and counts
// it, so that downstream code sees either a finite value or −∞.
void evaluate_counted(const LogLikelihood& loglik, const Eigen::Ref<const Eigen::MatrixXd>& theta,
                      Eigen::Ref<Eigen::VectorXd> out, const BatchContext& ctx, BatchTally& tally);

}  // namespace kessel::smc
