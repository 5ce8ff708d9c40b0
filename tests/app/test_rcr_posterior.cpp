// `kessel calibrate` against an independent reference: one RCR outlet behind a zero resistance
// (tests/data/calibration/rcr_single.json) fed a periodic piecewise-linear inflow, so that the
// inlet pressure has a closed form; θ = (ln Rp, ln Rd, ln C) under a uniform box prior; the min,
// max and time mean of the inlet pressure observed with Gaussian noise. The reference posterior
// (means, sds, correlations, log-evidence) is a midpoint rule on a tensor grid over the box, each
// node's likelihood from the exact periodic solution on kessel's time grid; the exact solution is
// itself checked against `kessel simulate`. The SMC runs with its default settings (delayed
// acceptance, multifidelity tempering and two-grid starts on), whose posterior is that of ℓ.
#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "../support/cli.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using Vec3 = std::array<double, 3>;

// The inflow sampled on kessel's grid t_k = k·T/(n − 1), k = 0..n−1: Q_k, and the slope s_k of Q
// on [t_k, t_k+1] (Q is linear there because every breakpoint of the file's Q lies on the grid).
struct GridInflow {
  double T = 0.0, dt = 0.0;
  std::vector<double> Q, s;
};

GridInflow read_inflow(const fs::path& model_file) {
  const json model = json::parse(kessel::test::slurp(model_file));
  const json& bc = model.at("boundary_conditions").at(0).at("bc_values");
  const auto tb = bc.at("t").get<std::vector<double>>(), qb = bc.at("Q").get<std::vector<double>>();
  const int n =
      model.at("simulation_parameters").at("number_of_time_pts_per_cardiac_cycle").get<int>();
  REQUIRE(tb.front() == 0.0);
  REQUIRE(qb.front() == qb.back());
  GridInflow g;
  g.T = tb.back();
  g.dt = g.T / (n - 1);
  for (double t : tb) REQUIRE(std::fabs(t / g.dt - std::round(t / g.dt)) < 1e-9);
  for (int k = 0; k < n; ++k) {
    const double t = k * g.dt;
    std::size_t j = 1;
    while (j + 1 < tb.size() && tb[j] < t) ++j;
    g.Q.push_back(qb[j - 1] + (qb[j] - qb[j - 1]) * (t - tb[j - 1]) / (tb[j] - tb[j - 1]));
  }
  for (int k = 0; k + 1 < n; ++k) g.s.push_back((g.Q[k + 1] - g.Q[k]) / g.dt);
  return g;
}

// The periodic inlet pressure P(t_k) = Rp·Q(t_k) + Pc(t_k), Pd = 0, for k = 0..n−1, passed to
// visit(k, P). With τ = Rd·C, Pc solves τ·Pc' = Rd·Q − Pc; on a step where Q is linear with
// slope s the solution is exact in closed form,
//   Pc(t) = Rd·(Q(t) − τs) + (Pc(t_k) − Rd·(Q(t_k) − τs))·e^{−(t − t_k)/τ},
// so one period maps Pc(0) to e^{−T/τ}·Pc(0) + β: the periodic state is β/(1 − e^{−T/τ}).
template <class Visit>
void periodic_pressure(const GridInflow& g, double Rp, double Rd, double C, Visit&& visit) {
  const double tau = Rd * C, decay = std::exp(-g.dt / tau);
  const std::size_t steps = g.s.size();
  const auto step = [&](double pc, std::size_t k) {
    const double lag = Rd * tau * g.s[k];
    return Rd * g.Q[k + 1] - lag + (pc - (Rd * g.Q[k] - lag)) * decay;
  };
  double beta = 0.0;
  for (std::size_t k = 0; k < steps; ++k) beta = step(beta, k);
  double pc = beta / (1.0 - std::exp(-g.T / tau));
  visit(std::size_t{0}, Rp * g.Q[0] + pc);
  for (std::size_t k = 0; k < steps; ++k) {
    pc = step(pc, k);
    visit(k + 1, Rp * g.Q[k + 1] + pc);
  }
}

// min, max and trapezoidal time mean of P on the grid, as kessel defines its observables.
Vec3 exact_observables(const GridInflow& g, double Rp, double Rd, double C) {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo, integral = 0.0, last = 0.0;
  periodic_pressure(g, Rp, Rd, C, [&](std::size_t k, double P) {
    lo = std::min(lo, P);
    hi = std::max(hi, P);
    if (k > 0) integral += 0.5 * (P + last) * g.dt;
    last = P;
  });
  return {lo, hi, integral / g.T};
}

