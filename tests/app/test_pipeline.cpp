// `kessel pipeline` end to end on a small network (inflow, one junction, two RCR outlets) whose
// "high-fidelity" model is a surrogate with junction losses and perturbed vessels: the final
// posterior covers the surrogate's Windkessel values, the optimized 0D model is closer to the
// surrogate than the geometric one, reruns skip finished stages, killed and stopped runs resume
// to the bytes of an uninterrupted run, the external and command modes hand over to a 3D job,
// and bad configs, results or workdirs are refused with exit code 2.
#include <doctest/doctest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <thread>
#include <utility>

#include <nlohmann/json.hpp>

#include "../support/checkpoint.hpp"
#include "../support/cli.hpp"
#include "../support/pipeline.hpp"
#include "app/high_fidelity.hpp"
#include "app/pipeline_config.hpp"
#include "io/smc_checkpoint.hpp"
#include "io/svzerod_model.hpp"

namespace {

using namespace kessel::test;
using nlohmann::json;
namespace fs = std::filesystem;

// ln(Rp + Rd) of the surrogate's outlets: the truth behind the synthetic data.
std::vector<double> true_theta() {
  const json s = json::parse(slurp(test_data("pipeline/surrogate.json")));
  std::vector<double> theta;
  for (const auto& bc : s.at("boundary_conditions"))
    if (bc.at("bc_type") == "RCR")
      theta.push_back(std::log(bc.at("bc_values").at("Rp").get<double>() + bc.at("bc_values").at("Rd").get<double>()));
  return theta;
}

// Posterior mean and sd per parameter and a root attribute, read with Debian's h5py.
json read_posterior(const fs::path& file, const fs::path& dir) {
  const fs::path script = dir / "read.py", out = dir / "posterior.json";
  std::ofstream(script) << "import h5py, json, sys\n"
                           "f = h5py.File(sys.argv[1], 'r')\n"
                           "t = f['posterior/theta'][()].reshape(-1, f['posterior/theta'].shape[2])\n"
                           "a = f.attrs.get('high_fidelity_mode', '')\n"
                           "json.dump({'mean': t.mean(axis=0).tolist(), 'sd': t.std(axis=0).tolist(),\n"
                           "           'mode': a.decode() if isinstance(a, bytes) else str(a)}, open(sys.argv[2], 'w'))\n";
  const std::string cmd = "/usr/bin/python3 " + script.string() + " " + file.string() + " " + out.string();
  REQUIRE(std::system(cmd.c_str()) == 0);
  return json::parse(slurp(out));
}

// Waits until the run-1 checkpoint holds at least `stage` completed stages.
bool wait_for_checkpoint(const fs::path& workdir, int stage) {
  return wait_for_checkpoint_file(workdir / "1-smc-geometric" / "checkpoint.bin", stage);
}

std::string outputs(const fs::path& workdir) {
  return slurp(workdir / "1-smc-geometric/posterior.h5") + slurp(workdir / "3-optimization/optimized_model.json") +
         slurp(workdir / "4-smc-optimized/posterior.h5");
}

}  // namespace

