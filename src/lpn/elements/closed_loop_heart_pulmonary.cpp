#include "lpn/elements/closed_loop_heart_pulmonary.hpp"

#include "lpn/activation.hpp"
#include "lpn/elements/chamber_elastance_inductor_exponential.hpp"

namespace kessel::lpn {

namespace {

using H = ClosedLoopHeartPulmonary;

// Each valve: its flow variable, the upstream and downstream pressures, its resistance and the
// inductor equation it appears in.
struct ValveSpec {
  int Q, P_up, P_down, R, eq;
};
constexpr ValveSpec kValves[4] = {{H::kQra, H::kPin, H::kPrv, H::kRraV, 3},
                                  {H::kQrv, H::kPrv, H::kPpul, H::kRrvA, 6},
                                  {H::kQla, H::kPla, H::kPlv, H::kRlaV, 10},
                                  {H::kQlv, H::kPlv, H::kPout, H::kRlvAo, 13}};
enum : int { kTricuspid, kPulmonary, kMitral, kAortic };

// Closed while the downstream pressure is at least the upstream one and the flow is not positive.
bool open(const ValveSpec& v, const double* y) {
  return !(y[v.P_up] <= y[v.P_down] && y[v.Q] <= 0.0);
}

}  // namespace

std::vector<std::string> H::internal_variable_names() const {
  std::vector<std::string> out;
  for (const char* v : {"V_RA", "Q_RA", "P_RV", "V_RV", "Q_RV", "P_pul", "P_LA", "V_LA", "Q_LA",
                        "P_LV", "V_LV", "Q_LV"})
    out.push_back(std::string(v) + ":" + name());
  return out;
}

std::vector<std::pair<int, int>> H::structure() const {
  return {{0, kPin},  {0, kVra},   {1, kPout}, {1, kQout}, {1, kQlv},  {2, kVra},  {2, kQin},
          {2, kQra},  {3, kQra},   {3, kPin},  {3, kPrv},  {4, kPrv},  {4, kVrv},  {5, kVrv},
          {5, kQra},  {5, kQrv},   {6, kQrv},  {6, kPrv},  {6, kPpul}, {7, kPpul}, {7, kPla},
          {7, kQrv},  {8, kPla},   {8, kVla},  {9, kVla},  {9, kQrv},  {9, kQla},  {10, kQla},
          {10, kPla}, {10, kPlv},  {11, kPlv}, {11, kVlv}, {12, kVlv}, {12, kQla}, {12, kQlv},
          {13, kQlv}, {13, kPout}, {13, kPlv}};
}

std::vector<std::pair<int, int>> H::time_structure() const {
  return {{0, kVra}, {4, kVrv}, {8, kVla}, {11, kVlv}};
}

void H::stamp_matrices(const double* p, const EvalContext& /*ctx*/, const Stamp& s) const {
  s.F(0, kPin, 1.0);
  s.E(1, kPout, p[kCpa]);
  s.F(1, kQout, 1.0);
  s.E(2, kVra, 1.0);
  s.F(2, kQin, -1.0);
  s.E(3, kQra, p[kLraV]);
  s.F(3, kPin, -1.0);
  s.F(3, kPrv, 1.0);
  s.F(4, kPrv, 1.0);
  s.E(5, kVrv, 1.0);
  s.E(6, kQrv, p[kLrvA]);
  s.F(6, kPrv, -1.0);
  s.F(6, kPpul, 1.0);
  s.E(7, kPpul, p[kCp]);
  s.F(7, kPpul, 1.0 / p[kRpd]);
  s.F(7, kPla, -1.0 / p[kRpd]);
  s.F(8, kPla, 1.0);
  s.E(9, kVla, 1.0);
  s.E(10, kQla, p[kLlaV]);
  s.F(10, kPla, -1.0);
  s.F(10, kPlv, 1.0);
  s.F(11, kPlv, 1.0);
  s.E(12, kVlv, 1.0);
  s.E(13, kQlv, p[kLlvA]);
  s.F(13, kPout, 1.0);
  s.F(13, kPlv, -1.0);
}

double H::atrial_activation(const double* p, double t, double T) {
  return activation(ActivationKind::kWrappingCosine, p + kTsa, t, T, 1.0);  // {Tsa, tpwave}
}

double H::ventricular_elastance(double t, double T) { return fourier_elastance(t, T); }

void H::stamp_time(const double* p, const EvalContext& ctx, const Stamp& s) const {
  const double A = atrial_activation(p, ctx.t, ctx.period);
  if (ctx.time_values != nullptr) ctx.time_values[0] = A;
  const double e = ventricular_elastance(ctx.t, ctx.period);
  const double E_rv = e * p[kErvS], E_lv = e * p[kElvS];
  s.F(0, kVra, -A * p[kEmaxRa]);
  s.F(4, kVrv, -E_rv);
  s.c(4, E_rv * p[kVrvU]);
  s.F(8, kVla, -A * p[kEmaxLa]);
  s.F(11, kVlv, -E_lv);
  s.c(11, E_lv * p[kVlvU]);
}

void H::stamp_solution(const double* p, const double* y, const double* /*ydot*/,
                       const EvalContext& ctx, const Stamp& s) const {
  const double A =
      ctx.time_values != nullptr ? ctx.time_values[0] : atrial_activation(p, ctx.t, ctx.period);
  const PassivePressure ra = exponential_passive(p[kKxpRa], p[kKxvRa], p[kVasoRa], y[kVra]);
  const PassivePressure la = exponential_passive(p[kKxpLa], p[kKxvLa], p[kVasoLa], y[kVla]);
  s.c(0, A * p[kEmaxRa] * p[kVasoRa] + ra.value * (A - 1.0));
  s.dc_dy(0, kVra, ra.slope * (A - 1.0));
  s.c(8, A * p[kEmaxLa] * p[kVasoLa] + la.value * (A - 1.0));
  s.dc_dy(8, kVla, la.slope * (A - 1.0));
  double v[4];
  for (int k = 0; k < 4; ++k) v[k] = open(kValves[k], y) ? 1.0 : 0.0;
  // Each open valve's flow leaves its upstream volume equation, enters its downstream one and
  // meets its resistance in its own inductor equation (header, equations 1–13).
  const double t = v[kTricuspid], pu = v[kPulmonary], m = v[kMitral], a = v[kAortic];
  s.c(1, -a * y[kQlv]);
  s.dc_dy(1, kQlv, -a);
  s.c(2, t * y[kQra]);
  s.dc_dy(2, kQra, t);
  s.c(5, -t * y[kQra] + pu * y[kQrv]);
  s.dc_dy(5, kQra, -t);
  s.dc_dy(5, kQrv, pu);
  s.c(7, -pu * y[kQrv]);
  s.dc_dy(7, kQrv, -pu);
  s.c(9, -pu * y[kQrv] + m * y[kQla]);
  s.dc_dy(9, kQrv, -pu);
  s.dc_dy(9, kQla, m);
  s.c(12, -m * y[kQla] + a * y[kQlv]);
  s.dc_dy(12, kQla, -m);
  s.dc_dy(12, kQlv, a);
  for (int k = 0; k < 4; ++k) {
    const ValveSpec& vs = kValves[k];
    s.c(vs.eq, p[vs.R] * v[k] * y[vs.Q]);
    s.dc_dy(vs.eq, vs.Q, p[vs.R] * v[k]);
  }
}

int H::closed_flows(const double* y, int* out) const {
  int n = 0;
  for (const ValveSpec& v : kValves)
    if (!open(v, y)) out[n++] = v.Q;
  return n;
}

}  // namespace kessel::lpn