// The calibration problem: data, noise and the prior box of θ = (ln Rp, ln Rd, ln C).
// The data are the exact observables at Rp = 1000, Rd = 2000, C = 5e-4 (51375, 167305, 91200)
// moved by (+0.5, −0.5, +0.3) σ and rounded; σ ≈ 1.5 % of the values. (At σ = 2 % the three
// observables leave Rp → 0 only Δχ² ≈ 18 above the minimum, a heavy tail against the box.)
constexpr Vec3 kY = {51760.0, 166050.0, 91610.0};
constexpr Vec3 kSigma = {780.0, 2500.0, 1370.0};
constexpr Vec3 kLower = {6.65, 7.40, -8.6};
constexpr Vec3 kUpper = {7.15, 7.85, -6.6};
const char* const kNames[3] = {"Rp", "Rd", "C"};

double log_likelihood(const GridInflow& g, const Vec3& theta) {
  const Vec3 m = exact_observables(g, std::exp(theta[0]), std::exp(theta[1]), std::exp(theta[2]));
  double l = 0.0;
  for (int i = 0; i < 3; ++i) {
    const double z = (kY[i] - m[i]) / kSigma[i];
    l -= 0.5 * z * z + std::log(kSigma[i] * std::sqrt(2.0 * std::numbers::pi));
  }
  return l;
}

struct Summary {
  Vec3 mean{}, sd{};
  Vec3 corr{};  // (0,1), (0,2), (1,2)
  double log_z = 0.0;
  Vec3 edge{};  // quadrature: the largest posterior mass in a face layer of cells, per direction
};

// Weighted moments of points θ_j with weights w_j (normalized here).
Summary moments(const std::vector<Vec3>& theta, const std::vector<double>& w) {
  Summary s;
  double total = 0.0;
  for (double x : w) total += x;
  for (std::size_t j = 0; j < theta.size(); ++j)
    for (int i = 0; i < 3; ++i) s.mean[i] += w[j] / total * theta[j][i];
  std::array<std::array<double, 3>, 3> cov{};
  for (std::size_t j = 0; j < theta.size(); ++j)
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        cov[a][b] += w[j] / total * (theta[j][a] - s.mean[a]) * (theta[j][b] - s.mean[b]);
  for (int i = 0; i < 3; ++i) s.sd[i] = std::sqrt(cov[i][i]);
  s.corr = {cov[0][1] / (s.sd[0] * s.sd[1]), cov[0][2] / (s.sd[0] * s.sd[2]),
            cov[1][2] / (s.sd[1] * s.sd[2])};
  return s;
}

// Midpoint rule on N³ cells of the box: with the normalized uniform prior, the cell volume over
// the box volume is 1/N³, so log Z = logsumexp(ℓ) − 3·ln N.
Summary quadrature(const GridInflow& g, int N) {
  std::vector<Vec3> nodes;
  std::vector<double> l;
  nodes.reserve(static_cast<std::size_t>(N) * N * N);
  for (int a = 0; a < N; ++a)
    for (int b = 0; b < N; ++b)
      for (int c = 0; c < N; ++c) {
        Vec3 theta;
        const int idx[3] = {a, b, c};
        for (int i = 0; i < 3; ++i)
          theta[i] = kLower[i] + (idx[i] + 0.5) * (kUpper[i] - kLower[i]) / N;
        nodes.push_back(theta);
        l.push_back(log_likelihood(g, theta));
      }
  const double l_max = *std::max_element(l.begin(), l.end());
  std::vector<double> w(l.size());
  double sum = 0.0;
  for (std::size_t j = 0; j < l.size(); ++j) sum += w[j] = std::exp(l[j] - l_max);
  Summary s = moments(nodes, w);
  s.log_z = l_max + std::log(sum) - 3.0 * std::log(static_cast<double>(N));
  for (int i = 0; i < 3; ++i) {
    double first = 0.0, last = 0.0;
    for (std::size_t j = 0; j < nodes.size(); ++j) {
      const double h = (kUpper[i] - kLower[i]) / N;
      if (nodes[j][i] < kLower[i] + h) first += w[j] / sum;
      if (nodes[j][i] > kUpper[i] - h) last += w[j] / sum;
    }
    s.edge[i] = std::max(first, last);
  }
  return s;
}

