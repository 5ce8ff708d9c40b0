#include "lpn/elements/elastance_chamber.hpp"

#include "lpn/check.hpp"

namespace kessel::lpn {

namespace {
enum : int { Pin = 0, Qin = 1, Pout = 2, Qout = 3, Vc = 4 };

ActivationKind kind_of(const std::string& type) {
  const ActivationSpec* spec = find_activation(type);
  KESSEL_CHECK(spec != nullptr);  // the loader checked the type
  return spec->kind;
}
}  // namespace

ElastanceChamber::ElastanceChamber(Connections connections, std::vector<TimeFunction> parameters,
                                   int n_law)
    : Element(connections, std::move(parameters)),
      kind_(kind_of(connections.activation)),
      n_law_(n_law) {}

std::vector<std::pair<int, int>> ElastanceChamber::structure() const {
  return {{0, Pin}, {0, Vc}, {1, Pin}, {1, Pout}, {1, Qout}, {2, Qin}, {2, Qout}, {2, Vc}};
}

void ElastanceChamber::stamp_matrices(const double* p, const EvalContext& /*ctx*/,
                                      const Stamp& s) const {
  s.F(0, Pin, 1.0);
  s.F(1, Pin, 1.0);
  s.F(1, Pout, -1.0);
  s.E(1, Qout, -inductance(p));
  s.F(2, Qin, 1.0);
  s.F(2, Qout, -1.0);
  s.E(2, Vc, -1.0);
}

double ElastanceChamber::activation_at(const double* p, const EvalContext& ctx) const {
  if (ctx.time_values != nullptr) return ctx.time_values[0];  // stamp_time's, at this t
  return activation_now(p, ctx);
}

double ElastanceChamber::activation_now(const double* p, const EvalContext& ctx) const {
  if (kind_ == ActivationKind::kTwoHill)
    return two_hill_activation(p + n_law_, ctx.state_constants, ctx.t, ctx.period);
  return activation(kind_, p + n_law_, ctx.t, ctx.period, 1.0);
}

void ElastanceChamber::stamp_time(const double* p, const EvalContext& ctx, const Stamp& s) const {
  const double A = activation_now(p, ctx);
  if (ctx.time_values != nullptr) ctx.time_values[0] = A;
  const Law l = law(p, A);
  s.F(0, Vc, -l.E);
  s.c(0, l.E * l.V_rest);
}

void ElastanceChamber::compute_parameter_constants(const double* p, const EvalContext& ctx,
                                                   double* out) const {
  if (kind_ == ActivationKind::kTwoHill) two_hill_constants(p + n_law_, ctx.period, out);
}

}  // namespace kessel::lpn
