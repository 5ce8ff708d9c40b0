// `kessel calibrate` end to end on a small model (one RCR outlet, synthetic data): the posterior
// recovers the file's value, the HDF5 file is byte-identical for 1 and 2 threads and opens in
// xarray, and bad configs are refused with exit code 2 and no output.
#include <doctest/doctest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <functional>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>

#include <nlohmann/json.hpp>

#include "../support/checkpoint.hpp"
#include "../support/cli.hpp"
#include "app/windkessel_calibration.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;


fs::path scratch_dir(const std::string& name) { return kessel::test::scratch_dir("calibrate_" + name); }
using kessel::test::case_file;
using kessel::test::slurp;

json small_config(const fs::path& out) {
  return {{"model", case_file("pulsatileFlow_R_RCR.json").string()},
          {"observations", {{"from_model", true}, {"snr", 100}}},
          {"smc", {{"particles", 400}, {"seed", 7}}},
          {"output", out.string()}};
}

int run(const fs::path& config, const std::string& extra, std::string* err = nullptr) {
  const fs::path log = config.string() + ".stderr";
  const std::string cmd = std::string(KESSEL_BINARY) + " calibrate " + config.string() + " " + extra +
                          " > " + config.string() + ".stdout 2> " + log.string();
  const int status = std::system(cmd.c_str());
  if (err) {
    std::ifstream in(log);
    std::ostringstream text;
    text << in.rdbuf();
    *err = text.str();
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}


void write(const fs::path& p, const json& j) { std::ofstream(p) << j.dump(2); }

// The largest relative difference between the posterior predictive of every stride-th draw in
// `h5` (the observables of the evaluation that gave the draw's ℓ) and a cold full-grid re-solve
// of the same θ here (WindkesselCalibration::observe, the config's model); *checked draws.
double predictive_vs_cold(const fs::path& config, const fs::path& h5, int stride, int* checked) {
  const fs::path draws = h5.string() + ".draws.txt", script = h5.string() + ".dump.py";
  std::ofstream(script) << R"(import sys, xarray as xr
a = xr.open_dataset(sys.argv[1], group="posterior", engine="h5netcdf").theta.stack(sample=("chain", "draw")).transpose("sample", ...).values
y = xr.open_dataset(sys.argv[1], group="posterior_predictive", engine="h5netcdf").y.stack(sample=("chain", "draw")).transpose("sample", ...).values
with open(sys.argv[2], "w") as f:
    for k in range(0, a.shape[0], int(sys.argv[3])):
        f.write(" ".join(repr(float(v)) for v in list(a[k]) + list(y[k])) + "\n")
)";
  const std::string cmd = "/usr/bin/python3 " + script.string() + " " + h5.string() + " " + draws.string() +
                          " " + std::to_string(stride);
  REQUIRE(std::system(cmd.c_str()) == 0);
  const kessel::app::WindkesselCalibration problem(json::parse(slurp(config)), config.string(), 1);
  const auto d = static_cast<std::size_t>(problem.dimension());
  const std::size_t m = problem.config().values.size();
  std::ifstream in(draws);
  std::vector<double> row(d + m), solved(m);
  const auto workspace = problem.make_workspace();
  double worst = 0.0;
  *checked = 0;
  while (in >> row[0]) {
    for (std::size_t k = 1; k < row.size(); ++k) in >> row[k];
    REQUIRE(problem.observe(row.data(), *workspace, solved.data()));
    for (std::size_t k = 0; k < m; ++k)
      worst = std::max(worst, std::fabs(solved[k] - row[d + k]) / std::fabs(solved[k]));
    ++*checked;
  }
  return worst;
}

}  // namespace