TEST_CASE("pipeline: recovers the truth, improves the 0D model, and a rerun skips every stage") {
  const fs::path dir = scratch_dir("pipeline_full"), work = dir / "work";
  const fs::path config = write_config(dir);
  const CommandResult r = pipeline(config, work, "run1");
  INFO(r.out, r.err);
  REQUIRE(r.exit_code == 0);
  const json errors = json::parse(slurp(work / "3-optimization/errors.json"));
  const double p0 = errors["geometric"]["epsilon_P_max"], p1 = errors["optimized"]["epsilon_P_max"];
  const double q0 = errors["geometric"]["epsilon_Q_max"], q1 = errors["optimized"]["epsilon_Q_max"];
  CHECK(p0 > 1e-3);  // the surrogate differs from the geometric model (by design ~0.3-0.5 %)
  CHECK(p1 < 0.5 * p0);
  CHECK(q1 < 0.5 * q0);
  CHECK(p1 < 0.01);  // the paper's "optimized 0D within ~1 %"
  CHECK(q1 < 0.01);
  const auto truth = true_theta();
  for (const char* run : {"1-smc-geometric", "4-smc-optimized"}) {
    const json post = read_posterior(work / run / "posterior.h5", dir);
    for (std::size_t k = 0; k < truth.size(); ++k) {
      INFO(run, " parameter ", k);
      CHECK(std::fabs(post["mean"][k].get<double>() - truth[k]) < 4.0 * post["sd"][k].get<double>());
    }
    if (std::string(run) == "4-smc-optimized") CHECK(post["mode"] == "surrogate");
  }
  CHECK(slurp(work / "2-high-fidelity/results.json").find("SURROGATE") != std::string::npos);
  const std::string before = outputs(work);
  const auto stamp = fs::last_write_time(work / "4-smc-optimized/posterior.h5");
  const CommandResult again = pipeline(config, work, "run2");
  REQUIRE(again.exit_code == 0);
  std::size_t skipped = 0;
  for (std::size_t at = 0; (at = again.out.find("unchanged, skipped", at)) != std::string::npos; ++at) ++skipped;
  CHECK(skipped == 4);
  CHECK(outputs(work) == before);
  CHECK(fs::last_write_time(work / "4-smc-optimized/posterior.h5") == stamp);
}

// The general problem through all four stages: outlet parameters by name with a normal prior,
// a waveform with its own σ; the posteriors cover the surrogate's values (= the file's here),
// and the waveform's predictive has its own time dimension.
TEST_CASE("pipeline: a parameter list and waveform data run through every stage") {
  const fs::path dir = scratch_dir("pipeline_list"), work = dir / "work";
  const json parameters = json::array(
      {{{"block", "RCR_0"}, {"name", "Rd"}, {"transform", "log"}, {"prior", {{"type", "uniform"}, {"lower", 8.5}, {"upper", 10.5}}}},
       {{"block", "RCR_1"}, {"name", "Rd"}, {"transform", "log"}, {"prior", {{"type", "uniform"}, {"lower", 7.0}, {"upper", 9.0}}}},
       {{"block", "RCR_1"}, {"name", "C"}, {"transform", "log"}, {"prior", {{"type", "normal"}, {"mean", -7.2}, {"sd", 0.5}}}}});
  const json loaded = json::parse(slurp(test_data("pipeline/geometric.json")));
  const auto model = kessel::io::load_model(loaded, "geometric");
  const std::string p_in = model.model->pressure_name(0);
  json quantities = json::array(
      {{{"variable", p_in}, {"stat", "waveform"}, {"times", {0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7}}, {"sigma", 150.0}}});
  for (const char* outlet : {"RCR_0", "RCR_1"}) {  // the split between the outlets
    const int node = model.model->element(model.model->element_index(outlet)).inlet_nodes()[0];
    quantities.push_back({{"variable", model.model->flow_name(node)}, {"stat", "mean"}});
  }
  const fs::path config = write_config(dir, {{"parameters", parameters}, {"observations", {{"quantities", quantities}}}});
  const CommandResult r = pipeline(config, work, "run");
  INFO(r.out, r.err);
  REQUIRE(r.exit_code == 0);
  const std::vector<double> truth = {std::log(14964.0), std::log(3163.0), std::log(0.00060244)};
  // The geometric model's ≈ 0.3 % pressure error biases run 1 at this σ; the optimized one not.
  for (const auto& [run, within] : {std::pair{"1-smc-geometric", 10.0}, std::pair{"4-smc-optimized", 4.0}}) {
    const json post = read_posterior(work / run / "posterior.h5", dir);
    for (std::size_t k = 0; k < truth.size(); ++k) {
      INFO(run, " parameter ", k, " mean ", post["mean"][k], " sd ", post["sd"][k]);
      CHECK(std::fabs(post["mean"][k].get<double>() - truth[k]) < within * post["sd"][k].get<double>());
    }
  }
  const fs::path script = dir / "shape.py";
  std::ofstream(script) << "import h5py, sys\n"
                           "f = h5py.File(sys.argv[1], 'r')\n"
                           "assert f['posterior_predictive/waveform_0'].shape[2] == 8, f['posterior_predictive/waveform_0'].shape\n"
                           "assert list(f['posterior/parameter'][:].astype(str)) == ['RCR_0.Rd', 'RCR_1.Rd', 'RCR_1.C']\n";
  CHECK(std::system(("/usr/bin/python3 " + script.string() + " " + (work / "4-smc-optimized/posterior.h5").string()).c_str()) == 0);
}

