// The posterior HDF5 writer (io/posterior_file.hpp, io/netcdf_h5.hpp): the same content gives
// the same bytes, Debian's xarray + h5netcdf (/usr/bin/python3) read the layout, dims, values and
// attributes back, and a bad path or bad data is a clear error that leaves nothing behind.
#include <doctest/doctest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <thread>

#include "io/input_error.hpp"
#include "io/netcdf_h5.hpp"
#include "io/posterior_file.hpp"

namespace {

namespace fs = std::filesystem;
using namespace kessel;

constexpr const char* kPython = "/usr/bin/python3";

// A fresh directory for one test case, removed with everything in it.
struct TempDir {
  fs::path path;
  explicit TempDir(const std::string& tag)
      : path(fs::temp_directory_path() /
             ("kessel_posterior_" + tag + "_" + std::to_string(::getpid()))) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() {
    std::error_code ignored;
    fs::remove_all(path, ignored);
  }
  std::string operator/(const std::string& name) const { return (path / name).string(); }
};

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::string bytes(static_cast<std::size_t>(fs::file_size(path)), '\0');
  in.read(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return bytes;
}

// Synthetic content with exactly representable values, so that the Python check below can use
// ==. Sizes d = 2 parameters, K = 2 chains of 3 draws (n = 6 columns), m = 3 observables, S = 4
// stages (the second run 3), N = 6 particles (3 per run):
//   draws(j, k) = 10 + j + k/8           draw_log_likelihood(k) = −k − 1/2, draw_log_prior = −7/4
//   predictive(i, k) = 100 i + k          observed(i) = 100 i + 1/4, sigma(i) = 1 + i/4
//   stage s of run c: zeta = s/4, ess = 5 − s/2, acceptance_rate = s/4, mcmc_steps = 2 s,
//            evaluations = 5 + 10 s + c, failed_evaluations = s, log_evidence_increment = −s/8,
//            surrogate_evaluations = 20 s, screened = 3 s
//   particle_theta(j, p) = 7 + j + p/4    log_weight(p) = −p/2 (p = 4: −∞),
//                                         log_likelihood(p) = −p − 1
//   diagnostics: rhat(j) = 1 + j/64, ess_bulk = 100 + j, ess_tail = 50 + j, mcse_mean = 1/8 + j,
//            mean = 10 + j, sd = 1/2 + j; per chain c: log_evidence = −12 − c, sd = 1/4 + c,
//            eves = 3 − c, genealogy_mcse_mean(j, c) = j + c/2; log_evidence_se = 1/2
io::PosteriorData synthetic_data() {
  io::PosteriorData data;
  data.parameter_names = {"RCR_0", "RCR_1+RCR_2"};
  data.observable_names = {"pressure:INFLOW:branch0_seg0 min", "pressure:INFLOW:branch0_seg0 max",
                           "flow:RCR_0 mean"};
  const int d = 2, n = 6, m = 3, S = 4, N = 6, K = 2;
  data.chains = K;
  data.draws.resize(d, n);
  data.predictive.resize(m, n);
  data.draw_log_likelihood.resize(n);
  data.draw_log_prior.resize(n);
  for (int k = 0; k < n; ++k) {
    for (int j = 0; j < d; ++j) data.draws(j, k) = 10.0 + j + k / 8.0;
    for (int i = 0; i < m; ++i) data.predictive(i, k) = 100.0 * i + k;
    data.draw_log_likelihood(k) = -k - 0.5;
    data.draw_log_prior(k) = -1.75;
  }
  data.observed.resize(m);
  data.sigma.resize(m);
  for (int i = 0; i < m; ++i) {
    data.observed(i) = 100.0 * i + 0.25;
    data.sigma(i) = 1.0 + i / 4.0;
  }
  data.stages.resize(K);
  for (int c = 0; c < K; ++c)
    for (int s = 0; s < S - c; ++s)
      data.stages[static_cast<std::size_t>(c)].push_back({.zeta = s / 4.0,
                                                          .ess = 5.0 - s / 2.0,
                                                          .acceptance_rate = s / 4.0,
                                                          .mcmc_steps = 2 * s,
                                                          .evaluations = 5 + 10 * s + c,
                                                          .failed_evaluations = s,
                                                          .log_evidence_increment = -s / 8.0,
                                                          .surrogate_evaluations = 20 * s,
                                                          .screened = 3 * s,
                                                          .beta = s / 8.0});
  io::PosteriorDiagnostics& x = data.diagnostics;
  x.rhat = Eigen::Vector2d(1.0, 1.0 + 1.0 / 64.0);
  x.ess_bulk = Eigen::Vector2d(100.0, 101.0);
  x.ess_tail = Eigen::Vector2d(50.0, 51.0);
  x.mcse_mean = Eigen::Vector2d(0.125, 1.125);
  x.mean = Eigen::Vector2d(10.0, 11.0);
  x.sd = Eigen::Vector2d(0.5, 1.5);
  x.chain_log_evidence = Eigen::Vector2d(-12.0, -13.0);
  x.chain_log_evidence_sd = Eigen::Vector2d(0.25, 1.25);
  x.chain_eves = {3, 2};
  x.genealogy_mcse_mean.resize(d, K);
  x.genealogy_mcse_mean << 0.0, 0.5, 1.0, 1.5;
  x.log_evidence_se = 0.5;
  data.particle_theta.resize(d, N);
  data.particle_log_weight.resize(N);
  data.particle_log_likelihood.resize(N);
  data.particle_log_prior.resize(N);
  for (int p = 0; p < N; ++p) {
    for (int j = 0; j < d; ++j) data.particle_theta(j, p) = 7.0 + j + p / 4.0;
    data.particle_log_weight(p) = -p / 2.0;
    data.particle_log_likelihood(p) = -p - 1.0;
    data.particle_log_prior(p) = -0.5 * p;
  }
  data.particle_log_weight(4) = -std::numeric_limits<double>::infinity();
  data.config = R"({"model": "model.json", "smc": {"particles": 5, "seed": 7}})";
  data.kessel_version = "0.1.0-test";
  data.warnings = "θ[RCR_0]: 12 % of the draws lie within 2 % of the prior's upper bound (≥ 5 %)";
  data.seed = 7;
  data.log_evidence = -12.5;
  data.attributes["snr"] = 100.0;
  data.attributes["from_model"] = std::int64_t{1};
  data.attributes["note"] = std::string("Windkessel · ζ = 1");
  return data;
}

// Opens every group with xarray's h5netcdf engine (and netCDF-C's, when netCDF4 is importable)
// and checks the layout against synthetic_data(); exits 0 only if everything matches.
constexpr const char* kCheckScript = R"PY(
import sys
try:
    import numpy as np
    import xarray as xr
    import h5netcdf
except ImportError as e:
    print(f"FAIL: {sys.executable} cannot import {e.name}; install Debian's python3-xarray, "
          "python3-h5netcdf and python3-numpy (scripts/install_deps.sh)")
    sys.exit(3)

path = sys.argv[1]
np.set_printoptions(threshold=20)
errors = []
def check(ok, what):
    if not ok:
        errors.append(what)

d, n, m, S, N, K = 2, 6, 3, 4, 6, 2
j, k, i, s, p = np.arange(d), np.arange(n), np.arange(m), np.arange(S), np.arange(N)
c = np.arange(K)
def by_chain(a):  # (K·x, ...) → (K, x, ...)
    return a.reshape((K, -1) + a.shape[1:])
parameters = ["RCR_0", "RCR_1+RCR_2"]
observables = ["pressure:INFLOW:branch0_seg0 min", "pressure:INFLOW:branch0_seg0 max",
               "flow:RCR_0 mean"]
groups = ["posterior", "sample_stats", "diagnostics", "smc_stages", "smc_particles",
          "observed_data", "posterior_predictive"]

with h5netcdf.File(path, "r") as f:
    check(list(f.groups) == groups, f"groups {list(f.groups)}")

def check_index(ds, name, size):
    c = ds[name]
    check(c.dims == (name,) and c.dtype == np.int64 and c.values.tolist() == list(range(size)),
          f"coordinate {name}: {c.dims} {c.dtype} {c.values!r}")

def check_names(ds, name, expected):
    c = ds[name]
    values = c.values.tolist()
    check(c.dims == (name,) and values == expected and all(type(v) is str for v in values),
          f"coordinate {name}: {c.dims} {values!r}")

def check_var(ds, name, dims, expected, dtype=np.float64):
    v = ds[name]
    check(v.dims == dims, f"{name} dims {v.dims}, expected {dims}")
    check(v.dtype == dtype, f"{name} dtype {v.dtype}, expected {dtype}")
    check(v.shape == np.shape(expected) and np.array_equal(v.values, expected),
          f"{name} values {v.values!r}, expected {expected!r}")

def check_file(engine):
    def open_group(group=None):
        return xr.open_dataset(path, group=group, engine=engine)