TEST_CASE("calibrate recovers the synthetic truth, reproducibly for any thread count") {
  const fs::path dir = scratch_dir("run");
  write(dir / "one.json", small_config(dir / "one.h5"));
  REQUIRE(run(dir / "one.json", "--threads 1") == 0);
  // Same bytes whatever the thread count (the output path is part of the stored config, so
  // the second run writes under the same name).
  fs::rename(dir / "one.h5", dir / "a.h5");
  write(dir / "same.json", small_config(dir / "one.h5"));
  REQUIRE(run(dir / "same.json", "--threads 2") == 0);
  CHECK(slurp(dir / "a.h5") == slurp(dir / "one.h5"));
  CHECK(fs::exists(dir / "one_map.json"));
  CHECK(fs::exists(dir / "one_mean.json"));

  // xarray (Debian's python3-xarray + h5netcdf) reads every group; the posterior of
  // θ = ln(Rp + Rd) must cover the file's value ln(2000) within 3 posterior sd.
  const fs::path script = dir / "check.py";
  std::ofstream(script) << R"(import sys, math, xarray as xr
p = sys.argv[1]
post = xr.open_dataset(p, group="posterior", engine="h5netcdf")
assert post.theta.dims == ("chain", "draw", "parameter"), post.theta.dims
assert list(post.parameter.values) == ["OUT"], post.parameter.values
th = post.theta.values.ravel()
mu, sd = th.mean(), th.std()
assert abs(mu - math.log(2000.0)) < 3 * sd + 1e-3, (mu, sd)
stats = xr.open_dataset(p, group="sample_stats", engine="h5netcdf")
assert stats.log_likelihood.shape == (4, 100), stats.log_likelihood.shape
stages = xr.open_dataset(p, group="smc_stages", engine="h5netcdf")
import numpy as np
assert stages.zeta.dims == ("chain", "stage") and stages.sizes["chain"] == 4
for zeta in stages.zeta.values:  # every run ends at zeta = 1 (NaN after a shorter run's stages)
    assert abs(zeta[~np.isnan(zeta)][-1] - 1.0) < 1e-12, zeta
diag = xr.open_dataset(p, group="diagnostics", engine="h5netcdf")
assert diag.rhat.dims == ("parameter",) and float(diag.rhat[0]) < 1.05, diag.rhat.values
assert 100 < float(diag.ess_bulk[0]) < 800, diag.ess_bulk.values
assert diag.log_evidence.shape == (4,)
obs = xr.open_dataset(p, group="observed_data", engine="h5netcdf")
assert obs.sizes["observable"] == 3
pp = xr.open_dataset(p, group="posterior_predictive", engine="h5netcdf")
assert pp.y.dims == ("chain", "draw", "observable")
root = xr.open_dataset(p, engine="h5netcdf")
assert "log_evidence" in root.attrs and "config" in root.attrs
)";
  const std::string cmd = "/usr/bin/python3 " + script.string() + " " + (dir / "one.h5").string();
  CHECK(std::system(cmd.c_str()) == 0);
}

// Waste-free stages (smc.waste_free): the same bytes on 1 and 2 threads, the truth covered, and
// the resolved config records the chain length.
TEST_CASE("calibrate with waste-free stages: reproducible for any thread count, the truth covered") {
  const fs::path dir = scratch_dir("waste_free");
  json c = small_config(dir / "one.h5");
  c["smc"]["waste_free"] = 10;
  write(dir / "one.json", c);
  REQUIRE(run(dir / "one.json", "--threads 1") == 0);
  fs::rename(dir / "one.h5", dir / "a.h5");
  REQUIRE(run(dir / "one.json", "--threads 2") == 0);
  CHECK(slurp(dir / "a.h5") == slurp(dir / "one.h5"));
  const fs::path script = dir / "check.py";
  std::ofstream(script) << R"(import sys, json, math, xarray as xr
p = sys.argv[1]
th = xr.open_dataset(p, group="posterior", engine="h5netcdf").theta.values.ravel()
assert abs(th.mean() - math.log(2000.0)) < 3 * th.std() + 1e-3, (th.mean(), th.std())
stages = xr.open_dataset(p, group="smc_stages", engine="h5netcdf")
steps = stages.mcmc_steps.values[:, 1:].ravel()
assert set(steps[steps == steps].tolist()) == {9.0}, steps  # P - 1 moves at every stage
cfg = json.loads(xr.open_dataset(p, engine="h5netcdf").attrs["config"])
assert cfg["smc"]["waste_free"] == 10, cfg["smc"]
)";
  const std::string cmd = "/usr/bin/python3 " + script.string() + " " + (dir / "one.h5").string();
  CHECK(std::system(cmd.c_str()) == 0);
}