TEST_CASE("pipeline: a change of the optimization settings redoes only the stages after it") {
  const fs::path dir = scratch_dir("pipeline_change"), work = dir / "work";
  REQUIRE(pipeline(write_config(dir), work, "first").exit_code == 0);
  const std::string run1 = slurp(work / "1-smc-geometric/posterior.h5");
  const CommandResult r = pipeline(write_config(dir, {{"optimization", {{"maximum_iterations", 3}}}}), work, "second");
  INFO(r.out, r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(r.out.find("[1-smc-geometric] unchanged, skipped") != std::string::npos);
  CHECK(r.out.find("[2-high-fidelity] unchanged, skipped") != std::string::npos);
  CHECK(r.out.find("[3-optimization] unchanged") == std::string::npos);
  CHECK(slurp(work / "1-smc-geometric/posterior.h5") == run1);
  CHECK(json::parse(slurp(work / "3-optimization/stage.json"))["iterations"] == 3);

  // Surrogate results never pass for 3D ones: switching to external sets them aside and waits.
  const CommandResult ext = pipeline(write_config(dir, {{"optimization", {{"maximum_iterations", 3}}},
                                                        {"high_fidelity", {{"mode", "external"}, {"model", nullptr}}}}),
                                     work, "external");
  CHECK(ext.exit_code == 75);
  CHECK(ext.out.find("[1-smc-geometric] unchanged, skipped") != std::string::npos);
  CHECK_FALSE(fs::exists(work / "2-high-fidelity/results.json"));
  bool aside = false;
  for (const auto& e : fs::directory_iterator(work / "2-high-fidelity"))
    aside = aside || (e.path().filename().string().rfind("results.stale-", 0) == 0 &&
                      slurp(e.path()).find("SURROGATE") != std::string::npos);
  CHECK(aside);
}

TEST_CASE("pipeline: SIGKILL and SIGTERM mid-SMC resume to the bytes of an uninterrupted run") {
  const fs::path dir = scratch_dir("pipeline_kill"), work = dir / "work";
  const fs::path config = write_config(dir, {{"smc", {{"particles", 300}}}});
  REQUIRE(pipeline(config, work, "reference").exit_code == 0);
  const std::string reference = outputs(work);
  for (int signal : {SIGKILL, SIGTERM}) {
    INFO("signal ", signal);
    fs::remove_all(work);
    ChildGuard child{start_pipeline(config, work)};
    REQUIRE(wait_for_checkpoint(work, 2));
    kill(child.pid, signal);
    const int code = wait_exit(std::exchange(child.pid, 0));
    if (signal == SIGKILL) CHECK(code == -SIGKILL);
    else CHECK(code == 75);
    CHECK_FALSE(fs::exists(work / "1-smc-geometric/posterior.h5"));  // stopped inside run 1
    const CommandResult r = pipeline(config, work, "resumed");
    INFO(r.out, r.err);
    REQUIRE(r.exit_code == 0);
    CHECK(r.out.find("resuming from checkpoint") != std::string::npos);
    CHECK(outputs(work) == reference);
  }
}

TEST_CASE("pipeline: SIGTERM during the surrogate's solve or the optimization ends the stage at its next cycle or iteration") {
  const fs::path dir = scratch_dir("pipeline_stop_stage");
  // A surrogate with 2·10^5 steps per cycle (seconds per cycle), and an optimization that never
  // meets its tolerances (0) on 10^5 resampled points: each runs far longer than the test.
  json slow = json::parse(slurp(test_data("pipeline/surrogate.json")));
  slow["simulation_parameters"]["number_of_time_pts_per_cardiac_cycle"] = 200000;
  std::ofstream(dir / "slow_surrogate.json") << slow.dump();
  const json endless = {{"maximum_iterations", 1000000}, {"tolerance_gradient", 0}, {"tolerance_increment", 0},
                        {"number_of_samples", 100000}};
  const struct {
    json changes;
    const char* stage;
    const char* started;  // in the stage's log
    const char* left_out;
  } cases[] = {{{{"high_fidelity", {{"model", (dir / "slow_surrogate.json").string()}}}}, "2-high-fidelity", "SURROGATE mode",
                "results.json"},
               {{{"optimization", endless}}, "3-optimization", "iteration   1", "optimized_model.json"}};
  for (const auto& k : cases) {
    INFO(k.stage);
    const fs::path work = dir / (std::string("work-") + k.stage);
    ChildGuard child{start_pipeline(write_config(dir, k.changes), work)};
    REQUIRE(wait_until([&] { return slurp(work / k.stage / "log.txt").find(k.started) != std::string::npos; }, 120));
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    const auto t0 = std::chrono::steady_clock::now();
    kill(child.pid, SIGTERM);
    CHECK(wait_exit(std::exchange(child.pid, 0)) == 75);
    CHECK(std::chrono::steady_clock::now() - t0 < std::chrono::seconds(10));
    CHECK(slurp(dir / "background.log").find(std::string("during ") + k.stage) != std::string::npos);
    CHECK_FALSE(fs::exists(work / k.stage / "stage.json"));
    CHECK_FALSE(fs::exists(work / k.stage / k.left_out));
  }
}

TEST_CASE("pipeline: external mode stops with 75 until the results exist, refusing bad ones") {
  const fs::path dir = scratch_dir("pipeline_external"), work = dir / "work";
  const fs::path config = write_config(dir, {{"high_fidelity", {{"mode", "external"}, {"model", nullptr}}}});
  CommandResult r = pipeline(config, work, "wait");
  INFO(r.out, r.err);
  REQUIRE(r.exit_code == 75);
  const fs::path hf = work / "2-high-fidelity";
  CHECK(r.err.find("waiting for high-fidelity results") != std::string::npos);
  CHECK(r.err.find((hf / "results.json").string()) != std::string::npos);
  // rcrt.dat: 2, then per outlet 2, Rp, C, Rd and two (t, Pd) pairs, as in map_model.json.
  std::ifstream rcrt(hf / "rcrt.dat");
  int points = 0;
  rcrt >> points;
  CHECK(points == 2);
  const json map = json::parse(slurp(hf / "map_model.json"));
  for (const auto& bc : map.at("boundary_conditions")) {
    if (bc.at("bc_type") != "RCR") continue;
    double n, Rp, C, Rd, t0, p0, t1, p1;
    rcrt >> n >> Rp >> C >> Rd >> t0 >> p0 >> t1 >> p1;
    CHECK(n == 2);
    CHECK(Rp == bc.at("bc_values").at("Rp").get<double>());
    CHECK(C == bc.at("bc_values").at("C").get<double>());
    CHECK(Rd == bc.at("bc_values").at("Rd").get<double>());
    CHECK(t0 == 0.0);
    CHECK(t1 > 0.0);
  }
  CHECK(pipeline(config, work, "still").exit_code == 75);

  json results = results_for_request(work);
  const std::string var = results["y"].begin().key();
  json bad = results;
  bad["y"][var][5] = nullptr;  // a non-finite sample
  std::ofstream(hf / "results.json") << bad.dump();
  r = pipeline(config, work, "nonfinite");
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("results.json: y." + var + "[5]: must be a finite number") != std::string::npos);
  CHECK_FALSE(fs::exists(work / "3-optimization/optimized_model.json"));
  bad = results;
  bad["y"].erase(var);
  bad["dy"].erase(var);
  std::ofstream(hf / "results.json") << bad.dump();
  r = pipeline(config, work, "missing");
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("results.json: y: missing samples for variable '" + var + "'") != std::string::npos);
  CHECK_FALSE(fs::exists(work / "3-optimization/optimized_model.json"));

  // A 3D probe the 0D model does not have: left out of the optimization, not an error.
  results["y"]["pressure:probe_3d"] = results["y"][var];
  results["dy"]["pressure:probe_3d"] = results["dy"][var];
  std::ofstream(hf / "results.json") << results.dump();
  r = pipeline(config, work, "resume");
  REQUIRE(r.exit_code == 0);
  CHECK(r.out.find("[1-smc-geometric] unchanged, skipped") != std::string::npos);
  CHECK(slurp(work / "3-optimization/log.txt").find("2 series of variables the 0D model does not have") !=
        std::string::npos);
  CHECK_FALSE(fs::exists(hf / "WAITING"));

  // Results replaced by bad ones after a finished run: refused, and no later output changes.
  const std::string finished = outputs(work) + slurp(work / "3-optimization/stage.json");
  bad = results;
  bad["y"][var][7] = "NaN";
  std::ofstream(hf / "results.json") << bad.dump();
  r = pipeline(config, work, "replaced");
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("y." + var + "[7]: must be a finite number") != std::string::npos);
  CHECK(outputs(work) + slurp(work / "3-optimization/stage.json") == finished);
  std::ofstream(hf / "results.json") << results.dump();
  r = pipeline(config, work, "restored");
  CHECK(r.exit_code == 0);
  CHECK(r.out.find("[3-optimization] unchanged, skipped") != std::string::npos);

  // A new first run (another seed) moves the MAP: the old results no longer answer the request.
  const fs::path reseeded = write_config(dir, {{"high_fidelity", {{"mode", "external"}, {"model", nullptr}}},
                                               {"smc", {{"seed", 4}}}});
  r = pipeline(reseeded, work, "reseeded");
  CHECK(r.exit_code == 75);
  CHECK_FALSE(fs::exists(hf / "results.json"));
  std::size_t stale = 0;
  for (const auto& e : fs::directory_iterator(hf)) stale += e.path().filename().string().rfind("results.stale-", 0) == 0;
  CHECK(stale == 1);
}