std::string brief(const Summary& s) {
  std::ostringstream o;
  o.precision(5);
  o << "mean (" << s.mean[0] << ", " << s.mean[1] << ", " << s.mean[2] << ") sd (" << s.sd[0]
    << ", " << s.sd[1] << ", " << s.sd[2] << ") corr (" << s.corr[0] << ", " << s.corr[1] << ", "
    << s.corr[2] << ") log Z " << s.log_z;
  return o.str();
}

json calibrate_config(const fs::path& model, const fs::path& output, int seed) {
  json parameters = json::array(), quantities = json::array();
  for (int i = 0; i < 3; ++i)
    parameters.push_back(
        {{"block", "RCR_0"},
         {"name", kNames[i]},
         {"transform", "log"},
         {"prior", {{"type", "uniform"}, {"lower", kLower[i]}, {"upper", kUpper[i]}}}});
  const char* stats[3] = {"min", "max", "mean"};
  for (int i = 0; i < 3; ++i)
    quantities.push_back({{"variable", "pressure:INFLOW:branch0_seg0"},
                          {"stat", stats[i]},
                          {"value", kY[i]},
                          {"sigma", kSigma[i]}});
  return {{"model", model.string()},
          {"parameters", parameters},
          {"observations", {{"quantities", quantities}}},
          {"smc", {{"particles", 2000}, {"seed", seed}}},
          {"output", output.string()}};
}

}  // namespace

TEST_CASE("kessel simulate has the closed-form periodic RCR pressure to second order in the step") {
  const fs::path dir = kessel::test::scratch_dir("rcr_posterior_simulate");
  const fs::path model = kessel::test::test_data("calibration/rcr_single.json");
  const GridInflow g = read_inflow(model);
  const auto r = kessel::test::run_kessel(
      "simulate " + model.string() + " " + (dir / "out.csv").string(), dir / "simulate");
  REQUIRE(r.exit_code == 0);
  std::vector<double> P;
  periodic_pressure(g, 1000.0, 2000.0, 5e-4, [&](std::size_t, double p) { P.push_back(p); });
  std::ifstream in(dir / "out.csv");
  std::string line;
  std::getline(in, line);
  REQUIRE(line == "name,time,flow_in,flow_out,pressure_in,pressure_out");
  std::size_t k = 0;
  double worst_p = 0.0, worst_q = 0.0, worst_t = 0.0;
  while (k < P.size() && std::getline(in, line)) {
    std::istringstream row(line);
    std::string name, cell;
    std::getline(row, name, ',');
    if (name != "branch0_seg0") FAIL("unexpected row: " << line);
    double v[5];
    for (double& x : v) {
      std::getline(row, cell, ',');
      x = std::stod(cell);
    }
    worst_t = std::max(worst_t, std::fabs(v[0] - k * g.dt));
    worst_q = std::max(worst_q, std::fabs(v[1] - g.Q[k]) / g.Q[k]);
    worst_p = std::max(worst_p, std::fabs(v[3] - P[k]) / P[k]);
    ++k;
  }
  CHECK(k == P.size());
  CHECK(!std::getline(in, line));
  CHECK(worst_t < 1e-12);
  CHECK(worst_q < 1e-10);
  // Generalized-α is second order: measured 3.7e-6, 9.5e-7, 2.4e-7 at 501, 1001, 2001 points.
  MESSAGE("max relative difference of pressure_in from the closed form: " << worst_p);
  CHECK(worst_p < 2e-6);
}