TEST_CASE("calibrate refuses bad configs with exit code 2 and writes nothing") {
  const fs::path dir = scratch_dir("bad");
  struct Case {
    const char* what;
    std::function<void(json&)> edit;
    std::string expect;
  };
  const std::string d = dir.string();
  const Case cases[] = {
      {"unknown key", [](json& c) { c["smc"]["particle"] = 3; }, "smc.particle"},
      {"not an RCR", [](json& c) { c["parameters"]["groups"] = json::array({json::array({"INFLOW"})}); },
       "parameters.groups[0][0]"},
      {"empty group", [](json& c) { c["parameters"]["groups"] = json::array({json::array()}); },
       "parameters.groups[0]"},
      {"bad prior", [](json& c) { c["parameters"]["prior"] = {{"lower", 3.0}, {"upper", 2.0}}; },
       "parameters.prior"},
      {"snr", [](json& c) { c["observations"]["snr"] = 0; }, "observations.snr"},
      {"warm_start (not a key)", [](json& c) { c["smc"]["warm_start"] = true; }, "smc.warm_start"},
      {"runs 0", [](json& c) { c["smc"]["runs"] = 0; }, "smc.runs"},
      {"threads 1e8", [](json& c) { c["smc"]["threads"] = 1e8; }, "smc.threads: must be at most 4096"},
      {"threads 2.5", [](json& c) { c["smc"]["threads"] = 2.5; }, "smc.threads"},
      {"particles 50.9", [](json& c) { c["smc"]["particles"] = 50.9; }, "smc.particles: must be an integer"},
      {"seed -1", [](json& c) { c["smc"]["seed"] = -1; }, "smc.seed"},
      {"runs 65", [](json& c) { c["smc"]["runs"] = 65; }, "smc.runs: must be at most 64"},
      {"runs 2.5", [](json& c) { c["smc"]["runs"] = 2.5; }, "smc.runs"},
      {"particles and particles_per_run",
       [](json& c) { c["smc"]["particles_per_run"] = 100; }, "smc.particles_per_run: give smc.particles"},
      {"particles_per_run huge",
       [](json& c) {
         c["smc"].erase("particles");
         c["smc"]["particles_per_run"] = 1000000000;
       },
       "smc.particles_per_run: times smc.runs"},
      {"fewer than 2 particles a run", [](json& c) { c["smc"]["particles"] = 7; }, "leave fewer than 2"},
      {"waste_free 1", [](json& c) { c["smc"]["waste_free"] = 1; }, "smc.waste_free"},
      {"waste_free text", [](json& c) { c["smc"]["waste_free"] = "yes"; }, "smc.waste_free"},
      {"waste_free 2.5", [](json& c) { c["smc"]["waste_free"] = 2.5; }, "smc.waste_free"},
      {"waste_free longer than half a run", [](json& c) { c["smc"]["waste_free"] = 51; },
       "smc.waste_free: must be at most half of a run's particles, 50 (100 particles per run)"},
      {"waste_free with mcmc_steps",
       [](json& c) {
         c["smc"]["waste_free"] = 10;
         c["smc"]["mcmc_steps"] = 2;
       },
       "smc.mcmc_steps: must be \"adaptive\" with waste-free stages"},
      {"delayed_acceptance 1", [](json& c) { c["smc"]["delayed_acceptance"] = 1; }, "smc.delayed_acceptance"},
      {"delayed_acceptance text", [](json& c) { c["smc"]["delayed_acceptance"] = "yes"; },
       "smc.delayed_acceptance"},
      {"delayed_acceptance negative", [](json& c) { c["smc"]["delayed_acceptance"] = -4; },
       "smc.delayed_acceptance"},
      {"two_grid 1", [](json& c) { c["smc"]["two_grid"] = 1; }, "smc.two_grid"},
      {"coarse_grid 1", [](json& c) { c["smc"]["coarse_grid"] = 1; }, "smc.coarse_grid"},
      {"coarse_grid text", [](json& c) { c["smc"]["coarse_grid"] = "fine"; }, "smc.coarse_grid"},
      {"aliases that differ",
       [](json& c) {
         c["smc"]["delayed_acceptance"] = 4;
         c["smc"]["two_grid"] = 8;
       },
       "smc.two_grid: k = 8 differs from smc.delayed_acceptance's k = 4"},
      {"an alias that differs from coarse_grid",
       [](json& c) {
         c["smc"]["coarse_grid"] = false;
         c["smc"]["delayed_acceptance"] = "auto";
       },
       "smc.delayed_acceptance: k = 4 differs from smc.coarse_grid's k = 0"},
      {"surrogate_tempering text", [](json& c) { c["smc"]["surrogate_tempering"] = "yes"; },
       "smc.surrogate_tempering"},
      {"surrogate_tempering without a surrogate",
       [](json& c) {
         c["smc"]["coarse_grid"] = false;
         c["smc"]["surrogate_tempering"] = true;
       },
       "smc.surrogate_tempering"},
      {"two_grid text", [](json& c) { c["smc"]["two_grid"] = "fast"; }, "smc.two_grid"},
      {"two_grid too coarse", [](json& c) { c["smc"]["two_grid"] = 40; }, "smc.two_grid"},
      {"delayed_acceptance too coarse", [](json& c) { c["smc"]["delayed_acceptance"] = 50; },
       "leaves 4 time steps per cardiac cycle"},
      {"ess_target 1", [](json& c) { c["smc"]["ess_target"] = 1; }, "smc.ess_target: must lie in (0, 1)"},
      {"snr 1e300 (σ below the solve's accuracy)", [](json& c) { c["observations"]["snr"] = 1e300; },
       "observations.snr: must be > 0 and at most 1e24"},
      {"σ 1e-300 (the likelihood would underflow to -inf)",
       [](json& c) {
         c["observations"]["from_model"] = false;
         c["observations"]["quantities"] = {{{"variable", "pressure:INFLOW:branch0_seg0"}, {"stat", "max"},
                                             {"value", 1000.0}, {"sigma", 1e-300}}};
       },
       "observations.quantities[0].sigma: σ must be >= 1e-100"},
      {"a model that does not exist", [](json& c) { c["model"] = "no_such_model.json"; },
       "c.json: model: '" + d + "/no_such_model.json' does not exist"},
      {"a folder as the model", [](json& c) { c["model"] = "."; }, "c.json: model: '" + d + "/' is a folder"},
      {"a data model that does not exist", [](json& c) { c["observations"]["from_model"] = "nothing.json"; },
       "c.json: observations.from_model: '" + d + "/nothing.json' does not exist"},
      {"a data file that does not exist",
       [](json& c) {
         c["observations"]["from_model"] = false;
         c["observations"]["data"] = "nothing.csv";
       },
       "c.json: observations.data: '" + d + "/nothing.csv' does not exist"},
      {"values count",
       [](json& c) {
         c["observations"]["from_model"] = false;
         c["observations"]["values"] = {1.0, 2.0};
       },
       "observations.values"},
  };
  for (const Case& k : cases) {
    CAPTURE(k.what);
    json c = small_config(dir / "out.h5");
    k.edit(c);
    write(dir / "c.json", c);
    std::string err;
    CHECK(run(dir / "c.json", "", &err) == 2);
    CHECK(err.find(k.expect) != std::string::npos);
    CHECK(err.find("c.json") != std::string::npos);
    CHECK(!fs::exists(dir / "out.h5"));
  }
  write(dir / "c.json", small_config(dir / "out.h5"));
  const std::pair<const char*, const char*> arguments[] = {
      {"--threads 1 --threads 2", "--threads: given twice"},
      {"--checkpoint a.ckpt --checkpoint b.ckpt", "--checkpoint: given twice"},
      {"--checkpoint", "--checkpoint: needs a value"},
      {"--thread 2", "--thread: unknown option"},
      {"other.json", "other.json: unexpected argument"}};
  for (const auto& [extra, expect] : arguments) {
    CAPTURE(extra);
    std::string err;
    CHECK(run(dir / "c.json", extra, &err) == 2);
    CHECK(err.find(expect) != std::string::npos);
    CHECK(!fs::exists(dir / "out.h5"));
  }
  for (const char* threads : {"abc", "-1", "2.5", "99999", "3x"}) {
    CAPTURE(threads);
    std::string err;
    CHECK(run(dir / "c.json", std::string("--threads ") + threads, &err) == 2);
    CHECK(err.find("--threads: must be an integer from 0 (all cores) to 4096") != std::string::npos);
    CHECK(!fs::exists(dir / "out.h5"));
  }
}

