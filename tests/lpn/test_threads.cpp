// One immutable Model shared (const&) by concurrent solves, each thread with its own Workspace:
// every concurrent run must reproduce the serial run with the same parameters bit for bit.
#include <doctest/doctest.h>
#include <omp.h>

#include <cstring>
#include <random>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "io/svzerod_model.hpp"
#include "lpn/model.hpp"
#include "lpn/periodic.hpp"
#include "lpn/simulation.hpp"
#include "lpn/workspace.hpp"

namespace {

using namespace kessel;
using namespace kessel::lpn;
using Vec = std::vector<double>;

struct Recorder final : StateObserver {
  explicit Recorder(int n_vars) : n(n_vars) {}
  void record(double t, const double* y, const double* ydot) override {
    times.push_back(t);
    states.insert(states.end(), y, y + n);
    states.insert(states.end(), ydot, ydot + n);
  }
  int n;
  Vec times, states;
};

struct Run {
  SolveStatus status = SolveStatus::kNonFinite;
  Vec times, states;
};

Run run(const Model& model, const SimulationSettings& settings, const Vec& params) {
  Workspace ws(model);  // owned by the calling thread
  Recorder rec(model.num_variables());
  Run r;
  r.status = simulate(model, settings, params.data(), ws, rec).status;
  r.times = std::move(rec.times);
  r.states = std::move(rec.states);
  return r;
}

bool identical(const Run& a, const Run& b) {
  return a.status == b.status && a.times.size() == b.times.size() &&
         a.states.size() == b.states.size() &&
         std::memcmp(a.times.data(), b.times.data(), a.times.size() * sizeof(double)) == 0 &&
         std::memcmp(a.states.data(), b.states.data(), a.states.size() * sizeof(double)) == 0;
}

// 0104_0001 (57 unknowns, 5 RCR outlets, stenosed vessels) and parameter vectors that scale
// every outlet's Rp, C and Rd by random factors in [0.5, 2].
struct Fixture {
  io::LoadedModel loaded = io::load_model_file(
      std::string(KESSEL_TEST_DATA) + "/svzerod/vmr/reference/0104_0001_optimal_from_0d.json");
  std::vector<Vec> params;
  Fixture() {
    loaded.settings.number_of_cardiac_cycles = 1;  // the full 9 cycles add nothing here
    const Model& m = *loaded.model;
    std::mt19937_64 gen(7);
    std::uniform_real_distribution<double> factor(0.5, 2.0);
    for (int v = 0; v < 4; ++v) {
      Vec p = m.default_parameters();
      int scaled = 0;
      for (std::size_t k = 0; k < p.size(); ++k) {
        const std::string& name = m.parameter_names()[k];
        const auto dot = name.rfind('.');
        const std::string key = name.substr(dot + 1);
        if (name.rfind("RCR_", 0) == 0 && (key == "Rp" || key == "C" || key == "Rd")) {
          p[k] *= factor(gen);
          ++scaled;
        }
      }
      REQUIRE(scaled == 15);
      params.push_back(std::move(p));
    }
  }
  const Model& model() const { return *loaded.model; }
};

}  // namespace

