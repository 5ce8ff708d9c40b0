// `kessel calibrate` and `kessel pipeline` on several ranks (mpirun, as CI runs it on 2 cores):
// the same posterior bytes for (ranks, threads) = (1, 1), (1, 2), (2, 1), (2, 2) with delayed
// acceptance and multifidelity tempering on; a pipeline on 2 ranks stopped by a SIGTERM to rank 1 alone
// resumes on 1 rank to the bytes of an uninterrupted run; a rank killed by SIGKILL ends the job
// with a message and an intact checkpoint that a rerun resumes; a bad config ends every rank
// with exit code 2 and one message.
#include <doctest/doctest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <utility>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "../support/checkpoint.hpp"
#include "../support/cli.hpp"
#include "../support/pipeline.hpp"

namespace {

using namespace kessel::test;
using nlohmann::json;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// mpirun -n RANKS kessel ARGS..., started in the background with its output in `log`.
pid_t start_ranks(int ranks, const std::vector<std::string>& args, const fs::path& log, bool unbound = false) {
  const pid_t pid = fork();
  if (pid == 0) {
    if (!std::freopen(log.c_str(), "a", stdout) || !std::freopen(log.c_str(), "a", stderr)) _exit(99);
    std::vector<std::string> all = {KESSEL_MPIEXEC, "--oversubscribe", "--allow-run-as-root", "-n",
                                    std::to_string(ranks)};
    if (unbound) all.insert(all.end(), {"--bind-to", "none"});  // threads beyond one core per rank
    all.push_back(KESSEL_BINARY);
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(KESSEL_MPIEXEC, argv.data());
    _exit(98);
  }
  return pid;
}

int run_ranks(int ranks, const std::vector<std::string>& args, const fs::path& log, bool unbound = false) {
  return wait_exit(start_ranks(ranks, args, log, unbound));
}

// The pid of kessel's rank `rank` of the job that launcher `job` started (its child), from /proc;
// 0 while it has not started.
pid_t rank_pid(pid_t job, int rank) {
  const std::string wanted = "OMPI_COMM_WORLD_RANK=" + std::to_string(rank);
  for (const auto& e : fs::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::error_code ec;
    if (fs::read_symlink(e.path() / "exe", ec).string() != fs::path(KESSEL_BINARY).string()) continue;
    char state = 0;
    long ppid = 0, pgrp = 0;
    if (!proc_stat(static_cast<pid_t>(std::stol(name)), state, ppid, pgrp) || ppid != job) continue;
    const std::string env = slurp(e.path() / "environ");
    for (std::size_t at = 0; at < env.size(); at = env.find('\0', at) + 1) {
      if (env.compare(at, wanted.size() + 1, wanted + '\0') == 0) return static_cast<pid_t>(std::stol(name));
      if (env.find('\0', at) == std::string::npos) break;
    }
  }
  return 0;
}

// The bifurcation case on a usable grid (2 RCR outlets), with delayed acceptance on (auto: every
// 4th step) and multifidelity tempering (its default with it), 2 independent runs.
fs::path write_calibration(const fs::path& dir, int particles, const std::string& tag) {
  json m = json::parse(slurp(case_file("pulsatileFlow_bifurcationR_RCR_cycle_error.json")));
  m["simulation_parameters"] = {{"number_of_cardiac_cycles", 10},
                                {"number_of_time_pts_per_cardiac_cycle", 201},
                                {"absolute_tolerance", 1e-9}};
  const fs::path run = dir / tag;
  fs::create_directories(run);
  std::ofstream(run / "model.json") << m.dump(2);
  const json cfg = {{"model", "model.json"},
                    {"observations", {{"from_model", true}, {"snr", 100}}},
                    {"smc", {{"particles", particles}, {"seed", 11}, {"runs", 2}}},
                    {"output", "posterior.h5"}};
  std::ofstream(run / "calibrate.json") << cfg.dump(2);
  return run / "calibrate.json";
}

std::string calibration_bytes(const fs::path& config) {
  const fs::path run = config.parent_path();
  return slurp(run / "posterior.h5") + slurp(run / "posterior_map.json") + slurp(run / "posterior_mean.json");
}

// The evaluations the log gives rank r ("  rank r (node): T thread(s), N evaluations"), or −1.
long rank_evaluations(const std::string& log, int r) {
  const std::size_t at = log.find("  rank " + std::to_string(r) + " (");
  if (at == std::string::npos) return -1;
  const std::size_t comma = log.find("thread(s), ", at);
  return comma == std::string::npos ? -1 : std::stol(log.substr(comma + 11));
}

}  // namespace