TEST_CASE("pipeline: command mode runs the user's command with the request's paths") {
  const fs::path dir = scratch_dir("pipeline_command"), work = dir / "work";
  // First a failing command: exit 1, nothing after stage 2.
  fs::path config = write_config(dir, {{"high_fidelity", {{"mode", "command"}, {"model", nullptr}, {"command", "exit 3"}}}});
  CommandResult r = pipeline(config, work, "fails");
  CHECK(r.exit_code == 1);
  CHECK(r.err.find("high_fidelity.command failed (status 3)") != std::string::npos);
  // Then a "3D job" that copies prepared results to {results} after checking {rcrt} exists.
  const fs::path prepared = dir / "prepared.json";
  std::ofstream(prepared) << results_for_request(work).dump();
  const std::string cmd = "test -s {rcrt} && test -s {map_model} && cp " + prepared.string() + " {results}";
  // A stop request while the command runs: passed on to it, exit 75.
  const fs::path started = dir / "started";
  config = write_config(dir, {{"high_fidelity", {{"mode", "command"}, {"model", nullptr},
                                                 {"command", "touch " + started.string() + " && sleep 60"}}}});
  ChildGuard child{start_pipeline(config, work)};
  for (int k = 0; k < 30000 && !fs::exists(started); ++k) std::this_thread::sleep_for(std::chrono::milliseconds(2));
  REQUIRE(fs::exists(started));
  const auto t0 = std::chrono::steady_clock::now();
  kill(child.pid, SIGTERM);
  CHECK(wait_exit(std::exchange(child.pid, 0)) == 75);
  CHECK(std::chrono::steady_clock::now() - t0 < std::chrono::seconds(30));  // sleep 60 was ended
  config = write_config(dir, {{"high_fidelity", {{"mode", "command"}, {"model", nullptr}, {"command", cmd}}}});
  r = pipeline(config, work, "works");
  INFO(r.out, r.err);
  CHECK(r.exit_code == 0);
  CHECK(fs::exists(work / "4-smc-optimized/posterior.h5"));
}

