// `kessel report` and the per-command help: reports of small calibrations (the paper's object
// form; a parameter list with a waveform) and of a pipeline work folder, complete or stopped
// early, whose every figure exists and is drawn, whose page references nothing but those files
// and renders in headless Chromium; missing inputs and a missing matplotlib are refused with
// exit code 2 naming them (the pipeline then only notes it); every command's --help names the
// keys its parser accepts.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "../support/cli.hpp"
#include "app/calibration_problem.hpp"
#include "app/optimize_command.hpp"
#include "app/pipeline_config.hpp"

namespace {

using namespace kessel::test;
using nlohmann::json;
namespace fs = std::filesystem;

constexpr const char* kChromium = "/usr/bin/chromium";

// The bifurcation case (inflow, junction, two RCR outlets) on a grid fine enough to calibrate.
fs::path bifurcation_model(const fs::path& dir) {
  json m = json::parse(slurp(case_file("pulsatileFlow_bifurcationR_RCR_cycle_error.json")));
  m["simulation_parameters"] = {{"number_of_cardiac_cycles", 10},
                                {"number_of_time_pts_per_cardiac_cycle", 201},
                                {"absolute_tolerance", 1e-9}};
  const fs::path file = dir / "bifurcation.json";
  std::ofstream(file) << m.dump(2);
  return file;
}

// Runs kessel calibrate on cfg (written into dir) and returns the posterior file.
fs::path calibrate(const fs::path& dir, json cfg) {
  cfg["model"] = bifurcation_model(dir).string();
  cfg["smc"] = {{"particles", 200}, {"seed", 4}};
  cfg["output"] = (dir / "posterior.h5").string();
  std::ofstream(dir / "calibrate.json") << cfg.dump(2);
  const CommandResult r = run_kessel(
      "calibrate " + (dir / "calibrate.json").string() + " --threads 2", dir / "calibrate");
  INFO(r.out, r.err);
  REQUIRE(r.exit_code == 0);
  return dir / "posterior.h5";
}

// Width and height from a PNG's IHDR chunk, or {0, 0} if the file is not a PNG.
std::pair<std::uint32_t, std::uint32_t> png_size(const fs::path& file) {
  const std::string bytes = slurp(file);
  if (bytes.size() < 24 || bytes.compare(0, 8, "\x89PNG\r\n\x1a\n") != 0 ||
      bytes.compare(12, 4, "IHDR") != 0)
    return {0, 0};
  auto be32 = [&](std::size_t at) {
    std::uint32_t v = 0;
    for (std::size_t k = 0; k < 4; ++k) v = (v << 8) | static_cast<unsigned char>(bytes[at + k]);
    return v;
  };
  return {be32(16), be32(20)};
}

// Each image has ink: at least 1 % of its pixels not white (Debian's matplotlib decodes them).
void check_drawn(const std::vector<fs::path>& images, const fs::path& dir) {
  const fs::path script = dir / "ink.py";
  std::ofstream(script) << "import sys\n"
                           "import matplotlib.image as mpimg\n"
                           "bad = []\n"
                           "for p in sys.argv[1:]:\n"
                           "    a = mpimg.imread(p)[..., :3]\n"
                           "    ink = float((a.min(axis=2) < 0.9).mean())\n"
                           "    if ink < 0.01 or float(a.std()) < 0.02:\n"
                           "        bad.append(f'{p}: ink {ink:.4f}, std {float(a.std()):.4f}')\n"
                           "print('\\n'.join(bad))\n"
                           "sys.exit(1 if bad else 0)\n";
  // Appended piece by piece: "…" + std::string in a loop trips a false -Wrestrict of GCC 12.
  std::string cmd = "/usr/bin/python3 " + script.string();
  for (const auto& p : images) cmd.append(" ").append(p.string());
  cmd.append(" > ").append((dir / "ink.out").string()).append(" 2>&1");
  const int status = std::system(cmd.c_str());
  INFO(slurp(dir / "ink.out"));
  CHECK(WEXITSTATUS(status) == 0);
}

// The page's src="…" and href="…" values, in order (attribute, value).
std::vector<std::pair<std::string, std::string>> references(const std::string& page) {
  std::vector<std::pair<std::string, std::string>> out;
  for (const char* attribute : {"src", "href"}) {
    const std::string key = std::string(" ") + attribute + "=\"";
    for (std::size_t at = page.find(key); at != std::string::npos; at = page.find(key, at + 1)) {
      const std::size_t begin = at + key.size(), end = page.find('"', begin);
      if (end == std::string::npos) break;
      out.emplace_back(attribute, page.substr(begin, end - begin));
    }
  }
  return out;
}

// Every src/href of the page names an existing file beside it (no URL, no script, no style
// sheet from elsewhere), every image is a drawn PNG; returns the images.
std::vector<fs::path> check_page(const fs::path& html) {
  REQUIRE(fs::exists(html));
  const std::string page = slurp(html);
  CHECK(page.find("http://") == std::string::npos);
  CHECK(page.find("https://") == std::string::npos);
  CHECK(page.find("<script") == std::string::npos);
  CHECK(page.find("<link") == std::string::npos);
  std::vector<fs::path> images;
  for (const auto& [attribute, target] : references(page)) {
    INFO(target);
    CHECK(target.find(':') == std::string::npos);  // relative: no scheme
    const fs::path file = html.parent_path() / target;
    REQUIRE(fs::exists(file));
    if (attribute != "src") continue;
    const auto [width, height] = png_size(file);
    CHECK(width >= 300);
    CHECK(height >= 200);
    CHECK(fs::file_size(file) > 5000);
    images.push_back(file);
  }
  CHECK(!images.empty());
  check_drawn(images, html.parent_path());
  return images;
}

bool references(const std::vector<fs::path>& images, const std::string& name) {
  for (const auto& p : images)
    if (p.filename() == name) return true;
  return false;
}

// The pipeline test case's config (tests/data/pipeline), with absolute paths, written into dir.
fs::path pipeline_config(const fs::path& dir) {
  json cfg = json::parse(slurp(test_data("pipeline/pipeline.json")));
  cfg["model"] = test_data("pipeline/geometric.json").string();
  cfg["observations"]["from_model"] = test_data("pipeline/surrogate.json").string();
  cfg["high_fidelity"]["model"] = test_data("pipeline/surrogate.json").string();
  const fs::path file = dir / "pipeline.json";
  std::ofstream(file) << cfg.dump(2);
  return file;
}

CommandResult pipeline(const fs::path& config, const fs::path& workdir, const std::string& tag) {
  return run_kessel(
      "pipeline " + config.string() + " --workdir " + workdir.string() + " --threads 2",
      config.parent_path() / tag);
}

// An interpreter whose matplotlib cannot be imported: Debian's python3 with the module blocked.
fs::path python_without_matplotlib(const fs::path& dir) {
  const fs::path file = dir / "python-without-matplotlib";
  std::ofstream(file)
      << "#!/bin/sh\n"
         "exec /usr/bin/python3 -c 'import runpy, sys; sys.modules[\"matplotlib\"] = None; "
         "sys.argv = sys.argv[sys.argv.index(\"kessel_report\"):]; "
         "runpy.run_module(\"kessel_report\", run_name=\"__main__\")' \"$@\"\n";
  fs::permissions(file, fs::perms::owner_all);
  return file;
}

// Runs kessel with KESSEL_REPORT_PYTHON set to python for this one command.
CommandResult with_python(const std::string& python, const std::string& args, const fs::path& log) {
  setenv("KESSEL_REPORT_PYTHON", python.c_str(), 1);
  CommandResult r = run_kessel(args, log);
  unsetenv("KESSEL_REPORT_PYTHON");
  return r;
}

void check_help(const std::string& command, const std::vector<std::set<std::string>>& key_lists) {
  const fs::path dir = scratch_dir("help_" + command);
  for (const char* flag : {"--help", "-h"}) {
    const CommandResult r = run_kessel(command + " " + flag, dir / flag);
    INFO(command, " ", flag, "\n", r.out, r.err);
    CHECK(r.exit_code == 0);
    CHECK(r.out.find("usage: kessel " + command) != std::string::npos);
    CHECK(r.err.empty());
    for (const auto& keys : key_lists)
      for (const auto& key : keys) {
        INFO(key);
        CHECK(r.out.find(key) != std::string::npos);
      }
  }
}

}  // namespace

