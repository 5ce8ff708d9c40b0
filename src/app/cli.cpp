#include "app/cli.hpp"

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <new>
#include <string>

#include "io/csv_output.hpp"
#include "io/input_error.hpp"
#include "io/svzerod_model.hpp"
#include "app/optimize_command.hpp"
#include "app/calibrate_command.hpp"
#include "app/help.hpp"
#include "io/memory_limit.hpp"
#include "app/pipeline_command.hpp"
#include "app/report_command.hpp"
#include "app/signals.hpp"
#include "app/windkessel_calibration.hpp"
#include "dist/transport.hpp"
#include "lpn/workspace.hpp"

namespace kessel::app {

int parse_threads(const std::string& text) {
  char* end = nullptr;
  errno = 0;
  const long n = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || *end != '\0' || errno != 0 || n < 0 || n > kMaxThreads)
    throw io::InputError("--threads", "", "must be an integer from 0 (all cores) to " + std::to_string(kMaxThreads) +
                                              ", got '" + text + "'");
  return static_cast<int>(n);
}

std::string Arguments::option(const std::string& name) const {
  const auto it = options.find(name);
  return it == options.end() ? std::string() : it->second;
}

Arguments parse_arguments(int argc, char** argv, const std::vector<std::string>& options, std::size_t max_positional,
                          const std::string& usage) {
  Arguments out;
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    const bool known = std::find(options.begin(), options.end(), a) != options.end();
    if (known && (i + 1 >= argc || std::string(argv[i + 1]).rfind("--", 0) == 0))
      throw io::InputError(a, "", "needs a value (" + usage + ")");
    if (known && !out.options.emplace(a, argv[++i]).second)
      throw io::InputError(a, "", "given twice (" + usage + ")");
    if (known) continue;
    if (a.rfind("--", 0) == 0) throw io::InputError(a, "", "unknown option (" + usage + ")");
    if (out.positional.size() == max_positional) throw io::InputError(a, "", "unexpected argument (" + usage + ")");
    out.positional.push_back(a);
  }
  return out;
}

