#include "smc/options.hpp"

#include <cmath>
#include <sstream>

namespace kessel::smc {

std::string_view to_string(KernelType kernel) {
  switch (kernel) {
    case KernelType::kRandomWalk:
      return "rw";
    case KernelType::kIndependent:
      return "independent";
    case KernelType::kMixture:
      return "mixture";
  }
  return "unknown";
}

bool parse_kernel_type(std::string_view name, KernelType* kernel) {
  for (KernelType k : {KernelType::kRandomWalk, KernelType::kIndependent, KernelType::kMixture}) {
    if (name == to_string(k)) {
      *kernel = k;
      return true;
    }
  }
  return false;
}

bool SmcOptions::validate(std::string* why) const {
  std::ostringstream msg;
  auto fail = [&](const char* field, auto value, const char* rule) {
    msg << "SmcOptions::" << field << " = " << value << ": " << rule;
    if (why != nullptr) *why = msg.str();
    return false;
  };
  auto finite = [](double x) { return std::isfinite(x); };
  if (particles < 2) return fail("particles", particles, "must be at least 2");
  if (!(ess_target > 0.0 && ess_target < 1.0)) {
    return fail("ess_target", ess_target, "must lie in (0, 1)");
  }
  if (!(resample_threshold > 0.0 && resample_threshold <= 1.0)) {
    return fail("resample_threshold", resample_threshold, "must lie in (0, 1]");
  }
  if (resample_threshold < ess_target) {
    return fail("resample_threshold", resample_threshold,
                "must be at least ess_target, or a stage could start below its own ESS target");
  }
  if (waste_free != 0 && !(waste_free >= 2 && waste_free <= particles / 2)) {
    return fail("waste_free", waste_free, "must be 0 (standard SMC) or a chain length in [2, particles/2]");
  }
  if (mcmc_steps < 0) return fail("mcmc_steps", mcmc_steps, "must be 0 (adaptive) or positive");
  if (!(finite(decorrelation_target) && decorrelation_target > 0.0)) {
    return fail("decorrelation_target", decorrelation_target, "must be positive and finite");
  }
  if (!(finite(final_decorrelation_target) && final_decorrelation_target > 0.0)) {
    return fail("final_decorrelation_target", final_decorrelation_target,
                "must be positive and finite");
  }
  if (min_mcmc_steps < 1) return fail("min_mcmc_steps", min_mcmc_steps, "must be at least 1");
  if (max_mcmc_steps < min_mcmc_steps) {
    return fail("max_mcmc_steps", max_mcmc_steps, "must be at least min_mcmc_steps");
  }
  if (!(rw_target_acceptance > 0.0 && rw_target_acceptance < 1.0)) {
    return fail("rw_target_acceptance", rw_target_acceptance, "must lie in (0, 1)");
  }
  if (!(finite(imh_inflation) && imh_inflation >= 1.0)) {
    return fail("imh_inflation", imh_inflation, "must be finite and at least 1");
  }
  if (!(min_kernel_share >= 0.0 && min_kernel_share <= 0.5)) {
    return fail("min_kernel_share", min_kernel_share, "must lie in [0, 0.5]");
  }
  if (threads < 0) return fail("threads", threads, "must be 0 (OpenMP default) or positive");
  if (max_stages < 1) return fail("max_stages", max_stages, "must be at least 1");
  return true;
}

}  // namespace kessel::smc