TEST_CASE("the same posterior bytes on (ranks, threads) = (1, 1), (1, 2), (2, 1), (2, 2)") {
  const fs::path dir = scratch_dir("dist_bytes");
  std::vector<std::string> bytes;
  for (const auto& [ranks, threads] : std::vector<std::pair<int, int>>{{1, 1}, {1, 2}, {2, 1}, {2, 2}}) {
    std::string tag = "r";
    tag += std::to_string(ranks);
    tag += 't';
    tag += std::to_string(threads);
    const fs::path config = write_calibration(dir, 600, tag), log = dir / (tag + ".log");
    const std::vector<std::string> args = {"calibrate", config.string(), "--threads", std::to_string(threads)};
    const int code = ranks == 1 ? run_kessel(args[0] + " " + args[1] + " --threads " + args[3], dir / tag).exit_code
                                : run_ranks(ranks, args, log, threads > 1);
    const std::string out = ranks == 1 ? slurp(dir / (tag + ".stdout")) : slurp(log);
    INFO(tag, "\n", out);
    REQUIRE(code == 0);
    CHECK(out.find("screened out") != std::string::npos);  // delayed acceptance was on
    if (ranks == 2) {
      CHECK(out.find("2 ranks × " + std::to_string(threads) + " thread(s)") != std::string::npos);
      CHECK(rank_evaluations(out, 1) > 100);  // rank 1 took its share
    }
    bytes.push_back(calibration_bytes(config));
  }
  CHECK(bytes[0].size() > 1000);
  CHECK(bytes[0] == bytes[1]);
  CHECK(bytes[0] == bytes[2]);
  CHECK(bytes[0] == bytes[3]);
}