    with open_group() as root:
        a = root.attrs
        check(len(root.variables) == 0, f"root variables {list(root.variables)}")
        check(list(a) == ["config", "kessel_version", "warnings", "seed", "log_evidence",
                          "log_evidence_se", "from_model", "note", "snr"], f"root attributes {list(a)}")
        check(a["log_evidence_se"] == 0.5, f"log_evidence_se {a['log_evidence_se']!r}")
        check(a["config"] == '{"model": "model.json", "smc": {"particles": 5, "seed": 7}}',
              f"config {a['config']!r}")
        check(a["kessel_version"] == "0.1.0-test", f"kessel_version {a['kessel_version']!r}")
        check(a["warnings"] == "θ[RCR_0]: 12 % of the draws lie within 2 % of the prior's "
              "upper bound (≥ 5 %)", f"warnings {a['warnings']!r}")
        check(isinstance(a["seed"], np.int64) and a["seed"] == 7, f"seed {a['seed']!r}")
        check(isinstance(a["log_evidence"], np.float64) and a["log_evidence"] == -12.5,
              f"log_evidence {a['log_evidence']!r}")
        extra = (a.get("snr"), a.get("from_model"), a.get("note"))
        check(extra == (100.0, 1, "Windkessel · ζ = 1"), f"extra attributes {extra!r}")