TEST_CASE("threads: concurrent solves on one shared Model equal serial solves bit for bit") {
  const Fixture f;
  const Model& model = f.model();
  const std::size_t n = f.params.size();

  std::vector<Run> serial;
  for (const Vec& p : f.params) serial.push_back(run(model, f.loaded.settings, p));
  for (const Run& r : serial) {
    REQUIRE(r.status == SolveStatus::kOk);
    REQUIRE(r.times.size() == 968u);
  }
  // The parameter vectors really give different solutions (else the test proves nothing).
  for (std::size_t i = 1; i < n; ++i) CHECK_FALSE(identical(serial[0], serial[i]));

  SUBCASE("std::thread, one thread per parameter vector, all at once") {
    std::vector<Run> parallel(n);
    std::vector<std::thread> threads;
    for (std::size_t i = 0; i < n; ++i)
      threads.emplace_back([&, i] { parallel[i] = run(model, f.loaded.settings, f.params[i]); });
    for (auto& t : threads) t.join();
    for (std::size_t i = 0; i < n; ++i) {
      INFO("parameter vector " << i);
      CHECK(identical(parallel[i], serial[i]));
    }
  }
  SUBCASE("OpenMP, 2 threads over the same parameter vectors, twice each") {
    std::vector<Run> parallel(2 * n);
    const int count = static_cast<int>(parallel.size());
#pragma omp parallel for num_threads(2) schedule(dynamic, 1)
    for (int i = 0; i < count; ++i)
      parallel[static_cast<std::size_t>(i)] =
          run(model, f.loaded.settings, f.params[static_cast<std::size_t>(i) % n]);
    for (std::size_t i = 0; i < parallel.size(); ++i) {
      INFO("run " << i);
      CHECK(identical(parallel[i], serial[i % n]));
    }
  }
}

// A thread that runs many particles reuses its Workspace; the result of a solve must not depend
// on what that Workspace solved before (else SMC results would depend on the scheduling).
TEST_CASE("threads: a Workspace reused after another solve gives the fresh result bit for bit") {
  const Fixture f;
  const Model& model = f.model();
  for (const auto& [before, after] : {std::pair{0, 1}, std::pair{2, 3}, std::pair{3, 0}}) {
    CAPTURE(before);
    CAPTURE(after);
    const Run fresh = run(model, f.loaded.settings, f.params[after]);
    Workspace ws(model);
    Recorder first(model.num_variables()), second(model.num_variables());
    REQUIRE(simulate(model, f.loaded.settings, f.params[before].data(), ws, first).status ==
            SolveStatus::kOk);
    REQUIRE(simulate(model, f.loaded.settings, f.params[after].data(), ws, second).status ==
            SolveStatus::kOk);
    const Run reused{SolveStatus::kOk, second.times, second.states};
    CHECK(identical(reused, fresh));
  }
}

// The periodic-state evaluation the samplers call: the same observables bit for bit whichever
// thread, and whatever that thread's Workspace solved before.
TEST_CASE("threads: simulate_periodic is bit-identical across threads and reused Workspaces") {
  const Fixture f;
  const Model& model = f.model();
  const std::vector<Observable> obs{{model.node_pressure(0), Statistic::kMin},
                                    {model.node_pressure(0), Statistic::kMax},
                                    {model.node_flow(1), Statistic::kMean}};
  auto evaluate = [&](Workspace& ws, const Vec& p) {  // no doctest macro: runs in OpenMP
    Vec out(obs.size() + 1);
    const auto s = simulate_periodic(model, f.loaded.settings, p.data(), {}, obs, ws, out.data());
    out.back() = static_cast<double>(s.simulation.status);
    return out;
  };
  const std::size_t n = f.params.size();
  std::vector<Vec> serial;
  for (const Vec& p : f.params) {
    Workspace ws(model);
    serial.push_back(evaluate(ws, p));
    REQUIRE(serial.back().back() == static_cast<double>(SolveStatus::kOk));
  }
  std::vector<Vec> parallel(2 * n);
  const int count = static_cast<int>(parallel.size());
#pragma omp parallel num_threads(2)
  {
    Workspace ws(model);  // one per thread, reused over its runs
#pragma omp for schedule(dynamic, 1)
    for (int i = count - 1; i >= 0; --i)
      parallel[static_cast<std::size_t>(i)] = evaluate(ws, f.params[static_cast<std::size_t>(i) % n]);
  }
  for (std::size_t i = 0; i < parallel.size(); ++i) {
    INFO("run " << i);
    CHECK(std::memcmp(parallel[i].data(), serial[i % n].data(), parallel[i].size() * sizeof(double)) == 0);
  }
}