TEST_CASE("pipeline: bad configs and foreign workdirs are refused with exit code 2, nothing written") {
  const fs::path dir = scratch_dir("pipeline_bad"), work = dir / "work";
  const struct {
    json changes;
    std::string message;
  } cases[] = {
      {{{"high_fidelity", nullptr}}, "high_fidelity: missing required stage setting"},
      {{{"optimization", nullptr}}, "optimization: missing required stage setting"},
      {{{"high_fidelity", {{"mode", "magic"}}}}, "high_fidelity.mode: must be"},
      {{{"high_fidelity", {{"mode", "surrogate"}, {"model", nullptr}}}}, "high_fidelity.model: missing required setting"},
      {{{"high_fidelity", {{"mode", "command"}, {"model", nullptr}}}}, "high_fidelity.command: missing required setting"},
      {{{"optimization", {{"maximum_iterations", 0}}}}, "optimization.maximum_iterations: must be >= 1"},
      {{{"optimization", {{"no_such_thing", 1}}}}, "optimization.no_such_thing: unknown calibration parameter"},
      {{{"smc_geometric", {{"partcles", 10}}}}, "smc_geometric.partcles: unknown key"},
      {{{"output", "x.h5"}}, "output: unknown key"},
      {{{"observations", {{"snr", -1}}}}, "observations.snr: must be > 0"},
      {{{"model", "no_model.json"}}, "model: '" + (dir / "no_model.json").string() + "' does not exist"},
      {{{"high_fidelity", {{"mode", "surrogate"}, {"model", "."}}}}, "high_fidelity.model: '" + dir.string() + "/' is a folder"},
      {{{"observations", {{"from_model", "none.json"}}}},
       "observations.from_model: '" + (dir / "none.json").string() + "' does not exist"},
      {{{"smc_geometric", {{"ess_target", 1.5}}}}, "smc_geometric.ess_target: must lie in (0, 1)"},
      {{{"smc_optimized", {{"particles", 1}}}}, "smc_optimized.particles: 1 particles leave fewer than 2"},
      {{{"smc_geometric", {{"kernel", "magic"}}}}, "smc_geometric.kernel: unknown kernel"},
      {{{"parameters", json::array({{{"block", "branch1_seg0"}, {"name", "R_poiseuille"}, {"transform", "log_scale"},
                                      {"prior", {{"type", "uniform"}, {"lower", -1}, {"upper", 1}}}}})}},
       "parameters[0]: 'branch1_seg0' is a vessel or junction, whose parameters the optimization (stage 3"},
      {{{"parameters", json::array({{{"block", "RCR_0"}, {"name", "Rq"}, {"transform", "log"},
                                      {"prior", {{"type", "uniform"}, {"lower", 7}, {"upper", 9}}}}})}},
       "parameters[0].name: 'RCR_0' has no parameter 'Rq'"},
      // Stage 3 cannot fit valves and chambers: said before the first SMC.
      {{{"model", case_file("valve_tanh.json").string()}},
       "model: block 'valve' of type ValveTanh has no parameter Jacobian"},
  };
  for (const auto& c : cases) {
    const fs::path config = write_config(dir, c.changes);
    const CommandResult r = pipeline(config, work, "bad");
    INFO(c.message, " | ", r.err);
    CHECK(r.exit_code == 2);
    CHECK(r.err.find("pipeline.json: " + c.message) != std::string::npos);
    CHECK_FALSE(fs::exists(work));
  }
  // A surrogate that lacks one of the geometric model's outlets.
  json surrogate = json::parse(slurp(test_data("pipeline/surrogate.json")));
  surrogate["boundary_conditions"][2]["bc_name"] = "RCR_9";
  for (auto& v : surrogate["vessels"])
    if (v.contains("boundary_conditions") && v["boundary_conditions"].value("outlet", "") == "RCR_1")
      v["boundary_conditions"]["outlet"] = "RCR_9";
  std::ofstream(dir / "renamed.json") << surrogate.dump();
  CommandResult renamed = pipeline(write_config(dir, {{"high_fidelity", {{"model", (dir / "renamed.json").string()}}}}), work, "renamed");
  CHECK(renamed.exit_code == 2);
  CHECK(renamed.err.find("high_fidelity.model: " + (dir / "renamed.json").string() + " has no RCR outlet 'RCR_1'") != std::string::npos);
  CHECK_FALSE(fs::exists(work));

  // A folder that kessel did not create, and a workdir that belongs to another config.
  fs::create_directories(work);
  std::ofstream(work / "notes.txt") << "mine";
  CommandResult r = pipeline(write_config(dir), work, "foreign");
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("not empty and was not created by kessel pipeline") != std::string::npos);
  fs::remove(work / "notes.txt");
  const fs::path other = dir / "other";
  fs::create_directories(other);
  const fs::path other_config = write_config(other, {{"smc", {{"particles", 100}}}});
  REQUIRE(pipeline(other_config, work, "owner").exit_code == 0);
  const std::string manifest = slurp(work / "kessel-pipeline.json");
  const std::string posterior = slurp(work / "4-smc-optimized/posterior.h5");
  r = pipeline(write_config(dir), work, "intruder");
  CHECK(r.exit_code == 2);
  CHECK(r.err.find("belongs to another config") != std::string::npos);
  CHECK(slurp(work / "kessel-pipeline.json") == manifest);
  CHECK(slurp(work / "4-smc-optimized/posterior.h5") == posterior);
}

