#include "lpn/observables.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "lpn/elements/rcr_bc.hpp"

namespace kessel::lpn {

ObservableAccumulator::ObservableAccumulator(const std::vector<Observable>& observables,
                                             double period)
    : observables_(observables), period_(period) {
  reset();
}

void ObservableAccumulator::reset() {
  const std::size_t n = observables_.size();
  min_.assign(n, std::numeric_limits<double>::infinity());
  max_.assign(n, -std::numeric_limits<double>::infinity());
  integral_.assign(n, 0.0);
  last_.assign(n, 0.0);
  at_.assign(n, NAN);
  target_.assign(n, 0.0);
  count_ = 0;
}

void ObservableAccumulator::set_start_phase(double phase) { start_phase_ = phase; }

// The recorded cycle starts at t_first_, at phase start_phase_: phase τ lies τ − start_phase_
// later (wrapped into [0, T)).
double ObservableAccumulator::target(std::size_t k) const {
  double offset = observables_[k].time - start_phase_;
  if (offset < 0.0) offset += period_;
  return t_first_ + offset;
}

void ObservableAccumulator::record(double t, const double* y, const double* /*ydot*/) {
  if (count_ == 0) {
    t_first_ = t;
    for (std::size_t k = 0; k < observables_.size(); ++k)
      if (observables_[k].statistic == Statistic::kAt) target_[k] = target(k);
  }
  for (std::size_t k = 0; k < observables_.size(); ++k) {
    const double v = y[observables_[k].variable];
    if (observables_[k].statistic == Statistic::kAt && std::isnan(at_[k])) {
      const double tk = target_[k];
      if (tk <= t) {
        const double w = count_ == 0 || t == t_last_ ? 1.0 : (tk - t_last_) / (t - t_last_);
        at_[k] = last_[k] + w * (v - last_[k]);
      }
    }
    min_[k] = std::min(min_[k], v);
    max_[k] = std::max(max_[k], v);
    if (count_ > 0) integral_[k] += 0.5 * (v + last_[k]) * (t - t_last_);
    last_[k] = v;
  }
  t_last_ = t;
  ++count_;
}

bool ObservableAccumulator::values(double* out) const {
  if (count_ < 2) return false;
  for (std::size_t k = 0; k < observables_.size(); ++k) {
    switch (observables_[k].statistic) {
      case Statistic::kMin: out[k] = min_[k]; break;
      case Statistic::kMax: out[k] = max_[k]; break;
      case Statistic::kAmplitude: out[k] = max_[k] - min_[k]; break;
      case Statistic::kMean: out[k] = integral_[k] / (t_last_ - t_first_); break;
      // Not reached: the phase lies past the last recorded step by rounding (τ = T).
      case Statistic::kAt: out[k] = std::isnan(at_[k]) ? last_[k] : at_[k]; break;
    }
  }
  return true;
}

ForwardModel::ForwardModel(const Model& model, SimulationSettings settings)
    : model_(model), settings_(std::move(settings)) {
  settings_.output_all_cycles = false;
  settings_.output_interval = 1;
  for (int i = 0; i < model.num_elements(); ++i) {
    if (dynamic_cast<const RcrBC*>(&model.element(i)) == nullptr) continue;
    const int p = model.element(i).first_parameter();
    outlets_.push_back({model.element(i).name(), i, p + RcrBC::kRp, p + RcrBC::kC, p + RcrBC::kRd});
  }
}

void ForwardModel::set_windkessel(std::vector<double>& params, int k, double Rp, double C,
                                  double Rd) const {
  const WindkesselOutlet& o = outlets_[static_cast<std::size_t>(k)];
  params[static_cast<std::size_t>(o.Rp)] = Rp;
  params[static_cast<std::size_t>(o.C)] = C;
  params[static_cast<std::size_t>(o.Rd)] = Rd;
}

SimulationSummary ForwardModel::evaluate(const double* params,
                                         const std::vector<Observable>& observables,
                                         Workspace& ws, double* out) const {
  ObservableAccumulator acc(observables, settings_.cardiac_period);
  SimulationSummary summary = simulate(model_, settings_, params, ws, acc);
  if (summary.status == SolveStatus::kOk && !acc.values(out)) summary.status = SolveStatus::kNonFinite;
  if (summary.status == SolveStatus::kOk)
    for (std::size_t k = 0; k < observables.size(); ++k)
      if (!std::isfinite(out[k])) summary.status = SolveStatus::kNonFinite;
  return summary;
}

}  // namespace kessel::lpn