TEST_CASE(
    "report: a calibration with the paper's parameters gives a page whose every figure is drawn") {
  const fs::path dir = scratch_dir("report_object");
  const fs::path posterior =
      calibrate(dir, {{"observations", {{"from_model", true}, {"snr", 100}}}});
  const CommandResult r = run_kessel("report " + posterior.string(), dir / "report");
  INFO(r.out, r.err);
  REQUIRE(r.exit_code == 0);
  CHECK(r.out.find("report.html") != std::string::npos);
  const auto images = check_page(dir / "report.html");
  for (const char* name : {"corner.png", "predictive.png", "stages.png"}) {
    INFO(std::string(name));
    CHECK(references(images, name));
  }
  const std::string page = slurp(dir / "report.html");
  for (const char* text :
       {"OUT1", "OUT2", "ln(Rp + Rd) of OUT1", "U(7, 13)", "truth", "MAP", "ESS", "ζ",
        "log-evidence", "max:pressure:INFLOW:branch0_seg0", "&quot;particles&quot;: 200"}) {
    INFO(std::string(text));
    CHECK(page.find(text) != std::string::npos);
  }
}

TEST_CASE("report: a parameter list with a waveform observation, written into --out") {
  const fs::path dir = scratch_dir("report_list"), out = dir / "elsewhere";
  auto uniform = [](double lo, double hi) {
    return json{{"type", "uniform"}, {"lower", lo}, {"upper", hi}};
  };
  const json parameters = json::array(
      {{{"block", "OUT1"},
        {"name", "Rd"},
        {"transform", "log"},
        {"prior", uniform(std::log(7e4) - 1, std::log(7e4) + 1)}},
       {{"block", "OUT2"}, {"name", "Rp"}, {"transform", "log_scale"}, {"prior", uniform(-1, 1)}},
       {{"block", "OUT1"},
        {"name", "C"},
        {"transform", "log"},
        {"prior", {{"type", "normal"}, {"mean", std::log(1e-4) - 0.2}, {"sd", 0.5}}}}});
  const json quantities =
      json::array({{{"variable", "pressure:INFLOW:branch0_seg0"},
                    {"stat", "waveform"},
                    {"times", {0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9}}},
                   {{"variable", "pressure:INFLOW:branch0_seg0"}, {"stat", "max"}},
                   {{"variable", "flow:branch1_seg0:OUT1"}, {"stat", "mean"}}});
  const fs::path posterior =
      calibrate(dir, {{"parameters", parameters},
                      {"observations", {{"quantities", quantities}, {"from_model", true}}}});
  const CommandResult r =
      run_kessel("report " + posterior.string() + " --out " + out.string(), dir / "report");
  INFO(r.out, r.err);
  REQUIRE(r.exit_code == 0);
  CHECK_FALSE(fs::exists(dir / "report.html"));
  const auto images = check_page(out / "report.html");
  CHECK(references(images, "waveforms.png"));
  CHECK(references(images, "predictive.png"));
  const std::string page = slurp(out / "report.html");
  for (const char* text :
       {"OUT1.Rd", "OUT2.Rp", "OUT1.C", "ln(Rd) of OUT1", "ln of the scale of Rp of OUT2", "N(",
        "waveform:pressure:INFLOW:branch0_seg0@0.5"}) {
    INFO(std::string(text));
    CHECK(page.find(text) != std::string::npos);
  }
  // A second report into the same folder leaves no figure of the first behind.
  std::ofstream(out / "report" / "stale.png") << "not a figure";
  REQUIRE(run_kessel("report " + posterior.string() + " --out " + out.string(), dir / "again")
              .exit_code == 0);
  CHECK_FALSE(fs::exists(out / "report" / "stale.png"));
}

