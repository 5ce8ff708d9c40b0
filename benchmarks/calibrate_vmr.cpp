// calibrate_vmr — one `kessel calibrate` SMC run of 0104_0001 in-process: 10⁴ particles, SNR
// 100, synthetic data from the file's own values, 2 threads; and the speed-up from 1 to 2 threads.
//
//   calibrate_vmr [--particles N] [--scaling-particles M] [--model FILE] [--skip-scaling]
//                 [--problem paper|rcr15|branches] [--waste-free P] [--sweep K] [--process [--peer
//                 PATH]]
//
// --sweep K: instead, for seeds 1..K, one run of N particles with standard stages and one
// waste-free with chains of P states (default 10), alternating, 2 threads; reports per sampler
// the spread over seeds of the posterior means (in units of the pooled posterior sd) and of
// log Z, and that spread's variance times the CPU seconds of a run (accuracy per unit of work:
// lower is better), plus the mean log Z of each against the other's.
//
// Runs N particles with 2 threads (the target run), then M particles (default 2000) with 1 and
// with 2 threads for the speed-up (the same seed, so both make exactly the same evaluations).
// Problems: "paper" (default) θ = ln(Rp + Rd) per RCR outlet with the default observables;
// "rcr15": Rp, C and Rd of every RCR outlet on log transforms (15 parameters on 0104_0001,
// uniform priors ln(file value) ± 1), observed through min/max inlet pressure, the inlet
// pressure waveform at 10 phases and the mean flow into every outlet.
// --process [--peer PATH]: instead, `kessel calibrate` itself as a process at its default
// settings (N particles, default 10⁴ in 4 runs, synthetic data at SNR 100, seed 1, 2 threads),
// against the peer's run of the same model file (svZeroDSolver from scripts/build_peer.sh,
// default build/peer/svzerodsolver; its cycles as the file gives them, median wall time of 5
// runs) timed in the same benchmark run: the calibration's wall time in peer evaluations.
// "branches": a model's RESISTANCE outlets (0080_0001's 94) in four log-scale groups of R by
// branch: the vessels' names give each outlet's chain of branches from the inlet
// ("branch12_seg3" is branch 12); of each of the two branches the inlet splits into, the
// largest sub-branch's outlets are one group and the others another; priors U(−1, 1), the
// default observables (min and max inlet pressure, the mean flow into every outlet).
// Reports wall time, process CPU time, evaluations (of the full model; the delayed-acceptance
// surrogate's apart), CPU ms per full evaluation (surrogates included in the CPU), CPU ms per
// likelihood call of either kind, and stages; last line one JSON object.
#include <sys/resource.h>

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "app/windkessel_calibration.hpp"
#include "io/svzerod_model.hpp"
#include "peer_process.hpp"
#include "smc/prior.hpp"
#include "smc/sampler.hpp"

