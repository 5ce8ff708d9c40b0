// Runs in lanes (lpn/lanes.hpp) against the same runs alone: W runs of a VMR model at its
// default parameters (the lanes need one pivot order, see lanes.hpp), unsteady phase only, one
// thread; ms per cardiac cycle per run. Work in progress, not in benchmarks/README.md.
//   build/benchmarks/lanes_vmr MODEL.json [lanes-only]
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "io/svzerod_model.hpp"
#include "lpn/integrator.hpp"
#include "lpn/lanes.hpp"
#include "lpn/simulation.hpp"
using namespace kessel;
using namespace kessel::lpn;
constexpr int W = Lanes::W;
int main(int argc, char** argv) {
  auto m = io::load_model_file(std::string(argv[1]));
  const Model& model = *m.model;
  const auto& s = m.settings;
  std::vector<double> params = model.default_parameters();
  IntegratorSettings is{s.rho_infty,
                        s.cardiac_period / (s.number_of_time_pts_per_cardiac_cycle - 1),
                        s.absolute_tolerance, s.maximum_nonlinear_iterations};
  EvalContext ctx{0.0, false, s.cardiac_period, nullptr};
  int steps = 9 * (s.number_of_time_pts_per_cardiac_cycle - 1);
  for (int rep = 0; rep < 9; ++rep) {
    std::vector<Workspace> sp;
    for (int l = 0; l < W; ++l) sp.emplace_back(model);
    Workspace* ws[W];
    const double* p[W];
    for (int l = 0; l < W; ++l) {
      ws[l] = &sp[l];
      p[l] = params.data();
      initialize_state(model, s, p[l], *ws[l]);
      GeneralizedAlpha(model, is).begin(p[l], ctx, *ws[l]);
    }
    auto t0 = std::chrono::steady_clock::now();
    GeneralizedAlpha ga(model, is);
    if (argc < 3)
      for (int l = 0; l < W; ++l)
        for (int i = 1; i <= steps; ++i) ga.step(p[l], is.dt * (i - 1), ctx, *ws[l]);
    auto t1 = std::chrono::steady_clock::now();
    for (int l = 0; l < W; ++l) {
      initialize_state(model, s, p[l], *ws[l]);
      GeneralizedAlpha(model, is).begin(p[l], ctx, *ws[l]);
    }
    auto t2 = std::chrono::steady_clock::now();
    SolveStatus st[W];
    auto c = step_lanes(model, is, p, ctx, ws, steps, st, nullptr);
    auto t3 = std::chrono::steady_clock::now();
    double a = std::chrono::duration<double>(t1 - t0).count(),
           b = std::chrono::duration<double>(t3 - t2).count();
    std::printf("alone %.3f ms/cycle/run  lanes %.3f ms/cycle/run  (%d in lanes)\n",
                1e3 * a / (9 * W), 1e3 * b / (9 * W), c.in_lanes);
  }
}