TEST_CASE("report: a pipeline writes its work folder's report, the surrogate named at the top") {
  const fs::path dir = scratch_dir("report_pipeline"), work = dir / "work";
  const fs::path config = pipeline_config(dir);
  const CommandResult r = pipeline(config, work, "run");
  INFO(r.out, r.err);
  REQUIRE(r.exit_code == 0);
  const auto images = check_page(work / "report.html");
  for (const char* name : {"overlay_marginals.png", "geometric_corner.png", "optimized_corner.png",
                           "geometric_stages.png", "optimized_predictive.png"}) {
    INFO(std::string(name));
    CHECK(references(images, name));
  }
  const std::string page = slurp(work / "report.html");
  const auto banner = page.find("SURROGATE: no 3D simulation was run");
  CHECK(banner != std::string::npos);
  CHECK(banner < page.find("ε_P,max"));
  CHECK(page.find("Missing") == std::string::npos);

  // A rerun skips every stage and the report with them.
  const CommandResult again = pipeline(config, work, "again");
  CHECK(again.exit_code == 0);
  CHECK(again.out.find("(up to date)") != std::string::npos);

  // Stopped after stage 1: the report shows run 1 and names what is missing.
  const fs::path early = dir / "early";
  fs::create_directories(early);
  fs::copy(work / "kessel-pipeline.json", early);
  fs::copy(work / "1-smc-geometric", early / "1-smc-geometric", fs::copy_options::recursive);
  const CommandResult partial = run_kessel("report " + early.string(), dir / "early");
  INFO(partial.out, partial.err);
  REQUIRE(partial.exit_code == 0);
  const auto partial_images = check_page(early / "report.html");
  CHECK(references(partial_images, "geometric_corner.png"));
  const std::string partial_page = slurp(early / "report.html");
  CHECK(partial_page.find("Missing: 2-high-fidelity, 3-optimization, 4-smc-optimized") !=
        std::string::npos);
  CHECK(partial_page.find("Missing: 4-smc-optimized/posterior.h5") != std::string::npos);
  CHECK(partial_page.find("SURROGATE") != std::string::npos);  // from the owning config

  // Without Python or without matplotlib the pipeline notes it and succeeds; kessel report fails.
  fs::remove(work / "report.html");
  const std::string no_matplotlib = python_without_matplotlib(dir).string();
  for (const std::string& python : {std::string("/nonexistent/python3"), no_matplotlib}) {
    INFO(python);
    const CommandResult noted = with_python(
        python, "pipeline " + config.string() + " --workdir " + work.string(), dir / "noted");
    CHECK(noted.exit_code == 0);
    CHECK(noted.err.find("note: no report written") != std::string::npos);
    const CommandResult refused = with_python(python, "report " + work.string(), dir / "refused");
    CHECK(refused.exit_code == 2);
    CHECK(refused.err.find(python == no_matplotlib ? "python3-matplotlib"
                                                   : "/nonexistent/python3") != std::string::npos);
    CHECK(std::count(refused.err.begin(), refused.err.end(), '\n') == 1);
  }
  CHECK_FALSE(fs::exists(work / "report.html"));
}