TEST_CASE("calibrate: the posterior of a single RCR is that of quadrature") {
  const fs::path dir = kessel::test::scratch_dir("rcr_posterior");
  const fs::path model = kessel::test::test_data("calibration/rcr_single.json");
  const GridInflow g = read_inflow(model);

  // Reference: mean (6.8885, 7.6139, −7.6133), sd (0.0357, 0.0342, 0.1550), correlations
  // (−0.809, 0.711, −0.923), log Z −31.052. The midpoint rule has converged: on 30³, 45³ and 60³
  // nodes the moments agree to 1e-6 and log Z to 1e-5 (the integrand is smooth and ~0 on the
  // box faces); 40³ against 30³ here.
  const Summary quad = quadrature(g, 40), coarse = quadrature(g, 30);
  MESSAGE("quadrature 40^3: " << brief(quad));
  for (int i = 0; i < 3; ++i) {
    CHECK(std::fabs(quad.mean[i] - coarse.mean[i]) < 1e-3 * quad.sd[i]);
    CHECK(std::fabs(quad.sd[i] / coarse.sd[i] - 1.0) < 1e-3);
    CHECK(std::fabs(quad.corr[i] - coarse.corr[i]) < 1e-3);
    // A posterior inside the box that the grid resolves: ≤ 1e-3 of the mass in a face layer of
    // cells, sd ≥ 1/20 of the box (≥ 2 cells) and correlations that matter.
    CHECK(quad.edge[i] < 1e-3);
    CHECK(quad.sd[i] > (kUpper[i] - kLower[i]) / 20.0);
    CHECK(std::fabs(quad.corr[i]) > 0.5);
  }
  CHECK(std::fabs(quad.log_z - coarse.log_z) < 1e-3);

  const fs::path config = dir / "config.json";
  std::ofstream(config) << calibrate_config(model, dir / "posterior.h5", 11).dump(2);
  const auto r =
      kessel::test::run_kessel("calibrate " + config.string() + " --threads 2", dir / "calibrate");
  REQUIRE_MESSAGE(r.exit_code == 0, r.err);

  // The equal-weight draws, their ℓ and the log-evidence, dumped by Debian's python3 + xarray.
  const fs::path script = dir / "dump.py", draws = dir / "draws.txt";
  std::ofstream(script) << R"(import sys, xarray as xr
p = sys.argv[1]
post = xr.open_dataset(p, group="posterior", engine="h5netcdf")
assert post.theta.dims == ("chain", "draw", "parameter"), post.theta.dims
th = post.theta.stack(sample=("chain", "draw")).transpose("sample", ...).values
ll = xr.open_dataset(p, group="sample_stats", engine="h5netcdf").log_likelihood.stack(sample=("chain", "draw")).transpose("sample", ...).values
with open(sys.argv[2], "w") as f:
    f.write(repr(float(xr.open_dataset(p, engine="h5netcdf").attrs["log_evidence"])) + "\n")
    f.write(" ".join(str(n) for n in post.parameter.values) + "\n")
    for t, l in zip(th, ll):
        f.write(" ".join(repr(float(v)) for v in list(t) + [l]) + "\n")
)";
  REQUIRE(std::system(("/usr/bin/python3 " + script.string() + " " +
                       (dir / "posterior.h5").string() + " " + draws.string())
                          .c_str()) == 0);
  std::ifstream in(draws);
  double log_z = 0.0;
  in >> log_z;
  for (const char* name : kNames) {
    std::string stored;
    in >> stored;
    CHECK(stored == std::string("RCR_0.") + name);
  }
  std::vector<Vec3> theta;
  double worst_l = 0.0;
  int outside = 0;
  for (Vec3 t; in >> t[0] >> t[1] >> t[2];) {
    double l = 0.0;
    in >> l;
    for (int i = 0; i < 3; ++i) outside += t[i] < kLower[i] || t[i] > kUpper[i];
    worst_l = std::max(worst_l, std::fabs(l - log_likelihood(g, t)));
    theta.push_back(t);
  }
  REQUIRE(theta.size() == 2000);
  CHECK(outside == 0);
  Summary smc = moments(theta, std::vector<double>(theta.size(), 1.0));
  smc.log_z = log_z;
  MESSAGE("kessel calibrate:  " << brief(smc));
  // Each draw's stored ℓ is the closed form's (the periodic solve's 3e-5 tolerance and the
  // time-step error move the observables by < 0.01 σ).
  MESSAGE("max |l_kessel - l_exact| over the draws: " << worst_l);
  CHECK(worst_l < 0.05);

  // Within Monte-Carlo error: over seeds 1–7 and 11 the rms deviations from quadrature were
  // 0.02 sd (means), 1.5 % (sds), 0.007 (correlations), 0.06 (log Z), max 0.044 sd, 3.0 %,
  // 0.012, 0.081; the bounds are 2.3–4 times those maxima (3.3 rms for log Z). σ doubled in the
  // config fails them (sds +100 %, means off by 0.12–0.29 sd), σ × 1.2 too (sds +25 %); log Z
  // barely moves with σ here (quadrature −30.98 at 2σ) but would with a missing normalizing
  // constant (Σ ln σ√2π = 24.5) or an unnormalized prior box (ln 0.45 = −0.80).
  for (int i = 0; i < 3; ++i) {
    CAPTURE(i);
    CHECK(std::fabs(smc.mean[i] - quad.mean[i]) < 0.1 * quad.sd[i]);
    CHECK(std::fabs(smc.sd[i] / quad.sd[i] - 1.0) < 0.1);
    CHECK(std::fabs(smc.corr[i] - quad.corr[i]) < 0.05);
  }
  CHECK(std::fabs(smc.log_z - quad.log_z) < 0.2);
}