// Two particles per run leave split R-hat, ESS and MCSE undefined (NaN): said, not printed bare.
TEST_CASE("calibrate: undefined convergence diagnostics are warned about") {
  const fs::path dir = scratch_dir("undefined_diagnostics");
  json cfg = small_config(dir / "out.h5");
  cfg["smc"]["particles"] = 8;  // 4 runs × 2
  write(dir / "c.json", cfg);
  std::string err;
  REQUIRE(run(dir / "c.json", "", &err) == 0);
  CHECK(err.find("R-hat, ESS or MCSE undefined") != std::string::npos);
  CHECK(err.find("piles up against the prior box") == std::string::npos);
  // With 100 particles per run they are defined, and nothing is said.
  write(dir / "c.json", small_config(dir / "out.h5"));
  REQUIRE(run(dir / "c.json", "", &err) == 0);
  CHECK(err.find("undefined") == std::string::npos);
}

TEST_CASE("calibrate --checkpoint: SIGTERM stops with 75 and the rerun resumes to the same bytes") {
  const fs::path dir = scratch_dir("checkpoint");
  json cfg = small_config(dir / "posterior.h5");
  cfg["smc"]["particles"] = 1500;
  const fs::path config = dir / "config.json";
  std::ofstream(config) << cfg.dump();
  REQUIRE(run(config, "") == 0);
  const std::string reference = slurp(dir / "posterior.h5");
  fs::remove(dir / "posterior.h5");
  const fs::path ckpt = dir / "state.ckpt";
  kessel::test::ChildGuard child{kessel::test::start_kessel(
      {"calibrate", config.string(), "--checkpoint", ckpt.string()}, dir / "background.log")};
  REQUIRE(kessel::test::wait_for_checkpoint_file(ckpt, 1));
  kill(child.pid, SIGTERM);
  CHECK(kessel::test::wait_exit(std::exchange(child.pid, 0)) == 75);
  CHECK_FALSE(fs::exists(dir / "posterior.h5"));
  CHECK(slurp(dir / "background.log").find("rerun the same command to resume") != std::string::npos);
  std::string err;
  REQUIRE(run(config, "--checkpoint " + ckpt.string(), &err) == 0);
  CHECK(slurp(config.string() + ".stdout").find("resuming from checkpoint") != std::string::npos);
  CHECK(slurp(dir / "posterior.h5") == reference);
  // Without --checkpoint a stopped run cannot be resumed: exit 1 (not 75), saying so.
  kessel::test::ChildGuard plain{kessel::test::start_kessel({"calibrate", config.string()}, dir / "plain.log")};
  for (int i = 0; i < 600 && slurp(dir / "plain.log").find("stage   1") == std::string::npos; ++i) usleep(100000);
  REQUIRE(slurp(dir / "plain.log").find("stage   1") != std::string::npos);
  kill(plain.pid, SIGTERM);
  CHECK(kessel::test::wait_exit(std::exchange(plain.pid, 0)) == 1);
  CHECK(slurp(dir / "plain.log").find("not resumable: run with --checkpoint FILE") != std::string::npos);
}