TEST_CASE("a pipeline on 2 ranks stopped by SIGTERM to rank 1 resumes on 1 rank to the same bytes") {
  const fs::path dir = scratch_dir("dist_pipeline"), work = dir / "work", reference = dir / "reference";
  const fs::path config = write_config(dir, {{"smc", {{"particles", 400}}}});
  setenv("KESSEL_REPORT_PYTHON", "/nonexistent/python3", 1);  // no report: tested elsewhere
  REQUIRE(pipeline(config, reference, "reference").exit_code == 0);
  const auto outputs = [](const fs::path& w) {
    return slurp(w / "1-smc-geometric/posterior.h5") + slurp(w / "3-optimization/optimized_model.json") +
           slurp(w / "4-smc-optimized/posterior.h5");
  };
  const pid_t job = start_ranks(2, {"pipeline", config.string(), "--workdir", work.string(), "--threads", "1"},
                                dir / "ranks.log");
  REQUIRE(wait_for_checkpoint_file(work / "1-smc-geometric" / "checkpoint.bin", 2));
  const pid_t rank1 = rank_pid(job, 1);
  REQUIRE(rank1 > 0);
  kill(rank1, SIGTERM);
  const int code = wait_exit(job);
  INFO(slurp(dir / "ranks.log"));
  CHECK(code == 75);
  CHECK_FALSE(fs::exists(work / "1-smc-geometric/posterior.h5"));  // stopped inside run 1
  const CommandResult r = pipeline(config, work, "resumed");
  INFO(r.out, r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(r.out.find("resuming from checkpoint") != std::string::npos);
  CHECK(outputs(work) == outputs(reference));
  unsetenv("KESSEL_REPORT_PYTHON");
}

TEST_CASE("a rank killed by SIGKILL ends the job with a message, and the checkpoint resumes") {
  const fs::path dir = scratch_dir("dist_kill");
  const fs::path reference = write_calibration(dir, 3000, "reference"), config = write_calibration(dir, 3000, "killed");
  REQUIRE(run_kessel("calibrate " + reference.string() + " --threads 2", dir / "reference").exit_code == 0);
  const fs::path checkpoint = config.parent_path() / "checkpoint.bin", log = dir / "ranks.log";
  const pid_t job = start_ranks(2, {"calibrate", config.string(), "--threads", "1", "--checkpoint", checkpoint.string()}, log);
  REQUIRE(wait_for_checkpoint_file(checkpoint, 2));
  const pid_t rank1 = rank_pid(job, 1);
  REQUIRE(rank1 > 0);
  kill(rank1, SIGKILL);
  const auto t0 = Clock::now();
  const int code = wait_exit(job);
  const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  const std::string out = slurp(log);
  INFO(out);
  CHECK(code != 0);
  CHECK(seconds < 30.0);
  CHECK(out.find("rank 1") != std::string::npos);
  CHECK(out.find("signal 9") != std::string::npos);
  REQUIRE(kessel::io::read_smc_checkpoint(checkpoint.string()).has_value());  // intact
  const CommandResult r =
      run_kessel("calibrate " + config.string() + " --threads 2 --checkpoint " + checkpoint.string(), dir / "rerun");
  INFO(r.out, r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(r.out.find("resuming from checkpoint") != std::string::npos);
  CHECK(calibration_bytes(config) == calibration_bytes(reference));
}

TEST_CASE("a bad config ends every rank with exit code 2 and one message") {
  const fs::path dir = scratch_dir("dist_bad");
  std::ofstream(dir / "calibrate.json") << R"({"model": "missing.json", "smc": {"particles": 50.5}})";
  const int code = run_ranks(2, {"calibrate", (dir / "calibrate.json").string()}, dir / "ranks.log");
  const std::string out = slurp(dir / "ranks.log");
  INFO(out);
  CHECK(code == 2);
  std::size_t messages = 0;
  for (std::size_t at = out.find("kessel: "); at != std::string::npos; at = out.find("kessel: ", at + 1)) ++messages;
  CHECK(messages == 1);
  CHECK(out.find("missing.json") != std::string::npos);
}

// The multi-node SLURM script with a stub srun that starts the ranks with mpirun (which passes
// SIGUSR1 on to every rank, as srun does): the time-limit signal stops both ranks with 75, the job
// requeues, and the requeued job resumes and finishes.
TEST_CASE("the multi-node SLURM script stops every rank at the time limit and requeues") {
  const fs::path dir = scratch_dir("dist_slurm"), work = dir / "work", bin = dir / "bin";
  const fs::path config = write_config(dir, {{"smc", {{"particles", 300}}}});
  fs::create_directories(bin);
  std::ofstream(bin / "scontrol") << "#!/bin/sh\necho \"$@\" >> " << (dir / "scontrol.log").string() << "\n";
  std::ofstream(bin / "srun") << "#!/bin/sh\nn=1\nwhile [ $# -gt 0 ]; do case \"$1\" in --ntasks=*) n=${1#--ntasks=}; "
                                 "shift;; --*) shift;; *) break;; esac; done\nexec "
                              << KESSEL_MPIEXEC << " --oversubscribe --allow-run-as-root -n \"$n\" \"$@\"\n";
  for (const char* f : {"scontrol", "srun"}) fs::permissions(bin / f, fs::perms::owner_all);
  const fs::path script = fs::weakly_canonical(test_data("../../examples/slurm/kessel_pipeline_ranks.sbatch"));
  const std::string env = "SLURM_JOB_ID=43 SLURM_NTASKS=2 SLURM_CPUS_PER_TASK=1 KESSEL_REPORT_PYTHON=/nonexistent "
                          "KESSEL=" + std::string(KESSEL_BINARY) + " PATH=" + bin.string() + ":$PATH";
  const std::string job = env + " bash " + script.string() + " " + config.string() + " " + work.string();
  const pid_t pid = fork();
  if (pid == 0) {
    const std::string log = (dir / "job.log").string();
    if (!std::freopen(log.c_str(), "a", stdout) || !std::freopen(log.c_str(), "a", stderr)) _exit(99);
    execl("/bin/sh", "sh", "-c", ("exec env " + job).c_str(), static_cast<char*>(nullptr));
    _exit(98);
  }
  ChildGuard child{pid};
  REQUIRE(wait_for_checkpoint_file(work / "1-smc-geometric" / "checkpoint.bin", 2));
  kill(child.pid, SIGUSR1);  // what SLURM sends to the batch script before the limit
  CHECK(wait_exit(std::exchange(child.pid, 0)) == 0);
  INFO(slurp(dir / "job.log"));
  CHECK(slurp(dir / "job.log").find("2 rank(s) × 1 thread(s) with srun") != std::string::npos);
  CHECK(slurp(dir / "job.log").find("2 ranks × 1 thread(s)") != std::string::npos);
  CHECK(slurp(dir / "scontrol.log") == "requeue 43\n");
  CHECK_FALSE(fs::exists(work / "1-smc-geometric/posterior.h5"));
  CHECK(std::system((job + " >> " + (dir / "job.log").string() + " 2>&1").c_str()) == 0);
  CHECK(fs::exists(work / "4-smc-optimized/posterior.h5"));
  CHECK(slurp(dir / "job.log").find("resuming from checkpoint") != std::string::npos);
}