namespace {

using nlohmann::json;
using namespace kessel;

double process_cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

struct Run {
  int particles = 0, threads = 0, stages = 0;
  long evaluations = 0, surrogate_evaluations = 0;
  double wall = 0.0, cpu = 0.0;
  bool converged = false;
  Eigen::VectorXd mean, sd;  // posterior
  double log_evidence = 0.0;
};

// The chain of branches from the inlet down to element e (vessel names "branchK_segS" give K).
std::vector<std::string> branch_chain(const lpn::Model& model, int e) {
  std::vector<std::string> chain;
  for (; e >= 0; e = model.node_upstream(model.element(e).inlet_nodes()[0])) {
    if (model.category(e) == lpn::Category::kVessel) {
      const std::string& name = model.element(e).name();
      const std::string branch = name.substr(0, name.find("_seg"));
      if (chain.empty() || chain.back() != branch) chain.push_back(branch);
    }
    if (model.element(e).inlet_nodes().empty()) break;
  }
  return {chain.rbegin(), chain.rend()};
}

// The branches problem's parameters (see the header) for a model file.
void make_branches(const std::string& model, json& config) {
  const io::LoadedModel m = io::load_model_file(model);
  std::map<std::vector<std::string>, std::vector<std::string>> by_sub_branch;  // first 3 branches
  for (int e = 0; e < m.model->num_elements(); ++e) {
    if (std::string(m.model->element(e).type()) != "RESISTANCE") continue;
    std::vector<std::string> chain = branch_chain(*m.model, e);
    chain.resize(std::min<std::size_t>(chain.size(), 3));
    by_sub_branch[chain].push_back(m.model->element(e).name());
  }
  std::map<std::pair<std::vector<std::string>, bool>, std::vector<std::string>> groups;
  for (const auto& [key, outlets] : by_sub_branch) {
    const std::vector<std::string> branch(
        key.begin(), key.begin() + static_cast<long>(std::min<std::size_t>(key.size(), 2)));
    std::size_t largest = 0;
    for (const auto& [other, members] : by_sub_branch)
      if (std::equal(branch.begin(), branch.end(), other.begin(),
                     other.begin() + static_cast<long>(std::min(other.size(), branch.size()))))
        largest = std::max(largest, members.size());
    auto& g = groups[{branch, outlets.size() == largest}];
    g.insert(g.end(), outlets.begin(), outlets.end());
  }
  json parameters = json::array();
  for (const auto& [key, outlets] : groups)
    parameters.push_back({{"blocks", outlets},
                          {"name", "R"},
                          {"transform", "log_scale"},
                          {"prior", {{"type", "uniform"}, {"lower", -1.0}, {"upper", 1.0}}}});
  config["parameters"] = parameters;
}

// The rcr15 problem's parameters and observations for a model file.
void make_rcr15(const std::string& model, json& config) {
  const io::LoadedModel m = io::load_model_file(model);
  const lpn::ForwardModel fm(*m.model, m.settings);
  json parameters = json::array(), quantities = json::array();
  const std::string p_in = m.model->pressure_name(0);
  quantities.push_back({{"variable", p_in}, {"stat", "min"}});
  quantities.push_back({{"variable", p_in}, {"stat", "max"}});
  std::vector<double> times;
  for (int k = 0; k < 10; ++k) times.push_back(0.1 * k * m.settings.cardiac_period);
  quantities.push_back({{"variable", p_in}, {"stat", "waveform"}, {"times", times}});
  for (const auto& o : fm.windkessels()) {
    for (const auto& [name, index] : {std::pair{"Rp", o.Rp}, std::pair{"C", o.C}, std::pair{"Rd", o.Rd}}) {
      const double c = std::log(fm.defaults()[static_cast<std::size_t>(index)]);
      parameters.push_back({{"block", o.name}, {"name", name}, {"transform", "log"},
                            {"prior", {{"type", "uniform"}, {"lower", c - 1.0}, {"upper", c + 1.0}}}});
    }
    const int node = m.model->element(o.element).inlet_nodes()[0];
    quantities.push_back({{"variable", m.model->flow_name(node)}, {"stat", "mean"}});
  }
  config["parameters"] = parameters;
  config["observations"]["quantities"] = quantities;
}

// The calibration's config: synthetic data from the model at SNR 100, the problem's parameters
// and observations, N particles, the seed; every other setting at its default.
json problem_config(const std::string& model, const std::string& problem_kind, int particles,
                    int seed) {
  json config = {{"model", model},
                 {"observations", {{"from_model", true}, {"snr", 100}}},
                 {"smc", {{"particles", particles}, {"seed", seed}}}};
  if (problem_kind == "rcr15") make_rcr15(model, config);
  if (problem_kind == "branches") make_branches(model, config);
  return config;
}

Run calibrate(const std::string& model, const std::string& problem_kind, int particles, int threads,
              int seed = 1, int waste_free = -1) {
  json config = problem_config(model, problem_kind, particles, seed);
  if (waste_free >= 0) config["smc"]["waste_free"] = waste_free;
  const app::WindkesselCalibration problem(config, "calibrate_vmr", threads);
  const auto& cfg = problem.config();
  const smc::IndependentPrior prior = app::make_prior(cfg);
  Run r;
  r.particles = particles;
  r.threads = threads;
  const double cpu0 = process_cpu_seconds();
  const auto t0 = std::chrono::steady_clock::now();
  const smc::SmcResult result = smc::run(prior, problem, cfg.smc);
  r.wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.cpu = process_cpu_seconds() - cpu0;
  r.converged = result.converged();
  r.evaluations = result.state.evaluations();
  r.surrogate_evaluations = result.state.surrogate_evaluations();
  r.stages = result.state.stage;
  r.mean = result.particles().mean();
  r.sd = result.particles().covariance().diagonal().cwiseSqrt();
  r.log_evidence = result.log_evidence();
  return r;
}

void print(const Run& r) {
  std::printf("| %9d | %7d | %9.1f | %9.1f | %11ld | %11ld | %13.2f | %13.2f | %6d | %s |\n", r.particles,
              r.threads, r.wall, r.cpu, r.evaluations, r.surrogate_evaluations,
              1e3 * r.cpu / static_cast<double>(r.evaluations),
              1e3 * r.cpu / static_cast<double>(r.evaluations + r.surrogate_evaluations), r.stages,
              r.converged ? "yes" : "NO");
  std::fflush(stdout);
}

json to_json(const Run& r) {
  return {{"particles", r.particles}, {"threads", r.threads}, {"wall_s", r.wall}, {"cpu_s", r.cpu},
          {"evaluations", r.evaluations}, {"surrogate_evaluations", r.surrogate_evaluations},
          {"cpu_ms_per_evaluation", 1e3 * r.cpu / static_cast<double>(r.evaluations)},
          {"cpu_ms_per_call", 1e3 * r.cpu / static_cast<double>(r.evaluations + r.surrogate_evaluations)},
          {"stages", r.stages}, {"converged", r.converged}};
}

// Spread over seeds of one sampler's runs: sd of each posterior mean in pooled posterior sds
// (rms over the parameters), sd of log Z, and the mean CPU seconds and log Z.
struct Spread {
  double mean_sd = 0.0, logz_sd = 0.0, logz = 0.0, cpu = 0.0, evaluations = 0.0, surrogates = 0.0;
};

Spread spread(const std::vector<Run>& runs, const Eigen::VectorXd& pooled_sd) {
  const double n = static_cast<double>(runs.size());
  Spread s;
  Eigen::VectorXd m = Eigen::VectorXd::Zero(pooled_sd.size());
  for (const Run& r : runs) {
    m += r.mean / n;
    s.logz += r.log_evidence / n;
    s.cpu += r.cpu / n;
    s.evaluations += static_cast<double>(r.evaluations) / n;
    s.surrogates += static_cast<double>(r.surrogate_evaluations) / n;
  }
  double v = 0.0, vz = 0.0;
  for (const Run& r : runs) {
    v += ((r.mean - m).array() / pooled_sd.array()).square().sum() / (n - 1.0);
    vz += (r.log_evidence - s.logz) * (r.log_evidence - s.logz) / (n - 1.0);
  }
  s.mean_sd = std::sqrt(v / static_cast<double>(pooled_sd.size()));
  s.logz_sd = std::sqrt(vz);
  return s;
}

int sweep(const std::string& model, const std::string& problem, int particles, int seeds, int waste_free) {
  std::printf("| seed | sampler | wall s | CPU s | evaluations | surrogate evaluations | stages | log Z |\n");
  std::printf("|---|---|---|---|---|---|---|---|\n");
  std::vector<Run> standard, chains;
  for (int seed = 1; seed <= seeds; ++seed) {
    for (int wf : {0, waste_free}) {
      const Run r = calibrate(model, problem, particles, 2, seed, wf);
      if (!r.converged) return 1;
      std::printf("| %d | %s | %.1f | %.1f | %ld | %ld | %d | %.4f |\n", seed,
                  wf == 0 ? "standard" : "waste-free", r.wall, r.cpu, r.evaluations, r.surrogate_evaluations,
                  r.stages, r.log_evidence);
      std::fflush(stdout);
      (wf == 0 ? standard : chains).push_back(r);
    }
  }
  Eigen::VectorXd pooled = Eigen::VectorXd::Zero(standard[0].sd.size());
  for (const auto* runs : {&standard, &chains})
    for (const Run& r : *runs) pooled += r.sd.cwiseAbs2() / (2.0 * seeds);
  pooled = pooled.cwiseSqrt();
  const Spread a = spread(standard, pooled), b = spread(chains, pooled);
  std::printf("\n| sampler | CPU s / run | evaluations | surrogate evaluations | sd of means (post. sd) | "
              "sd of log Z | mean log Z | var(means) x CPU s | var(log Z) x CPU s |\n|---|---|---|---|---|---|---|---|---|\n");
  json out = {{"benchmark", "calibrate_vmr sweep"}, {"model", model}, {"particles", particles},
              {"seeds", seeds}, {"waste_free", waste_free}};
  for (const auto& [name, s] : {std::pair{"standard", a}, std::pair{"waste-free", b}}) {
    std::printf("| %s | %.2f | %.0f | %.0f | %.4f | %.4f | %.4f | %.5f | %.5f |\n", name, s.cpu, s.evaluations,
                s.surrogates, s.mean_sd, s.logz_sd, s.logz, s.mean_sd * s.mean_sd * s.cpu,
                s.logz_sd * s.logz_sd * s.cpu);
    out[name] = {{"cpu_s", s.cpu}, {"evaluations", s.evaluations}, {"surrogate_evaluations", s.surrogates},
                 {"mean_sd_post_sd", s.mean_sd}, {"logz_sd", s.logz_sd}, {"logz", s.logz}};
  }
  std::printf("%s\n", out.dump().c_str());
  return 0;
}

// `kessel calibrate` at its defaults as a process, in peer evaluations of the same model file.
int process_run(const std::string& model, const std::string& problem, int particles,
                const std::string& peer) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("calibrate_vmr_" + std::to_string(getpid()));
  fs::create_directories(dir);
  json config = problem_config(fs::absolute(model).string(), problem, particles, 1);
  config["output"] = (dir / "posterior.h5").string();
  for (const auto& p : config.value("parameters", json::array()))
    if (p.contains("blocks"))
      std::printf("group of %zu outlets: %s ...\n", p["blocks"].size(),
                  p["blocks"][0].get<std::string>().c_str());
  std::ofstream(dir / "calibrate.json") << config.dump();
  std::vector<double> peer_wall;
  for (int r = 0; r < 5 && !peer.empty(); ++r)
    peer_wall.push_back(
        bench::child_times({peer, fs::absolute(model).string(), (dir / "peer.csv").string()}).wall);
  const bool peer_ok = !peer.empty() && std::none_of(peer_wall.begin(), peer_wall.end(),
                                                     [](double t) { return std::isnan(t); });
  const double peer_s =
      peer_ok ? bench::median(peer_wall) : std::numeric_limits<double>::quiet_NaN();
  const bench::ChildTimes k = bench::child_times(
      {KESSEL_BINARY, "calibrate", (dir / "calibrate.json").string(), "--threads", "2"},
      (dir / "calibrate.log").string());
  std::ifstream log(dir / "calibrate.log");
  std::string line, summary;  // the calibration's closing table and counts
  bool table = false;
  while (std::getline(log, line)) {
    table = table || line.rfind("parameter ", 0) == 0;
    if (table) summary += line + "\n";
  }
  fs::remove_all(dir);
  std::printf(
      "calibrate_vmr --process: %s, problem %s, %d particles, default settings, 2 threads\n\n",
      model.c_str(), problem.c_str(), particles);
  std::printf(
      "| kessel calibrate wall s | CPU s | peer evaluation wall s | calibration in peer "
      "evaluations |\n|---|---|---|---|\n");
  std::printf("| %.1f | %.1f | %.3f | %.0f |\n\n%s", k.wall, k.cpu, peer_s, k.wall / peer_s,
              summary.c_str());
  const json out = {{"benchmark", "calibrate_vmr"},
                    {"mode", "process"},
                    {"model", model},
                    {"problem", problem},
                    {"particles", particles},
                    {"wall_s", k.wall},
                    {"cpu_s", k.cpu},
                    {"peer_evaluation_s", peer_s},
                    {"peer_evaluations", k.wall / peer_s}};
  std::printf("%s\n", out.dump().c_str());
  return std::isfinite(k.wall) ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  int particles = 10000, scaling = 2000;
  bool process = false;
  std::string peer =
      std::filesystem::exists("build/peer/svzerodsolver") ? "build/peer/svzerodsolver" : "";
  bool skip_scaling = false;
  int seeds = 0, waste_free = 10;
  std::string problem = "paper";
  std::string model = std::string(KESSEL_EXAMPLES) + "/0104_0001/model.json";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--particles" && i + 1 < argc) particles = std::atoi(argv[++i]);
    else if (a == "--scaling-particles" && i + 1 < argc) scaling = std::atoi(argv[++i]);
    else if (a == "--model" && i + 1 < argc) model = argv[++i];
    else if (a == "--skip-scaling") skip_scaling = true;
    else if (a == "--process")
      process = true;
    else if (a == "--peer" && i + 1 < argc)
      peer = argv[++i];
    else if (a == "--sweep" && i + 1 < argc) seeds = std::atoi(argv[++i]);
    else if (a == "--waste-free" && i + 1 < argc) waste_free = std::atoi(argv[++i]);
    else if (a == "--problem" && i + 1 < argc &&
             (std::string(argv[i + 1]) == "paper" || std::string(argv[i + 1]) == "rcr15" ||
              std::string(argv[i + 1]) == "branches"))
      problem = argv[++i];
    else {
      std::fprintf(stderr,
                   "usage: calibrate_vmr [--particles N] [--scaling-particles M] [--model FILE] "
                   "[--skip-scaling] [--problem paper|rcr15|branches] [--waste-free P] [--sweep K] "
                   "[--process [--peer PATH]]\n");
      return 2;
    }
  }
  if (!peer.empty()) peer = std::filesystem::absolute(peer).string();
  if (process) return process_run(model, problem, particles, peer);
  if (seeds >= 2) {
    std::printf("calibrate_vmr sweep: %s, problem %s, SNR 100, synthetic data, %d particles, seeds 1..%d, "
                "standard vs waste-free P = %d\n\n", model.c_str(), problem.c_str(), particles, seeds, waste_free);
    return sweep(model, problem, particles, seeds, waste_free);
  }
  std::printf("calibrate_vmr: %s, problem %s, SNR 100, synthetic data, seed 1\n\n", model.c_str(), problem.c_str());
  std::printf("| particles | threads | wall s | CPU s | evaluations | surrogate evaluations | CPU ms / eval | CPU ms / call | stages | converged |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|\n");
  json out = {{"benchmark", "calibrate_vmr"}, {"model", model}, {"problem", problem}};
  const Run main_run = calibrate(model, problem, particles, 2);
  print(main_run);
  out["target_run"] = to_json(main_run);
  if (!skip_scaling) {
    const Run one = calibrate(model, problem, scaling, 1);
    print(one);
    const Run two = calibrate(model, problem, scaling, 2);
    print(two);
    const double speedup = one.wall / two.wall;
    std::printf("\nspeed-up 1 -> 2 threads at %d particles: %.2fx\n", scaling, speedup);
    out["scaling"] = {{"one_thread", to_json(one)}, {"two_threads", to_json(two)}, {"speedup", speedup}};
  }
  std::printf("%s\n", out.dump().c_str());
  return main_run.converged ? 0 : 1;
}