namespace {

constexpr const char* kUsage = R"(kessel — Bayesian Windkessel calibration engine

usage:
  kessel simulate MODEL.json OUT.csv     forward 0D simulation (svZeroDSolver-compatible)
  kessel optimize INPUT.json OUT.json    fit all 0D element parameters to trajectories
                                         (Levenberg-Marquardt, svZeroDCalibrator-compatible)
  kessel calibrate CONFIG.json [--threads N] [--checkpoint FILE]
                                         SMC calibration of Windkessel parameters ->
                                         posterior HDF5 + MAP and posterior-mean models
  kessel pipeline CONFIG.json --workdir DIR [--threads N]
                                         the two-run method: SMC on the geometric model,
                                         high-fidelity run at the MAP, 0D optimization,
                                         SMC on the optimized model (resumable)
  kessel report POSTERIOR.h5|WORKDIR [--out DIR]
                                         HTML report with plots of a posterior file or a
                                         pipeline work folder (report.html + report/*.png)
  kessel COMMAND --help                  the command's options and config keys
  kessel --help | --version

exit codes: 0 done, 1 numerical failure, 2 bad input or config, 75 stopped and resumable
)";

// At most a few warnings verbatim, then their count.
void print_warnings(const std::vector<std::string>& warnings) {
  constexpr std::size_t kShown = 3;
  for (std::size_t i = 0; i < warnings.size() && i < kShown; ++i)
    std::cerr << "kessel: warning: " << warnings[i] << "\n";
  if (warnings.size() > kShown)
    std::cerr << "kessel: warning: ... and " << warnings.size() - kShown << " more like these\n";
}

constexpr const char* kSimulateUsage = "usage: kessel simulate MODEL.json OUT.csv";

std::string simulate_help() {
  return std::string(kSimulateUsage) +
         "\n\n"
         "A forward 0D simulation of an svZeroDSolver model file, writing the CSV svZeroDSolver\n"
         "writes (values as %.16e).\n\n"
         "MODEL.json: svZeroDSolver's input format — boundary_conditions, vessels, junctions,\n"
         "valves, chambers, initial_condition and simulation_parameters\n"
         "(number_of_cardiac_cycles, number_of_time_pts_per_cardiac_cycle,\n"
         "output_variable_based, output_mean_only, output_all_cycles, output_derivative, ...).\n" +
         kExitCodesHelp + "reference: docs/simulate.md\n";
}

// The memory the stored states and their CSV text take (about 16 bytes per value kept, 60 per
// value printed), against what this process may use: a run whose output cannot fit is refused before it starts.
void check_output_fits(const io::LoadedModel& loaded, const std::string& file) {
  const lpn::SimulationSettings& s = loaded.settings;
  const double steps = static_cast<double>(s.number_of_cardiac_cycles) * (s.number_of_time_pts_per_cardiac_cycle - 1) + 1;
  const double rows = (s.output_all_cycles ? steps : s.number_of_time_pts_per_cardiac_cycle) / s.output_interval + 1;
  const double bytes = rows * loaded.model->num_variables() * (16.0 + 60.0);
  char what[80];
  std::snprintf(what, sizeof what, "the output of %.0f stored times", rows);
  io::require_memory(bytes, file, s.output_all_cycles ? "simulation_parameters.output_all_cycles"
                                                     : "simulation_parameters.number_of_time_pts_per_cardiac_cycle", what);
}

int simulate_command(int argc, char** argv) {
  if (argc != 4) {
    std::cerr << kSimulateUsage << "\n";
    return kExitBadInput;
  }
  const io::LoadedModel loaded = io::load_model_file(argv[2]);
  print_warnings(loaded.warnings);
  check_output_fits(loaded, argv[2]);
  io::check_writable(argv[3]);
  lpn::Workspace ws(*loaded.model);
  io::StateRecorder states(loaded.model->num_variables());
  const auto summary = lpn::simulate(*loaded.model, loaded.settings,
                                     loaded.model->default_parameters().data(), ws, states);
  if (summary.status != lpn::SolveStatus::kOk) {
    std::cerr << "kessel: " << argv[2] << ": simulation failed: " << summary.message() << "\n";
    return kExitNumerical;
  }
  io::write_file_atomically(argv[3], io::format_csv(loaded, states));
  return kExitOk;
}

struct Command {
  const char* name;
  int (*run)(int, char**);
  std::string (*help)();
};

constexpr Command kCommands[] = {{"simulate", simulate_command, simulate_help},
                                 {"optimize", optimize_command, optimize_help},
                                 {"calibrate", calibrate_command, calibrate_help},
                                 {"pipeline", pipeline_command, pipeline_help},
                                 {"report", report_command, report_help}};

}  // namespace

int run_cli(int argc, char** argv) {
  if (argc < 2 || std::strcmp(argv[1], "--help") == 0 || std::strcmp(argv[1], "-h") == 0) {
    std::cout << kUsage;
    return argc < 2 ? kExitBadInput : kExitOk;
  }
  if (std::strcmp(argv[1], "--version") == 0) {
    std::cout << "kessel " << KESSEL_VERSION << (dist::transport::built_with_mpi() ? " (MPI)" : "") << "\n";
    return kExitOk;
  }
  const std::string command = argv[1];
  try {
    for (const Command& c : kCommands) {
      if (command != c.name) continue;
      if (!wants_help(argc, argv)) return c.run(argc, argv);
      std::cout << c.help();
      return kExitOk;
    }
  } catch (const io::InputError& e) {
    std::cerr << "kessel: " << e.what() << "\n";
    return kExitBadInput;
  } catch (const std::bad_alloc&) {
    std::cerr << "kessel: out of memory: the run needs more than the " << io::usable_memory_bytes() / (1 << 30)
              << " GiB this process may use (physical memory, ulimit -v, the job's limit)\n";
    return kExitNumerical;
  } catch (const std::exception& e) {
    std::cerr << "kessel: internal error: " << e.what() << "\n";
    return kExitNumerical;
  }
  std::cerr << "kessel: unknown command '" << command << "' (see kessel --help)\n";
  return kExitBadInput;
}

int serve_rank() {
  install_stop_handlers();
  return dist::serve(calibration_copy, stop_requested);
}

}  // namespace kessel::app
