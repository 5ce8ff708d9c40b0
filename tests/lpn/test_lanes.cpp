// Runs in lanes (lpn/lanes.hpp) against the same runs alone: every state of every step the
// same to the bit, with the same Newton and factorization counts, on 0104_0001 (18 stenosed
// vessels), four runs at once.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "io/svzerod_model.hpp"
#include "lpn/integrator.hpp"
#include "lpn/lanes.hpp"
#include "lpn/simulation.hpp"
#include "lpn/workspace.hpp"

namespace {

using namespace kessel;
using namespace kessel::lpn;
constexpr int W = Lanes::W;

// Every state after every step, per lane.
class Recorder final : public LaneObserver {
 public:
  std::vector<double> states[W];
  bool after_step(int lane, int, const double* y, const double* ydot) override {
    auto& s = states[lane];
    s.insert(s.end(), y, y + n);
    s.insert(s.end(), ydot, ydot + n);
    return true;
  }
  std::size_t n = 0;
};

struct Runs {
  io::LoadedModel m = io::load_model_file(std::string(KESSEL_TEST_DATA) +
                                          "/svzerod/vmr/reference/0104_0001_optimal_from_0d.json");
  const Model& model = *m.model;
  const SimulationSettings& s = m.settings;
  std::vector<double> params[W];
  IntegratorSettings is{s.rho_infty, s.cardiac_period / (s.number_of_time_pts_per_cardiac_cycle - 1),
                        s.absolute_tolerance, s.maximum_nonlinear_iterations};
  EvalContext ctx{0.0, false, s.cardiac_period, nullptr};
  int steps = 2 * (s.number_of_time_pts_per_cardiac_cycle - 1);
  Runs() {
    // The file's parameters scaled by 1 + 1e-4·lane: every parameter 1 % apart already gives
    // KLU pivot orders that differ in three row swaps, which load() refuses (a calibration's
    // outlet resistances alone keep 0104_0001's order, test_periodic's batch).
    for (int l = 0; l < W; ++l) {
      params[l] = model.default_parameters();
      for (auto& v : params[l]) v *= 1.0 + 1e-4 * l;
    }
  }
  // From the steady pre-run, the unsteady phase begun.
  void start(Workspace& ws, int l) const {
    REQUIRE(initialize_state(model, s, params[l].data(), ws).status == SolveStatus::kOk);
    GeneralizedAlpha(model, is).begin(params[l].data(), ctx, ws);
  }
  // The runs alone, step by step.
  void alone(Recorder& rec, std::vector<SolveCounters>& counters) const {
    const GeneralizedAlpha ga(model, is);
    rec.n = static_cast<std::size_t>(model.num_variables());
    for (int l = 0; l < W; ++l) {
      Workspace ws(model);
      start(ws, l);
      ws.counters = {};
      for (int i = 1; i <= steps; ++i) {
        REQUIRE(ga.step(params[l].data(), is.dt * (i - 1), ctx, ws) == SolveStatus::kOk);
        rec.after_step(l, i, ws.y.data(), ws.ydot.data());
      }
      counters.push_back(ws.counters);
    }
  }
  LaneSteps together(Recorder& rec, std::vector<SolveCounters>& counters) const {
    std::vector<Workspace> spaces;
    for (int l = 0; l < W; ++l) spaces.emplace_back(model);
    Workspace* ws[W];
    const double* p[W];
    for (int l = 0; l < W; ++l) {
      ws[l] = &spaces[static_cast<std::size_t>(l)];
      p[l] = params[l].data();
      start(*ws[l], l);
      ws[l]->counters = {};
    }
    rec.n = static_cast<std::size_t>(model.num_variables());
    SolveStatus status[W];
    const LaneSteps count = step_lanes(model, is, p, ctx, ws, steps, status, &rec);
    for (int l = 0; l < W; ++l) {
      CHECK(status[l] == SolveStatus::kOk);
      counters.push_back(ws[l]->counters);
    }
    return count;
  }
  // Lanes against alone: the same bytes and counts.
  LaneSteps compare() const {
    Recorder a, b;
    std::vector<SolveCounters> ca, cb;
    alone(a, ca);
    const LaneSteps count = together(b, cb);
    for (int l = 0; l < W; ++l) {
      REQUIRE(a.states[l].size() == b.states[l].size());
      CHECK(std::memcmp(a.states[l].data(), b.states[l].data(), a.states[l].size() * sizeof(double)) == 0);
      CHECK(ca[l].steps == cb[l].steps);
      CHECK(ca[l].newton_iterations == cb[l].newton_iterations);
      CHECK(ca[l].factorizations == cb[l].factorizations);
      CHECK(ca[l].halved_steps == cb[l].halved_steps);
    }
    return count;
  }
};

}  // namespace

TEST_CASE_FIXTURE(Runs, "lanes: four runs of 0104_0001 in lanes are each run alone to the bit") {
  const LaneSteps count = compare();
  MESSAGE("steps in lanes: " << count.in_lanes << " of " << steps << ", handed back "
                             << count.handed_back);
  CHECK(count.in_lanes == steps - 1);  // all but the first, which makes each lane's factorization
  CHECK(count.handed_back == 0);
}

// Three Newton iterations at most: the steps that need a third correction take half steps, which
// lanes hand back; the runs are still each run alone to the bit.
TEST_CASE_FIXTURE(Runs, "lanes: steps handed back to the runs alone keep each run's states") {
  is.maximum_nonlinear_iterations = 3;
  steps = 200;
  const LaneSteps count = compare();
  MESSAGE("steps in lanes: " << count.in_lanes << ", handed back " << count.handed_back);
  CHECK(count.handed_back > 0);
}