TEST_CASE("report: the page renders in headless Chromium") {
  const fs::path dir = scratch_dir("report_chromium");
  const fs::path posterior =
      calibrate(dir, {{"observations", {{"from_model", true}, {"snr", 100}}}});
  REQUIRE(run_kessel("report " + posterior.string(), dir / "report").exit_code == 0);
  REQUIRE_MESSAGE(fs::exists(kChromium), kChromium,
                  " is missing: install Debian's chromium (scripts/install_deps.sh does)");
  const fs::path shot = dir / "screenshot.png";
  const std::string cmd =
      std::string("timeout 180 ") + kChromium +
      " --headless --no-sandbox --disable-gpu --hide-scrollbars --user-data-dir=" +
      (dir / "chromium-profile").string() + " --screenshot=" + shot.string() +
      " --window-size=1280,2000 file://" + fs::absolute(dir / "report.html").string() + " > " +
      (dir / "chromium.log").string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  const std::string log = slurp(dir / "chromium.log");
  INFO(log);
  CHECK(WEXITSTATUS(status) == 0);
  CHECK(log.find("Page load failed") == std::string::npos);  // Chromium still exits 0 then
  REQUIRE(fs::exists(shot));
  const auto [width, height] = png_size(shot);
  CHECK(width == 1280);
  CHECK(height == 2000);
  check_drawn({shot}, dir);
}

TEST_CASE("report: a missing input, or one that is not kessel's, is exit 2 naming it") {
  const fs::path dir = scratch_dir("report_bad");
  const CommandResult missing =
      run_kessel("report " + (dir / "nothing.h5").string(), dir / "missing");
  CHECK(missing.exit_code == 2);
  CHECK(missing.err.find((dir / "nothing.h5").string()) != std::string::npos);
  std::ofstream(dir / "not.h5") << "{}";
  const CommandResult not_hdf5 = run_kessel("report " + (dir / "not.h5").string(), dir / "not");
  CHECK(not_hdf5.exit_code == 2);
  CHECK(not_hdf5.err.find((dir / "not.h5").string() + ": not a readable HDF5 file") !=
        std::string::npos);
  fs::create_directories(dir / "folder");
  const CommandResult folder = run_kessel("report " + (dir / "folder").string(), dir / "folder");
  CHECK(folder.exit_code == 2);
  CHECK(folder.err.find("neither a posterior file nor a kessel pipeline work folder") !=
        std::string::npos);
  CHECK(run_kessel("report", dir / "none").exit_code == 2);
  CHECK(run_kessel("report a b", dir / "two").exit_code == 2);
}

TEST_CASE("help: every command's --help gives its usage and the keys its parser accepts") {
  using namespace kessel::app;
  check_help("simulate", {{"boundary_conditions", "vessels", "junctions", "simulation_parameters",
                           "docs/simulate.md"}});
  check_help("optimize", {kCalibrationParameterKeys, {"y", "dy", "calibration_parameters"}});
  check_help("calibrate", {kCalibrateKeys,
                           kParameterKeys,
                           kParameterObjectKeys,
                           kObservationKeys,
                           kQuantityKeys,
                           kSmcKeys,
                           {"--threads", "--checkpoint", "docs/calibrate.md"}});
  check_help("pipeline", {kPipelineKeys,
                          kHighFidelityKeys,
                          kCalibrationParameterKeys,
                          kSmcKeys,
                          kParameterKeys,
                          kObservationKeys,
                          {"--workdir", "--threads", "docs/pipeline.md", "docs/calibrate.md"}});
  check_help("report", {{"--out", "report.html", "python3-matplotlib", "docs/report.md"}});
  // The old behaviour: --help taken as a config file name.
  const CommandResult r = run_kessel("calibrate --help", scratch_dir("help_old") / "calibrate");
  CHECK(r.err.find("cannot open") == std::string::npos);
}
