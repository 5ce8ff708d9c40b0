#include "smc/likelihood.hpp"

#include "smc/check.hpp"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

namespace kessel::smc {

void LogLikelihood::evaluate_batch(const Eigen::Ref<const Eigen::MatrixXd>& theta,
                                   Eigen::Ref<Eigen::VectorXd> loglik,
                                   const BatchContext& ctx) const {
  const int n = static_cast<int>(theta.cols());
  WorkspacePool own(ctx.workspaces != nullptr ? 0 : ctx.threads);
  WorkspacePool& pool = ctx.workspaces != nullptr ? *ctx.workspaces : own;
  // Dynamic chunks: a forward solve's cost varies with θ (cycles to the periodic state, failed
  // solves), and resampled clouds keep similar θ next to each other, so equal static blocks
  // would leave one thread idle. The result does not depend on the schedule (one slot per j).
#pragma omp parallel for schedule(dynamic, 1) num_threads(ctx.threads)
  for (int j = 0; j < n; ++j)
    loglik[j] = evaluate_column(*this, theta, j, pool.get(*this, omp_get_thread_num()), ctx.payloads);
}

double evaluate_column(const LogLikelihood& loglik, const Eigen::Ref<const Eigen::MatrixXd>& theta,
                       Eigen::Index j, Workspace* workspace, const BatchPayloads& p) {
  double* payload = p.out != nullptr ? p.out->col(j).data() : nullptr;
  const double* handoff = p.handoff != nullptr ? p.handoff->col(j).data() : nullptr;
  try {
    return loglik.evaluate_with_payload(theta.col(j).data(), static_cast<int>(theta.rows()), workspace, payload,
                                        handoff);
  } catch (...) {
    if (payload != nullptr) p.out->col(j).setZero();
    return std::numeric_limits<double>::quiet_NaN();
  }
}

double LogLikelihood::evaluate_with_payload(const double* theta, int d, Workspace* workspace,
                                            double* payload, const double* /*handoff*/) const {
  if (payload != nullptr) std::fill(payload, payload + payload_size(), 0.0);
  return evaluate(theta, d, workspace);
}

Workspace* WorkspacePool::get(const LogLikelihood& f, int thread) {
  KESSEL_SMC_CHECK(thread >= 0 && thread < threads(), "a thread beyond the workspace pool's");
  auto& slot = slots_[static_cast<std::size_t>(thread)];
  for (auto& [owner, ws] : slot)
    if (owner == &f) return ws.get();
  slot.emplace_back(&f, f.make_workspace());
  return slot.back().second.get();
}

int resolve_threads(int requested) { return requested > 0 ? requested : omp_get_max_threads(); }

}  // namespace kessel::smc

namespace kessel::smc {

void evaluate_counted(const LogLikelihood& loglik, const Eigen::Ref<const Eigen::MatrixXd>& theta,
                      Eigen::Ref<Eigen::VectorXd> out, const BatchContext& ctx, BatchTally& tally) {
  if (theta.cols() == 0) return;
  const auto start = std::chrono::steady_clock::now();
  loglik.evaluate_batch(theta, out, ctx);
  tally.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  tally.evaluations += theta.cols();
  for (Eigen::Index j = 0; j < out.size(); ++j) {
    if (!std::isfinite(out[j])) {
      out[j] = -std::numeric_limits<double>::infinity();
      ++tally.failed;
    }
  }
}

}  // namespace kessel::smc
