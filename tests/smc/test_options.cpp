#include <doctest/doctest.h>

#include <string>

#include "smc/options.hpp"

using namespace kessel::smc;

namespace {

// validate() must fail and its message must name the field.
void check_rejected(const SmcOptions& options, const std::string& field) {
  CAPTURE(field);
  std::string why;
  CHECK_FALSE(options.validate(&why));
  CHECK(why.find("SmcOptions::" + field + " = ") != std::string::npos);
  CHECK_FALSE(options.validate(nullptr));
}

}  // namespace

TEST_CASE("default options are valid and are the documented defaults") {
  const SmcOptions o;
  std::string why = "untouched";
  CHECK(o.validate(&why));
  CHECK(why == "untouched");
  CHECK(o.particles == 10000);
  CHECK(o.ess_target == 0.5);
  CHECK(o.resampling == ResamplingScheme::kSystematic);
  CHECK(o.mcmc_steps == 0);  // adaptive
  CHECK(o.threads == 0);
}

TEST_CASE("validate names the offending field") {
  SmcOptions o;
  o.particles = 1;
  check_rejected(o, "particles");
  o = {};
  o.ess_target = 1.0;
  check_rejected(o, "ess_target");
  o = {};
  o.ess_target = std::nan("");
  check_rejected(o, "ess_target");
  o = {};
  o.resample_threshold = 0.0;
  check_rejected(o, "resample_threshold");
  o = {};
  o.resample_threshold = 0.4;  // below ess_target
  check_rejected(o, "resample_threshold");
  o = {};
  o.mcmc_steps = -1;
  check_rejected(o, "mcmc_steps");
  for (int p : {1, -3, 5001}) {  // a chain of one state moves nothing; M = ⌈N/P⌉ ≥ 2 chains
    o = {};
    o.waste_free = p;
    check_rejected(o, "waste_free");
  }
  o = {};
  o.decorrelation_target = 0.0;
  check_rejected(o, "decorrelation_target");
  o = {};
  o.final_decorrelation_target = INFINITY;
  check_rejected(o, "final_decorrelation_target");
  o = {};
  o.min_mcmc_steps = 0;
  check_rejected(o, "min_mcmc_steps");
  o = {};
  o.max_mcmc_steps = 0;
  check_rejected(o, "max_mcmc_steps");
  o = {};
  o.rw_target_acceptance = 1.0;
  check_rejected(o, "rw_target_acceptance");
  o = {};
  o.imh_inflation = 0.9;
  check_rejected(o, "imh_inflation");
  o = {};
  o.min_kernel_share = 0.6;
  check_rejected(o, "min_kernel_share");
  o = {};
  o.threads = -2;
  check_rejected(o, "threads");
  o = {};
  o.max_stages = 0;
  check_rejected(o, "max_stages");
}

TEST_CASE("kernel names round-trip") {
  for (KernelType k : {KernelType::kRandomWalk, KernelType::kIndependent, KernelType::kMixture}) {
    KernelType parsed = KernelType::kRandomWalk;
    CHECK(parse_kernel_type(to_string(k), &parsed));
    CHECK(parsed == k);
  }
  KernelType parsed;
  CHECK_FALSE(parse_kernel_type("hmc", &parsed));
}
