#include "smc/state.hpp"

namespace kessel::smc {

namespace {
template <class T, class F>
T sum_records(const std::vector<StageRecord>& records, F field) {
  T total{};
  for (const StageRecord& r : records) total += field(r);
  return total;
}
}  // namespace

long SmcState::evaluations() const {
  return sum_records<long>(records, [](const StageRecord& r) { return r.evaluations; });
}
long SmcState::failed_evaluations() const {
  return sum_records<long>(records, [](const StageRecord& r) { return r.failed_evaluations; });
}
long SmcState::outside_support() const {
  return sum_records<long>(records, [](const StageRecord& r) { return r.outside_support; });
}
long SmcState::surrogate_evaluations() const {
  return sum_records<long>(records, [](const StageRecord& r) { return r.surrogate_evaluations; });
}
double SmcState::seconds() const {
  return sum_records<double>(records, [](const StageRecord& r) { return r.seconds; });
}
double SmcState::likelihood_seconds() const {
  return sum_records<double>(records, [](const StageRecord& r) { return r.likelihood_seconds; });
}

}  // namespace kessel::smc