TEST_CASE("calibrate --checkpoint: a damaged checkpoint is set aside with a warning, not an error") {
  const fs::path dir = scratch_dir("damaged");
  const fs::path config = dir / "config.json";
  std::ofstream(config) << small_config(dir / "posterior.h5").dump();
  const fs::path ckpt = dir / "state.ckpt";
  std::ofstream(ckpt) << "KSLCKPT1 and then garbage";
  std::string err;
  REQUIRE(run(config, "--checkpoint " + ckpt.string(), &err) == 0);
  CHECK(err.find("moved to " + ckpt.string() + ".corrupt") != std::string::npos);
  CHECK(fs::exists(ckpt.string() + ".corrupt"));
  CHECK(fs::exists(dir / "posterior.h5"));
  // A file that is not a checkpoint at all is refused, never renamed; the config itself is
  // refused as an input.
  fs::remove(dir / "posterior.h5");
  const fs::path notes = dir / "notes.txt";
  std::ofstream(notes) << "not a checkpoint";
  CHECK(run(config, "--checkpoint " + notes.string(), &err) == 2);
  CHECK(err.find("is not a kessel SMC checkpoint: refusing to overwrite it") != std::string::npos);
  CHECK(slurp(notes) == "not a checkpoint");
  CHECK_FALSE(fs::exists(notes.string() + ".corrupt"));
  const std::string before = slurp(config);
  CHECK(run(config, "--checkpoint " + config.string(), &err) == 2);
  CHECK(err.find("is the config: an output must not overwrite an input") != std::string::npos);
  CHECK(slurp(config) == before);
  CHECK_FALSE(fs::exists(config.string() + ".corrupt"));
  CHECK_FALSE(fs::exists(dir / "posterior.h5"));
}