    with open_group("posterior") as ds:
        check(dict(ds.sizes) == {"chain": K, "draw": n // K, "parameter": d}, f"posterior {ds.sizes}")
        check(list(ds.data_vars) == ["theta"], f"posterior variables {list(ds.data_vars)}")
        check_index(ds, "chain", K)
        check_index(ds, "draw", n // K)
        check_names(ds, "parameter", parameters)
        check_var(ds, "theta", ("chain", "draw", "parameter"),
                  by_chain(10.0 + j[None, :] + k[:, None] / 8.0))
        check(ds.theta.sel(chain=1, draw=0, parameter="RCR_1+RCR_2").item() == 11.375,
              "posterior theta by label")
        check(float(ds.theta.sum()) == 2 * 6 * 10 + 6 + 2 * 15 / 8, "posterior theta sum")

    with open_group("sample_stats") as ds:
        check(dict(ds.sizes) == {"chain": K, "draw": n // K}, f"sample_stats {ds.sizes}")
        check_index(ds, "chain", K)
        check_index(ds, "draw", n // K)
        check_var(ds, "log_likelihood", ("chain", "draw"), by_chain(-k - 0.5))
        check_var(ds, "log_prior", ("chain", "draw"), np.full((K, n // K), -1.75))

    with open_group("diagnostics") as ds:
        check(dict(ds.sizes) == {"chain": K, "parameter": d}, f"diagnostics {ds.sizes}")
        check_names(ds, "parameter", parameters)
        check_var(ds, "rhat", ("parameter",), 1.0 + j / 64.0)
        check_var(ds, "ess_bulk", ("parameter",), 100.0 + j)
        check_var(ds, "ess_tail", ("parameter",), 50.0 + j)
        check_var(ds, "mcse_mean", ("parameter",), 0.125 + j)
        check_var(ds, "mean", ("parameter",), 10.0 + j)
        check_var(ds, "sd", ("parameter",), 0.5 + j)
        check_var(ds, "log_evidence", ("chain",), -12.0 - c)
        check_var(ds, "log_evidence_sd", ("chain",), 0.25 + c)
        check_var(ds, "eves", ("chain",), 3 - c, np.int64)
        check_var(ds, "genealogy_mcse_mean", ("chain", "parameter"), j[None, :] + c[:, None] / 2.0)

    with open_group("smc_stages") as ds:
        check(dict(ds.sizes) == {"chain": K, "stage": S}, f"smc_stages {ds.sizes}")
        check(list(ds.data_vars) == ["zeta", "beta", "ess", "acceptance_rate", "mcmc_steps",
                                     "evaluations", "failed_evaluations",
                                     "log_evidence_increment", "surrogate_evaluations", "screened"],
              f"smc_stages variables {list(ds.data_vars)}")
        check_index(ds, "chain", K)
        check_index(ds, "stage", S)
        def table(v):  # run 1 has one stage fewer: NaN after it
            t = np.array([v, v], dtype=float)
            t[1, S - 1] = np.nan
            return t
        def check_table(name, expected):
            x = ds[name]
            check(x.dims == ("chain", "stage") and x.dtype == np.float64 and
                  np.array_equal(x.values, expected, equal_nan=True), f"{name} values {x.values!r}")
        check_table("zeta", table(s / 4.0))
        check_table("beta", table(s / 8.0))
        check_table("ess", table(5.0 - s / 2.0))
        check_table("acceptance_rate", table(s / 4.0))
        check_table("mcmc_steps", table(2.0 * s))
        check_table("evaluations", table(5.0 + 10 * s) + c[:, None])
        check_table("failed_evaluations", table(1.0 * s))
        check_table("log_evidence_increment", table(-s / 8.0))
        check_table("surrogate_evaluations", table(20.0 * s))
        check_table("screened", table(3.0 * s))
        check(float(np.nansum(ds.evaluations)) == 80 + 48, "total evaluations")

    with open_group("smc_particles") as ds:
        check(dict(ds.sizes) == {"chain": K, "particle": N // K, "parameter": d}, f"smc_particles {ds.sizes}")
        check_index(ds, "chain", K)
        check_index(ds, "particle", N // K)
        check_names(ds, "parameter", parameters)
        check_var(ds, "theta", ("chain", "particle", "parameter"), by_chain(7.0 + j[None, :] + p[:, None] / 4.0))
        w = ds.log_weight.values.reshape(-1)
        check(ds.log_weight.dims == ("chain", "particle") and np.array_equal(w[:4], -p[:4] / 2.0)
              and np.isneginf(w[4]) and w[5] == -2.5, f"log_weight {w!r}")
        check_var(ds, "log_likelihood", ("chain", "particle"), by_chain(-p - 1.0))
        check_var(ds, "log_prior", ("chain", "particle"), by_chain(-0.5 * p))

    with open_group("observed_data") as ds:
        check(dict(ds.sizes) == {"observable": m}, f"observed_data {ds.sizes}")
        check_names(ds, "observable", observables)
        check_var(ds, "y", ("observable",), 100.0 * i + 0.25)
        check_var(ds, "sigma", ("observable",), 1.0 + i / 4.0)
        check(ds.y.sel(observable="flow:RCR_0 mean").item() == 200.25, "observed y by label")

    with open_group("posterior_predictive") as ds:
        check(dict(ds.sizes) == {"chain": K, "draw": n // K, "observable": m},
              f"posterior_predictive {ds.sizes}")
        check_index(ds, "chain", K)
        check_index(ds, "draw", n // K)
        check_names(ds, "observable", observables)
        check_var(ds, "y", ("chain", "draw", "observable"),
                  by_chain(100.0 * i[None, :] + k[:, None]))

engines = ["h5netcdf"]
try:
    import netCDF4  # netCDF-C itself, when installed (not required)
    engines.append("netcdf4")
except ImportError:
    pass
for engine in engines:
    before = len(errors)
    try:
        check_file(engine)
    except Exception as e:  # a missing group, variable or attribute
        errors.append(f"{type(e).__name__}: {e}")
    errors[before:] = [f"[{engine}] {e}" for e in errors[before:]]

if errors:
    print("FAIL:\n  " + "\n  ".join(errors))
    sys.exit(1)
print("ok: read with " + ", ".join(engines))
)PY";

// The netCDF layer's other types: a double coordinate, a string variable, a scalar, a variable
// attribute and a nested group.
constexpr const char* kGenericScript = R"PY(
import sys
try:
    import numpy as np
    import xarray as xr
except ImportError as e:
    print(f"FAIL: {sys.executable} cannot import {e.name}; install Debian's python3-xarray, "
          "python3-h5netcdf and python3-numpy (scripts/install_deps.sh)")
    sys.exit(3)
errors = []
with xr.open_dataset(sys.argv[1], group="a/b", engine="h5netcdf") as ds:
    if ds.time.values.tolist() != [0.0, 0.5, 1.0] or ds.time.dtype != np.float64:
        errors.append(f"time {ds.time.values!r}")
    if ds.label.dims != ("time",) or ds.label.values.tolist() != ["x", "", "ζ"]:
        errors.append(f"label {ds.label.dims} {ds.label.values!r}")
    if ds.label.attrs.get("long_name") != "point label" or ds.time.attrs.get("units") != "s":
        errors.append(f"variable attributes {ds.label.attrs} {ds.time.attrs}")
    if ds.total.dims != () or ds.total.item() != 3.5:
        errors.append(f"total {ds.total!r}")
    if ds.attrs.get("count") != 3:
        errors.append(f"group attributes {ds.attrs}")
if errors:
    print("FAIL:\n  " + "\n  ".join(errors))
    sys.exit(1)
print("ok")
)PY";

// Runs the script on file through /usr/bin/python3; returns (exit status, output).
std::pair<int, std::string> run_python(const std::string& script, const std::string& file) {
  const std::string command = std::string(kPython) + " '" + script + "' '" + file + "' 2>&1";
  FILE* pipe = ::popen(command.c_str(), "r");
  if (pipe == nullptr) return {-1, "popen failed for: " + command};
  std::string output;
  char buffer[4096];
  while (std::fgets(buffer, sizeof buffer, pipe) != nullptr) output += buffer;
  const int status = ::pclose(pipe);
  const int code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return {code, output};
}

}  // namespace

TEST_CASE("posterior file: the same content gives byte-identical files") {
  const TempDir dir("bytes");
  const io::PosteriorData data = synthetic_data();
  io::write_posterior_file(dir / "a.h5", data);
  // Something different in between, so HDF5's free lists hold other bytes; then wait past a
  // second, so any timestamp left in an object header would differ.
  io::PosteriorData other = synthetic_data();
  other.seed = 8;
  other.draws(0, 0) = 3.0;
  other.parameter_names[0] = "RCR_9";
  io::write_posterior_file(dir / "other.h5", other);
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));
  io::write_posterior_file(dir / "b.h5", data);

  const std::string a = read_bytes(dir / "a.h5"), b = read_bytes(dir / "b.h5");
  REQUIRE(a.size() > 0);
  const bool identical = a == b;
  CHECK_MESSAGE(identical, "a.h5 (", a.size(), " bytes) and b.h5 (", b.size(), " bytes) differ");
  const bool other_differs = a != read_bytes(dir / "other.h5");
  CHECK(other_differs);
  CHECK_FALSE(fs::exists(dir / "a.h5.tmp"));
  CHECK_FALSE(fs::exists(dir / "b.h5.tmp"));
}

TEST_CASE("posterior file: xarray with the h5netcdf engine reads every group back") {
  REQUIRE_MESSAGE(fs::exists(kPython), std::string(kPython),
                  " not found: the test needs Debian's python3 with "
                  "python3-xarray and python3-h5netcdf (scripts/install_deps.sh)");
  const TempDir dir("xarray");
  const std::string file = dir / "posterior.h5";
  io::write_posterior_file(file, synthetic_data());
  const std::string script = dir / "check_posterior.py";
  std::ofstream(script) << kCheckScript;
  const auto [code, output] = run_python(script, file);
  MESSAGE(output);
  REQUIRE_MESSAGE(code == 0, std::string(kPython), " exited with ", code, ":\n", output);
}

TEST_CASE("posterior file: an unwritable path is a clear error and leaves no file") {
  const TempDir dir("unwritable");
  const io::PosteriorData data = synthetic_data();

  SUBCASE("missing directory") {
    const std::string file = dir / "missing/posterior.h5";
    try {
      io::write_posterior_file(file, data);
      FAIL("no error for ", file);
    } catch (const io::InputError& e) {
      const std::string what = e.what();
      CHECK(what.find(file) != std::string::npos);
      CHECK(what.find("cannot create") != std::string::npos);
      CHECK(what.find("No such file or directory") != std::string::npos);
    }
    CHECK_FALSE(fs::exists(dir / "missing"));
  }

  SUBCASE("the path is a directory: refused before anything is written") {
    const std::string file = dir / "taken";
    fs::create_directories(dir / "taken/inside");
    CHECK_THROWS_WITH_AS(io::write_posterior_file(file, data), doctest::Contains("names a folder, not a file"),
                         io::InputError);
    CHECK_FALSE(fs::exists(file + ".tmp"));
    CHECK(fs::is_directory(dir / "taken/inside"));
  }

  SUBCASE("inconsistent data: nothing is written") {
    io::PosteriorData bad = data;
    bad.draw_log_prior.resize(5);
    std::string why;
    CHECK_FALSE(bad.validate(&why));
    CHECK(why == "draw_log_prior has 5 entries, draws has 6");
    const std::string file = dir / "bad.h5";
    CHECK_THROWS_WITH_AS(io::write_posterior_file(file, bad),
                         doctest::Contains("draw_log_prior has 5 entries"), std::invalid_argument);
    CHECK_FALSE(fs::exists(file));
    CHECK_FALSE(fs::exists(file + ".tmp"));
  }

  SUBCASE("chains that do not fit the arrays are refused") {
    std::string why;
    io::PosteriorData bad = data;
    bad.chains = 4;  // 6 draws are not 4 equal chains
    CHECK_FALSE(bad.validate(&why));
    CHECK(why.find("chains = 4") != std::string::npos);
    bad = data;
    bad.stages.pop_back();
    CHECK_FALSE(bad.validate(&why));
    CHECK(why == "stages has 1 runs, chains is 2");
    bad = data;
    bad.diagnostics.chain_eves.push_back(1);
    CHECK_FALSE(bad.validate(&why));
    CHECK(why.find("per-chain") != std::string::npos);
  }
}

TEST_CASE("posterior file: misuse of the netCDF layer throws and removes the temporary file") {
  const TempDir dir("misuse");
  const std::string file = dir / "misuse.h5";
  const std::vector<double> three = {1.0, 2.0, 3.0};
  using Fill = std::function<void(io::netcdf::Group&)>;
  const auto expect_error = [&](const Fill& fill, const std::string& message) {
    CHECK_THROWS_WITH_AS(io::netcdf::write_netcdf_atomically(file, fill),
                         doctest::Contains(message.c_str()), std::invalid_argument);
    CHECK_FALSE(fs::exists(file));
    CHECK_FALSE(fs::exists(file + ".tmp"));
  };
  expect_error([&](io::netcdf::Group& root) { root.add_variable("x", {"time"}, three); },
               "dimension 'time' is not defined in /");
  expect_error(
      [&](io::netcdf::Group& root) {
        io::netcdf::Group g = root.create_group("g");
        g.add_index_dimension("time", 2);
        g.add_variable("x", {"time"}, three);
      },
      "writing variable /g/x: 3 values for a shape with 2");
  expect_error(
      [&](io::netcdf::Group& root) {
        root.add_dimension("time", three);
        root.add_variable("time", {"time"}, three);
      },
      "/time is defined twice");
  expect_error([&](io::netcdf::Group& root) { root.set_attribute("NAME", 1.0); },
               "the name is reserved");
  expect_error(
      [&](io::netcdf::Group& root) {
        root.set_attribute("a", std::string("x"));
        root.set_attribute("a", std::string("y"));
      },
      "the attribute already exists");
}

TEST_CASE("posterior file: the netCDF layer's other types read back through xarray") {
  REQUIRE_MESSAGE(fs::exists(kPython), std::string(kPython), " not found");
  const TempDir dir("generic");
  const std::string file = dir / "generic.h5";
  io::netcdf::write_netcdf_atomically(file, [](io::netcdf::Group& root) {
    io::netcdf::Group a = root.create_group("a");
    io::netcdf::Group b = a.create_group("b");
    b.add_dimension("time", std::vector<double>{0.0, 0.5, 1.0});
    b.set_variable_attribute("time", "units", std::string("s"));
    b.add_variable("label", {"time"}, std::vector<std::string>{"x", "", "ζ"});
    b.set_variable_attribute("label", "long_name", std::string("point label"));
    b.add_variable("total", {}, std::vector<double>{3.5});
    b.set_attribute("count", std::int64_t{3});
  });
  const std::string script = dir / "check_generic.py";
  std::ofstream(script) << kGenericScript;
  const auto [code, output] = run_python(script, file);
  REQUIRE_MESSAGE(code == 0, std::string(kPython), " exited with ", code, ":\n", output);
}