TEST_CASE("pipeline: the SLURM script forwards the time-limit signal and requeues on exit 75") {
  const fs::path dir = scratch_dir("pipeline_slurm"), work = dir / "work", bin = dir / "bin";
  const fs::path config = write_config(dir, {{"smc", {{"particles", 300}}}});
  fs::create_directories(bin);
  std::ofstream(bin / "scontrol") << "#!/bin/sh\necho \"$@\" >> " << (dir / "scontrol.log").string() << "\n";
  fs::permissions(bin / "scontrol", fs::perms::owner_all);
  const fs::path script = fs::weakly_canonical(test_data("../../examples/slurm/kessel_pipeline.sbatch"));
  const std::string env = "SLURM_JOB_ID=42 SLURM_CPUS_PER_TASK=2 KESSEL=" + std::string(KESSEL_BINARY) +
                          " PATH=" + bin.string() + ":$PATH";
  const std::string job = env + " bash " + script.string() + " " + config.string() + " " + work.string();
  const pid_t pid = fork();
  if (pid == 0) {
    const std::string log = (dir / "job.log").string();
    if (!std::freopen(log.c_str(), "a", stdout) || !std::freopen(log.c_str(), "a", stderr)) _exit(99);
    execl("/bin/sh", "sh", "-c", ("exec env " + job).c_str(), static_cast<char*>(nullptr));
    _exit(98);
  }
  ChildGuard child{pid};
  REQUIRE(wait_for_checkpoint(work, 2));
  kill(child.pid, SIGUSR1);  // what SLURM sends to the batch script before the limit
  CHECK(wait_exit(std::exchange(child.pid, 0)) == 0);
  INFO(slurp(dir / "job.log"));
  CHECK(slurp(dir / "scontrol.log") == "requeue 42\n");
  CHECK_FALSE(fs::exists(work / "1-smc-geometric/posterior.h5"));
  // The requeued job resumes and finishes.
  CHECK(std::system((job + " >> " + (dir / "job.log").string() + " 2>&1").c_str()) == 0);
  CHECK(fs::exists(work / "4-smc-optimized/posterior.h5"));
  CHECK(slurp(dir / "job.log").find("resuming from checkpoint") != std::string::npos);
}

TEST_CASE("pipeline config: the second run's seed is the first run's + 1 unless given") {
  const fs::path dir = scratch_dir("pipeline_seed");
  auto seeds = [&](const json& changes) {
    const auto cfg = kessel::app::read_pipeline_config(write_config(dir, changes).string(), 1);
    return std::make_pair(cfg.smc[0].value("seed", 0), cfg.smc[1].value("seed", 0));
  };
  CHECK(seeds({{"smc", {{"seed", 3}}}}) == std::make_pair(3, 4));
  CHECK(seeds({{"smc_geometric", {{"seed", 10}}}}) == std::make_pair(10, 11));
  CHECK(seeds({{"smc_optimized", {{"seed", 7}}}}) == std::make_pair(3, 7));
  CHECK(seeds({{"smc", {{"seed", nullptr}}}}).second == 2);  // the default seed 1, + 1
}