// The coarse grid (smc.coarse_grid, on by default: k = 4 on this model's 200 steps per cycle):
// the delayed-acceptance surrogate ℓ̃ on every k-th time step screens proposals and hands its
// periodic state to the full solve of the same θ (a two-grid start); the posterior stays that of
// ℓ. Checked: the stored ℓ of every draw is the likelihood of its posterior predictive, which a
// cold full-grid re-solve of a tenth of the draws reproduces to 1e-4, the screening did happen, and the posterior agrees with a run without
// it (means within 0.5 posterior sd, sds within 30 %, at 300 particles each). With delayed
// acceptance the run defaults to multifidelity tempering (ζ on ℓ̃, then β to ℓ), which the same
// comparison covers; its β column is checked too.
TEST_CASE("calibrate: delayed acceptance keeps the posterior of the full model") {
  const fs::path dir = scratch_dir("delayed");
  json cfg = small_config(dir / "on.h5");
  cfg["model"] = kessel::test::test_data("pipeline/geometric.json").string();
  cfg["observations"]["from_model"] = kessel::test::test_data("pipeline/surrogate.json").string();
  cfg["smc"]["particles"] = 300;
  cfg["smc"]["coarse_grid"] = true;  // = "auto"
  write(dir / "on.json", cfg);
  REQUIRE(run(dir / "on.json", "--threads 2") == 0);
  const std::string out = slurp(dir / "on.json.stdout");
  const auto at = out.find("delayed acceptance: ");
  REQUIRE(at != std::string::npos);
  MESSAGE(out.substr(at, out.find('\n', at) - at));
  CHECK(out.find("on every 4-th time step") != std::string::npos);
  CHECK(out.find("two-grid starts: full solves from the periodic state on every 4-th") != std::string::npos);
  cfg["smc"]["coarse_grid"] = false;
  cfg["output"] = (dir / "off.h5").string();
  write(dir / "off.json", cfg);
  REQUIRE(run(dir / "off.json", "--threads 2") == 0);
  CHECK(slurp(dir / "off.json.stdout").find("delayed acceptance: ") == std::string::npos);
  CHECK(slurp(dir / "off.json.stdout").find("two-grid starts") == std::string::npos);
  const fs::path script = dir / "check.py";
  std::ofstream(script) << R"(import sys, json, math, numpy as np, xarray as xr
on, off = sys.argv[1], sys.argv[2]
def open_(p, g): return xr.open_dataset(p, group=g, engine="h5netcdf")
y_obs = open_(on, "observed_data").y.values
y = open_(on, "posterior_predictive").y.stack(sample=("chain", "draw")).transpose("sample", ...).values
ll = open_(on, "sample_stats").log_likelihood.stack(sample=("chain", "draw")).transpose("sample", ...).values
sigma = np.abs(y_obs) / math.sqrt(100.0)
full = -0.5 * (((y_obs - y) / sigma) ** 2).sum(axis=1) - np.log(sigma * math.sqrt(2 * math.pi)).sum()
worst = np.abs(full - ll).max()
print("max |l_stored - l_full| =", worst)
assert worst < 1e-6, worst
st_on, st_off = open_(on, "smc_stages"), open_(off, "smc_stages")
assert int(st_on.screened.sum()) > 0 and int(st_on.surrogate_evaluations.sum()) > 0
assert int(st_off.screened.sum()) == 0 and int(st_off.surrogate_evaluations.sum()) == 0
# On by default with delayed acceptance: multifidelity tempering (beta 0 until zeta = 1, then to 1).
for run in range(st_on.sizes["chain"]):  # each run's stages, the NaN after a shorter run's dropped
    beta, zeta = st_on.beta.values[run], st_on.zeta.values[run]
    beta, zeta = beta[~np.isnan(beta)], zeta[~np.isnan(zeta)]
    assert beta[0] == 0.0 and beta[-1] == 1.0 and (zeta[beta > 0] == 1.0).all(), (zeta, beta)
off_beta = st_off.beta.values
assert (off_beta[~np.isnan(off_beta)] == 1.0).all()
assert json.loads(xr.open_dataset(on, engine="h5netcdf").attrs["config"])["smc"]["surrogate_tempering"] is True
assert json.loads(xr.open_dataset(on, engine="h5netcdf").attrs["config"])["smc"]["coarse_grid"] == 4
assert json.loads(xr.open_dataset(off, engine="h5netcdf").attrs["config"])["smc"]["coarse_grid"] == 0
a = open_(on, "posterior").theta.stack(sample=("chain", "draw")).transpose("sample", ...).values
b = open_(off, "posterior").theta.stack(sample=("chain", "draw")).transpose("sample", ...).values
print("means", a.mean(0), b.mean(0), "sds", a.std(0), b.std(0))
assert (np.abs(a.mean(0) - b.mean(0)) < 0.5 * b.std(0)).all()
assert (np.abs(a.std(0) / b.std(0) - 1) < 0.3).all()
print("full evaluations", int(st_on.evaluations.sum()), "vs", int(st_off.evaluations.sum()))
assert st_on.evaluations.sum() < 0.8 * st_off.evaluations.sum()
)";
  const std::string cmd = "/usr/bin/python3 " + script.string() + " " + (dir / "on.h5").string() +
                          " " + (dir / "off.h5").string();
  CHECK(std::system(cmd.c_str()) == 0);
  // The posterior predictive is the full model's, not the surrogate's: cold full-grid re-solves.
  int checked = 0;
  const double worst = predictive_vs_cold(dir / "on.json", dir / "on.h5", 10, &checked);
  MESSAGE("posterior predictive vs cold re-solves: " << checked << " draws, max rel. difference " << worst);
  CHECK(checked >= 25);
  CHECK(worst < 1e-4);
}
