#pragma once
// What a sampler needs from a forward solve: Windkessel parameters in, a few numbers out.
// Observables are min, max, amplitude (max − min: a chamber's stroke volume, a pulse pressure)
// or time mean (trapezoidal, exact for the piecewise-linear interpolant) of any variable over
// the last cardiac cycle, or its value at a
// phase of the cycle (linear interpolation between the two time steps around it; a waveform is
// one such observable per sample time), accumulated on the fly: nothing per time step is stored
// and no file is written. Thread-safe for distinct
// Workspaces; the Model and this object are shared read-only.
#include <string>
#include <vector>

#include "lpn/model.hpp"
#include "lpn/simulation.hpp"
#include "lpn/workspace.hpp"

namespace kessel::lpn {

enum class Statistic { kMin, kMax, kMean, kAt, kAmplitude };

struct Observable {
  int variable = -1;  // Model::variable_index
  Statistic statistic = Statistic::kMean;
  double time = 0.0;  // kAt: seconds from the cycle's start, in [0, T]
};

// One RCR outlet: its block name and where its Rp, C, Rd sit in the parameter vector.
struct WindkesselOutlet {
  std::string name;
  int element = -1;
  int Rp = -1, C = -1, Rd = -1;
};

// Accumulates min / max / trapezoidal mean of the observed variables over recorded states.
class ObservableAccumulator final : public StateObserver {
 public:
  // period: the cardiac period T; kAt's phases are placed in the recorded states, which must
  // span one cycle, from the phase of the first (set_start_phase after reset(); default 0).
  ObservableAccumulator(const std::vector<Observable>& observables, double period);
  void reset();
  void set_start_phase(double phase);
  void record(double t, const double* y, const double* ydot) override;
  // Values in the order of the observables; false if fewer than two states were recorded.
  bool values(double* out) const;

 private:
  const std::vector<Observable>& observables_;
  double period_, start_phase_ = 0.0;
  std::vector<double> min_, max_, integral_, last_, at_;  // at_: kAt's value (NaN until reached)
  std::vector<double> target_;  // kAt: the absolute time of its phase, set at the first record
  double t_first_ = 0.0, t_last_ = 0.0;
  double target(std::size_t k) const;  // kAt: the absolute time of observable k's phase
  int count_ = 0;
};

class ForwardModel {
 public:
  // settings are the model file's; output options are overridden to "last cycle, every step".
  ForwardModel(const Model& model, SimulationSettings settings);

  const Model& model() const { return model_; }
  const std::vector<WindkesselOutlet>& windkessels() const { return outlets_; }
  // Writes Rp, C, Rd of outlet k into a parameter vector (e.g. a copy of defaults()).
  void set_windkessel(std::vector<double>& params, int k, double Rp, double C, double Rd) const;
  const std::vector<double>& defaults() const { return model_.default_parameters(); }
  // Runs one forward simulation; out receives one value per observable.
  SimulationSummary evaluate(const double* params, const std::vector<Observable>& observables,
                             Workspace& ws, double* out) const;

 private:
  const Model& model_;
  SimulationSettings settings_;
  std::vector<WindkesselOutlet> outlets_;
};

}  // namespace kessel::lpn
