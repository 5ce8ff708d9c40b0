#include "lpn/lanes.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#include "lpn/assembly.hpp"
#include "lpn/elements/blood_vessel.hpp"

// The vectors below pass by value only between functions of this file, inlined: no ABI to keep.
#pragma GCC diagnostic ignored "-Wpsabi"

// The kernels below in two versions, chosen when the program starts (each defined before its
// first call, as clang asks of a multiversioned function): AVX2 (one instruction per
// operation of the W = 4 lanes) where the processor has it, else the baseline's SSE2. Neither
// contracts a multiply and an add (no FMA), so both give the same bits.
// clang cannot pass the 32-byte vectors between the helpers below in its baseline clone: there
// the kernels are AVX2 alone, and lanes serve only where the processor has it (Lanes::supports).
#if defined(__clang__)
#define KESSEL_LANE_KERNEL __attribute__((target("avx2")))
#define KESSEL_LANE_HELPER __attribute__((target("avx2")))
constexpr bool kKernelsNeedAvx2 = true;
#else
#define KESSEL_LANE_KERNEL __attribute__((target_clones("avx2", "default")))
#define KESSEL_LANE_HELPER
constexpr bool kKernelsNeedAvx2 = false;
#endif

namespace kessel::lpn {

namespace {

constexpr int W = Lanes::W;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// One entry's W lanes as a vector (GCC's vector extension; each lane's operations are those
// of a scalar double, IEEE to the bit), loaded from and stored to interleaved arrays.
static_assert(W == 4);
typedef double v4 __attribute__((vector_size(32)));
typedef long long v4i __attribute__((vector_size(32)));
typedef unsigned long long v4u __attribute__((vector_size(32)));
KESSEL_LANE_HELPER inline v4 ld(const double* p) {
  v4 v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
KESSEL_LANE_HELPER inline void st(double* p, v4 v) { std::memcpy(p, &v, sizeof v); }
KESSEL_LANE_HELPER inline v4 vabs(v4 x) {
  return reinterpret_cast<v4>(reinterpret_cast<v4i>(x) & 0x7fffffffffffffffLL);
}
KESSEL_LANE_HELPER inline v4 splat(double a) { return v4{a, a, a, a}; }
// std::max(m, x) per lane (m if x is NaN).
KESSEL_LANE_HELPER inline v4 vmax(v4 m, v4 x) { return m < x ? x : m; }

// StenosisTerm::terms per lane, the same operations in the same order.
struct TermValues {
  v4 c0, c1, dc0_dQ, dc1_dQ, dc1_ddQ;
};
KESSEL_LANE_HELPER inline TermValues terms(v4 C, v4 S, v4 Q, v4 dQ) {
  const v4 absQ = vabs(Q);
  const v4i pos = Q > 0.0, neg = Q < 0.0;
  const v4 sgnQ = reinterpret_cast<v4>((pos & reinterpret_cast<v4i>(splat(1.0))) |
                                       (neg & reinterpret_cast<v4i>(splat(-1.0))));
  const v4 two_c = 2.0 * C;
  return {-S * absQ * Q, two_c * S * absQ * dQ, -2.0 * S * absQ, two_c * S * sgnQ * dQ,
          two_c * S * absQ};
}

// Lane l of src (n entries, scalar) into dst (interleaved), and back.
void put(const double* src, int n, int l, double* dst) {
  for (int i = 0; i < n; ++i) dst[i * W + l] = src[i];
}
void take(const double* src, int n, int l, double* dst) {
  for (int i = 0; i < n; ++i) dst[i] = src[i * W + l];
}
template <class V>
void put(const V& src, int l, std::vector<double>& dst) {
  dst.resize(src.size() * W);
  put(src.data(), static_cast<int>(src.size()), l, dst.data());
}

// dst = need ? a : b per lane, over n entries (dst may be b).
void select(const bool* need, const std::vector<double>& a, const std::vector<double>& b,
            std::vector<double>& dst) {
  const std::size_t n = a.size();
  for (std::size_t i = 0; i < n; i += W)
    for (int l = 0; l < W; ++l) dst[i + l] = need[l] ? a[i + l] : b[i + l];
}

}  // namespace

bool Lanes::supports(const Model& model, const Workspace& ws) {
  return !ws.stenosis.empty() && ws.nonlinear_other.empty() &&
         model.hard_valve_elements().empty() && !model.peer_newton_path() &&
         !model.time_varying_matrix() && !model.symbolic_lu().partial_replay() &&
         model.num_variables() > NumericLu::kMaxDenseInverse &&
         (!kKernelsNeedAvx2 || __builtin_cpu_supports("avx2"));
}

std::uint64_t Lanes::order_key(const Workspace& ws) {
  std::uint64_t h = 1469598103934665603ULL;  // FNV-1a over the index arrays
  auto mix = [&h](const std::vector<int>& v) {
    for (const int x : v) h = (h ^ static_cast<std::uint32_t>(x)) * 1099511628211ULL;
    h = (h ^ v.size()) * 1099511628211ULL;
  };
  const NumericLu& lu = ws.lu;
  for (const auto* v : {&lu.P_, &lu.Q_, &lu.l_ptr_, &lu.l_row_, &lu.u_ptr_, &lu.u_row_}) mix(*v);
  return h;
}

Lanes::Lanes(const Model& model, IntegratorSettings settings)
    : model_(model), settings_(settings), alpha_(model, settings) {}

bool Lanes::same_structure(const Workspace& a, const Workspace& b) const {
  if (a.M_rows.ptr != b.M_rows.ptr || a.M_rows.col != b.M_rows.col) return false;
  if (a.stenosis.size() != b.stenosis.size()) return false;
  for (std::size_t t = 0; t < a.stenosis.size(); ++t) {
    const StenosisTerm &p = a.stenosis[t], &q = b.stenosis[t];
    if (p.q_in != q.q_in || p.row0 != q.row0 || p.dy0 != q.dy0 || p.dy1 != q.dy1 ||
        p.dydot1 != q.dydot1)
      return false;
  }
  const NumericLu &x = a.lu, &y = b.lu;
  const bool usable = y.ready_ && y.scheduled_ && !y.updated_ && y.upd_slot_.empty();
  return usable && x.P_ == y.P_ && x.Q_ == y.Q_ && x.l_ptr_ == y.l_ptr_ && x.l_row_ == y.l_row_ &&
         x.u_ptr_ == y.u_ptr_ && x.u_row_ == y.u_row_;
}

bool Lanes::load(Spaces ws) {
  for (int l = 0; l < W; ++l) {
    ws_[l] = ws[l];
    if (!supports(model_, *ws[l]) || !same_structure(*ws[0], *ws[l])) return false;
  }
  const Workspace& w0 = *ws[0];
  const NumericLu& lu = w0.lu;
  n_ = model_.num_variables();
  nnz_ = model_.pattern().nnz();
  n_l_ = lu.n_l_;
  n_u_ = lu.n_u_;
  m_ptr_ = w0.M_rows.ptr;
  m_col_ = w0.M_rows.col;
  st_q_.clear();
  st_row_.clear();
  st_dy0_.clear();
  st_dy1_.clear();
  st_dydot1_.clear();
  for (const StenosisTerm& t : w0.stenosis) {
    st_q_.push_back(t.q_in);
    st_row_.push_back(t.row0);
    st_dy0_.push_back(t.dy0);
    st_dy1_.push_back(t.dy1);
    st_dydot1_.push_back(t.dydot1);
  }
  lu_ = &lu;  // the schedule the lanes replay and solve with (same_structure: every lane's)
  stenosis_slots_.clear();
  for (const std::vector<int>* v : {&st_dy0_, &st_dy1_, &st_dydot1_})
    stenosis_slots_.insert(stenosis_slots_.end(), v->begin(), v->end());
  std::sort(stenosis_slots_.begin(), stenosis_slots_.end());
  stenosis_slots_.erase(std::unique(stenosis_slots_.begin(), stenosis_slots_.end()),
                        stenosis_slots_.end());
  time_rows_.clear();  // the rows assemble_time stamps; the others of c_time stay as loaded
  for (const int e : model_.time_dependent_elements())
    for (int k = 0; k < model_.element(e).num_equations(); ++k)
      time_rows_.push_back(model_.element(e).first_equation() + k);
  gather(ws);
  return true;
}

// Every lane's values into the interleaved arrays.
void Lanes::gather(Spaces ws) {
  const auto n = static_cast<std::size_t>(n_);
  for (auto* v : {&y1_, &yd1_, &r_, &corr_, &work_}) v->assign(n * W, 0.0);
  z_.assign(2 * n * W, 0.0);
  for (int l = 0; l < W; ++l) {
    const Workspace& w = *ws[l];
    const NumericLu& lu = w.lu;
    put(w.y, l, y_);
    put(w.ydot, l, yd_);
    put(w.c_time, l, c_time_);
    put(w.c_solution, l, c_sol_);
    put(w.E, l, E_);
    put(w.F, l, F_);
    put(w.dc_dy, l, dc_dy_);
    put(w.dc_dydot, l, dc_dydot_);
    put(w.M_rows.val, l, m_val_);
    std::vector<double> C, S;
    for (const StenosisTerm& t : w.stenosis) {
      C.push_back(t.C);
      S.push_back(t.S);
    }
    put(C, l, st_C_);
    put(S, l, st_S_);
    put(lu.L_, l, cur_.L);
    put(lu.Us_, l, cur_.Us);
    put(lu.inv_diag_, l, cur_.inv_diag);
    put(w.stenosis_k, l, cur_.stenosis_k);
    lane_[l] = {w.factor_current, w.factor_fresh, w.chord_rate, w.counters};
  }
  const double a = alpha_.alpha_m(), b = alpha_.alpha_f() * alpha_.gamma() * settings_.dt;
  K_.resize(E_.size());
  for (std::size_t k = 0; k < K_.size(); ++k)
    K_[k] = a * (E_[k] + dc_dydot_[k]) + b * (F_[k] + dc_dy_[k]);
  prev_ = cur_;
  new_ = cur_;
  swapped_ = false;
}

void Lanes::store() const {
  const Factor& f = failed_ && swapped_ ? prev_ : cur_;
  for (int l = 0; l < W; ++l) {
    Workspace& w = *ws_[l];
    NumericLu& lu = w.lu;
    const Lane& s = failed_ ? lane_start_[l] : lane_[l];
    take(y_.data(), n_, l, w.y.data());
    take(yd_.data(), n_, l, w.ydot.data());
    take(f.L.data(), n_l_, l, lu.L_.data());
    take(f.Us.data(), n_u_, l, lu.Us_.data());
    take(f.inv_diag.data(), n_, l, lu.inv_diag_.data());
    take(f.stenosis_k.data(), static_cast<int>(w.stenosis_k.size()), l, w.stenosis_k.data());
    // As last assembled (GeneralizedAlpha::tangent reads ∂c/∂y, ∂c/∂ẏ); after a step handed
    // back, the step alone assembles them again before reading them.
    take(c_sol_.data(), n_, l, w.c_solution.data());
    take(dc_dy_.data(), nnz_, l, w.dc_dy.data());
    take(dc_dydot_.data(), nnz_, l, w.dc_dydot.data());
    lu.ready_ =
        true;  // its V_ (kept only for partial replays, which these models do not make) is stale
    lu.inverse_ready_ = false;
    w.factor_current = s.factor_current;
    w.factor_fresh = s.factor_fresh;
    w.chord_rate = s.chord_rate;
    w.counters = s.counters;
  }
}

void Lanes::y(int l, double* out) const { take(y_.data(), n_, l, out); }
void Lanes::ydot(int l, double* out) const { take(yd_.data(), n_, l, out); }

// GeneralizedAlpha::step_within with the predictor of non-peer models (integrator.cpp).
KESSEL_LANE_KERNEL bool Lanes::step(const double* const (&params)[W], const double (&t_n)[W],
                                    const EvalContext& ctx) {
  swapped_ = false;
  failed_ = true;
  std::copy(lane_, lane_ + W, lane_start_);
  const double dt = settings_.dt, am = alpha_.alpha_m(), af = alpha_.alpha_f();
  const std::size_t nw = static_cast<std::size_t>(n_) * W;
  double* __restrict yd_am = z_.data();
  double* __restrict y_af = z_.data() + nw;
  for (std::size_t i = 0; i < nw; ++i) {
    y1_[i] = y_[i] + dt * yd_[i];
    yd1_[i] = yd_[i];
    yd_am[i] = yd_[i] + am * (yd1_[i] - yd_[i]);
    y_af[i] = y_[i] + af * (y1_[i] - y_[i]);
  }
  EvalContext at = ctx;
  for (int l = 0; l < W; ++l) {
    at.t = t_n[l] + af * dt;
    assemble_time(model_, params[l], at, *ws_[l]);
    const double* c = ws_[l]->c_time.data();
    for (const int i : time_rows_) c_time_[static_cast<std::size_t>(i) * W + l] = c[i];
  }
  failed_ = !newton();
  return !failed_;
}

// The stenosis terms at the iterate into c, dc/dy, dc/dẏ (StenosisTerm::store); with r0, r1
// (rows 0 and 1) from the correction when d is given (assemble_stenosis_residual).
KESSEL_LANE_KERNEL void Lanes::stenosis_terms(const double* d, v4* max_abs, v4i* nan) {
  const std::size_t nw = static_cast<std::size_t>(n_) * W;
  const double* yd_am = z_.data();
  const double* y_af = z_.data() + nw;
  const double* kk = cur_.stenosis_k.data();
  double* c = c_sol_.data();
  for (std::size_t t = 0; t < st_q_.size(); ++t) {
    const int q = st_q_[t] * W, i = st_row_[t] * W;
    const TermValues v = terms(ld(&st_C_[t * W]), ld(&st_S_[t * W]), ld(y_af + q), ld(yd_am + q));
    if (d != nullptr) {
      const v4 dq = ld(d + q);
      const v4 r0 = ld(kk + 2 * t * W) * dq - (v.c0 - ld(c + i));
      const v4 r1 = ld(kk + (2 * t + 1) * W) * dq - (v.c1 - ld(c + i + W));
      st(&r_[static_cast<std::size_t>(i)], r0);
      st(&r_[static_cast<std::size_t>(i + W)], r1);
      *nan |= (r0 != r0) | (r1 != r1);
      *max_abs = vmax(*max_abs, vmax(vabs(r0), vabs(r1)));
    }
    st(c + i, v.c0);
    st(c + i + W, v.c1);
    st(&dc_dy_[static_cast<std::size_t>(st_dy0_[t]) * W], v.dc0_dQ);
    st(&dc_dy_[static_cast<std::size_t>(st_dy1_[t]) * W], v.dc1_dQ);
    st(&dc_dydot_[static_cast<std::size_t>(st_dydot1_[t]) * W], v.dc1_ddQ);
  }
}

// max|·| per lane into res, NaN where a lane's sum was NaN or its maximum infinite.
void Lanes::finish(const v4& max_abs, const v4i& nan, const bool* finite, double* res) {
  for (int l = 0; l < W; ++l)
    res[l] = finite[l] && std::isfinite(max_abs[l]) && nan[l] == 0 ? max_abs[l] : kNaN;
}

// assemble_solution (stenosis terms) and assemble_residual, every lane.
KESSEL_LANE_KERNEL void Lanes::full_residual(double* res) {
  v4 max_abs = splat(0.0);
  v4i nan = {0, 0, 0, 0};
  stenosis_terms(nullptr, &max_abs, &nan);
  const double* z = z_.data();
  const double* val = m_val_.data();
  for (int i = 0; i < n_; ++i) {
    v4 s = ld(&c_time_[static_cast<std::size_t>(i) * W]) +
           ld(&c_sol_[static_cast<std::size_t>(i) * W]);
    for (int k = m_ptr_[i]; k < m_ptr_[i + 1]; ++k)
      s += ld(val + static_cast<std::size_t>(k) * W) *
           ld(z + static_cast<std::size_t>(m_col_[k]) * W);
    st(&r_[static_cast<std::size_t>(i) * W], -s);
    nan |= s != s;
    max_abs = vmax(max_abs, vabs(s));
  }
  const bool all[W] = {true, true, true, true};
  finish(max_abs, nan, all, res);
}

// assemble_stenosis_residual, every lane (a lane whose correction was not finite: NaN).
KESSEL_LANE_KERNEL void Lanes::stenosis_residual(const bool* finite, double* res) {
  std::fill(r_.begin(), r_.end(), 0.0);
  v4 max_abs = splat(0.0);
  v4i nan = {0, 0, 0, 0};
  stenosis_terms(corr_.data(), &max_abs, &nan);
  finish(max_abs, nan, finite, res);
}

// NumericLu::replay from the first column, every lane.
KESSEL_LANE_KERNEL void Lanes::replay(const double* K, Factor& out) {
  const NumericLu& lu = *lu_;
  V_.resize(static_cast<std::size_t>(n_l_ + n_u_ + n_) * W);
  double* V = V_.data();
  for (const int s : lu.fill_slot_)
    for (int l = 0; l < W; ++l) V[s * W + l] = 0.0;
  for (std::size_t q = 0; q < lu.in_slot_.size(); ++q)
    for (int l = 0; l < W; ++l) V[lu.in_slot_[q] * W + l] = K[lu.in_entry_[q] * W + l];
  for (const NumericLu::Op& op : lu.ops_) {
    double* t = V + op.t * W;
    const double *pa = V + op.a * W, *pb = V + op.b * W, *pd = V + op.d * W;
    for (int l = 0; l < W; ++l) {
      const double m = pa[l] / pd[l];
      t[l] -= m * pb[l];
    }
  }
  const double* d = V + static_cast<std::size_t>(n_l_ + n_u_) * W;
  for (int j = 0; j < n_ * W; ++j) out.inv_diag[j] = 1.0 / d[j];
  for (int m = 0; m < n_l_; ++m)
    for (int l = 0; l < W; ++l)
      out.L[lu.l_pos_[m] * W + l] = V[m * W + l] * out.inv_diag[lu.l_col_[m] * W + l];
  const double* U = V + static_cast<std::size_t>(n_l_) * W;
  for (int k = 0; k < n_u_; ++k)
    for (int l = 0; l < W; ++l)
      out.Us[lu.u_pos_[k] * W + l] = U[k * W + l] * out.inv_diag[lu.u_col_[k] * W + l];
}

// GeneralizedAlpha::refactor and NumericLu::factor (a replay of the shared pivot order) for the
// lanes in need; false if a lane's replay fails its checks (the scalar path then pivots anew).
KESSEL_LANE_KERNEL bool Lanes::refactor(const bool* need) {
  const double a = alpha_.alpha_m(), b = alpha_.alpha_f() * alpha_.gamma() * settings_.dt;
  // K = α_m(E + ∂c/∂ẏ) + α_f·γ·Δt(F + ∂c/∂y): anew at the stenosis terms' slots, the only ones
  // whose ∂c changes within a phase (the others are as load() computed them).
  for (const int k : stenosis_slots_)
    for (int l = 0; l < W; ++l) {
      const std::size_t j = static_cast<std::size_t>(k) * W + static_cast<std::size_t>(l);
      K_[j] = a * (E_[j] + dc_dydot_[j]) + b * (F_[j] + dc_dy_[j]);
    }
  for (std::size_t t = 0; t < st_q_.size(); ++t)
    for (int l = 0; l < W; ++l) {
      new_.stenosis_k[2 * t * W + l] = a * dc_dydot_[st_dy0_[t] * W + l] + b * dc_dy_[st_dy0_[t] * W + l];
      new_.stenosis_k[(2 * t + 1) * W + l] =
          a * dc_dydot_[st_dydot1_[t] * W + l] + b * dc_dy_[st_dy1_[t] * W + l];
    }
  replay(K_.data(), new_);
  for (int l = 0; l < W; ++l)
    if (need[l] && !checks(l, new_)) return false;
  merge(need);
  for (int l = 0; l < W; ++l) {
    if (!need[l]) continue;
    lane_[l].factor_current = true;
    ++lane_[l].counters.factorizations;
    lane_[l].chord_rate = 0.0;
  }
  return true;
}

// NumericLu::replay's checks of lane l's replay (always from the first column: without partial
// replays): finite pivots, multipliers within NumericLu::kMaxMultiplier.
bool Lanes::checks(int l, const Factor& f) const {
  const NumericLu& lu = *lu_;
  bool ok = true;
  const double* d = V_.data() + static_cast<std::size_t>(n_l_ + n_u_) * W;
  for (int j = 0; j < n_; ++j)
    ok &= std::fabs(d[j * W + l]) < kInf && std::fabs(f.inv_diag[j * W + l]) < kInf;
  for (int m = 0; m < n_l_; ++m)
    ok &= std::fabs(f.L[lu.l_pos_[m] * W + l]) <= NumericLu::kMaxMultiplier;
  return ok;
}

// The lanes in need take the new factorization, the others keep theirs. The first time in a step,
// the current one is kept as prev_ (the step's start, for store() if the step is handed back).
void Lanes::merge(const bool* need) {
  const bool first = !swapped_;
  if (first) {
    std::swap(cur_, prev_);
    swapped_ = true;
  }
  const Factor& old = first ? prev_ : cur_;  // a lane's refactorization earlier in the step stays
  select(need, new_.L, old.L, cur_.L);
  select(need, new_.Us, old.Us, cur_.Us);
  select(need, new_.inv_diag, old.inv_diag, cur_.inv_diag);
  select(need, new_.stenosis_k, old.stenosis_k, cur_.stenosis_k);
}

// NumericLu::solve_base, every lane.
KESSEL_LANE_KERNEL void Lanes::solve(double* rhs) {
  const NumericLu& lu = *lu_;
  double* w = work_.data();
  for (int k = 0; k < n_; ++k) st(w + k * W, ld(rhs + lu.P_[k] * W));
  const double* L = cur_.L.data();
  const double* U = cur_.Us.data();
  for (int m = 0; m < n_l_; ++m) {
    double* t = w + lu.sl_row_[m] * W;
    st(t, ld(t) - ld(L + m * W) * ld(w + lu.sl_col_[m] * W));
  }
  for (int k = 0; k < n_u_; ++k) {
    double* t = w + lu.su_row_[k] * W;
    st(t, ld(t) - ld(U + k * W) * ld(w + lu.su_col_[k] * W));
  }
  const double* inv = cur_.inv_diag.data();
  for (int k = 0; k < n_; ++k) st(rhs + lu.Q_[k] * W, ld(w + k * W) * ld(inv + k * W));
}

// The correction's finiteness per lane (integrator.cpp's all_finite) and the appendix B.1
// update of the active lanes.
KESSEL_LANE_KERNEL void Lanes::correct(const bool* active, bool* finite) {
  constexpr std::uint64_t kExponent = 0x7ff0000000000000ULL, kLowest = 0x0010000000000000ULL;
  const double dt = settings_.dt, am = alpha_.alpha_m(), g = alpha_.gamma();
  const double dy_step = g * dt, dyaf_step = alpha_.alpha_f() * g * dt;
  const std::size_t nw = static_cast<std::size_t>(n_) * W;
  const double* d = corr_.data();
  double* __restrict yd_am = z_.data();
  double* __restrict y_af = z_.data() + nw;
  double* __restrict y1 = y1_.data();
  double* __restrict yd1 = yd1_.data();
  v4u seen = {0, 0, 0, 0};
  for (std::size_t j = 0; j < nw; j += W)
    seen |= (reinterpret_cast<v4u>(ld(d + j)) & kExponent) + kLowest;
  for (int l = 0; l < W; ++l) finite[l] = (seen[l] >> 63) == 0;
  if (std::all_of(active, active + W, [](bool a) { return a; })) {
    for (std::size_t j = 0; j < nw; ++j) {
      yd1[j] += d[j];
      y1[j] += dy_step * d[j];
      yd_am[j] += am * d[j];
      y_af[j] += dyaf_step * d[j];
    }
    return;
  }
  // The converged lanes keep their values: a select by bit masks, one per lane.
  const v4i keep = {active[0] ? 0 : -1LL, active[1] ? 0 : -1LL, active[2] ? 0 : -1LL,
                    active[3] ? 0 : -1LL};
  auto blend = [&keep](v4 before, v4 after) KESSEL_LANE_HELPER {
    return reinterpret_cast<v4>((reinterpret_cast<v4i>(before) & keep) |
                                (reinterpret_cast<v4i>(after) & ~keep));
  };
  for (std::size_t j = 0; j < nw; j += W) {
    const v4 dj = ld(d + j), a = ld(yd1 + j), b = ld(y1 + j), c = ld(yd_am + j), e = ld(y_af + j);
    st(yd1 + j, blend(a, a + dj));
    st(y1 + j, blend(b, b + dy_step * dj));
    st(yd_am + j, blend(c, c + am * dj));
    st(y_af + j, blend(e, e + dyaf_step * dj));
  }
}

// GeneralizedAlpha::newton on the stenosis-only path, each lane's decisions its own.
bool Lanes::newton() {
  const double tol = settings_.absolute_tolerance;
  bool active[W], finite[W], fresh[W];
  double res[W], res_chord[W];
  std::fill(active, active + W, true);
  std::fill(finite, finite + W, true);
  std::fill(fresh, fresh + W, false);
  std::fill(res_chord, res_chord + W, 0.0);
  for (int k = 0; k < settings_.maximum_nonlinear_iterations; ++k) {
    if (k == 0)
      full_residual(res);
    else
      stenosis_residual(finite, res);
    bool need[W] = {}, any_active = false, any_need = false;
    for (int l = 0; l < W; ++l) {
      if (!active[l]) continue;
      Lane& s = lane_[l];
      if (std::isnan(res[l]) || std::isinf(res[l])) return false;
      if (res_chord[l] > 0.0) s.chord_rate = res[l] / res_chord[l];
      if (res[l] < tol) {
        active[l] = false;
        s.factor_fresh = fresh[l];
        ++s.counters.steps;
        continue;
      }
      if (k + 1 == settings_.maximum_nonlinear_iterations) return false;
      const bool chord = k > 0 && !fresh[l] && s.factor_current && settings_.chord &&
                         s.chord_rate * res[l] < 0.5 * tol;
      res_chord[l] = chord ? res[l] : 0.0;
      need[l] = !s.factor_current || (k > 0 && !chord);
      any_need |= need[l];
      any_active = true;
    }
    if (!any_active) {
      std::swap(y_, y1_);
      std::swap(yd_, yd1_);
      return true;
    }
    if (any_need && !refactor(need)) return false;
    for (int l = 0; l < W; ++l) {
      fresh[l] |= need[l];
      if (active[l]) ++lane_[l].counters.newton_iterations;
    }
    solve(r_.data());
    std::swap(r_, corr_);
    correct(active, finite);
  }
  return false;
}

LaneSteps run_lanes(const Model& model, const IntegratorSettings& settings,
                    const double* const (&params)[W], const EvalContext& ctx, Lanes::Spaces ws,
                    int i0, int i1, LaneClient& client, bool (&alive)[W]) {
  Lanes lanes(model, settings);
  LaneSteps count;
  const auto n = static_cast<std::size_t>(model.num_variables());
  std::vector<double> y(n), ydot(n);
  bool in_lanes = false, try_lanes = true;
  for (int i = i0; i <= i1; ++i) {
    const bool all_alive = std::all_of(alive, alive + W, [](bool a) { return a; });
    bool alone_only = false;
    double t[W];
    for (int l = 0; l < W; ++l) {
      if (!alive[l]) continue;
      t[l] = client.next_time(l);
      alone_only |= client.alone_only(l);
    }
    if (in_lanes && (alone_only || !all_alive)) {
      lanes.store();
      in_lanes = false;
      try_lanes = true;
    }
    if (!in_lanes && try_lanes && all_alive && !alone_only) {
      in_lanes = lanes.load(ws);
      // Refused before a run's first factorization: again after the next step; refused for
      // differing structures: again only after a step handed back (a new pivot order).
      try_lanes = !in_lanes &&
                  !std::all_of(ws, ws + W, [](const Workspace* w) { return w->lu.has_factor(); });
    }
    if (in_lanes) {
      if (lanes.step(params, t, ctx)) {
        ++count.in_lanes;
        for (int l = 0; l < W; ++l) {
          const bool states = client.wants_states(l);
          if (states) {
            lanes.y(l, y.data());
            lanes.ydot(l, ydot.data());
          }
          alive[l] = client.after_step(l, i, SolveStatus::kOk, states ? y.data() : nullptr,
                                       states ? ydot.data() : nullptr);
        }
        continue;
      }
      lanes.store();
      in_lanes = false;
      try_lanes = true;
      ++count.handed_back;
    }
    for (int l = 0; l < W; ++l) {
      if (!alive[l]) continue;
      const SolveStatus st = client.step_alone(l);
      alive[l] = client.after_step(l, i, st, ws[l]->y.data(), ws[l]->ydot.data());
    }
  }
  if (in_lanes) lanes.store();
  return count;
}

namespace {

// step_lanes' client: the plain clock, every state to the observer.
class Plain final : public LaneClient {
 public:
  Plain(const Model& model, const IntegratorSettings& settings, const double* const (&params)[W],
        const EvalContext& ctx, Lanes::Spaces ws, SolveStatus (&status)[W], LaneObserver* observer)
      : alone_(model, settings),
        dt_(settings.dt),
        params_(params),
        ctx_(ctx),
        ws_(ws),
        status_(status),
        observer_(observer) {}
  double next_time(int l) override { return dt_ * steps_[l]; }
  bool wants_states(int /*l*/) override { return observer_ != nullptr; }
  SolveStatus step_alone(int l) override {
    return alone_.step(params_[l], next_time(l), ctx_, *ws_[l]);
  }
  bool after_step(int l, int i, SolveStatus st, const double* y, const double* ydot) override {
    status_[l] = st;
    if (st != SolveStatus::kOk) return false;
    ++steps_[l];
    if (observer_ != nullptr && !observer_->after_step(l, i, y, ydot))
      status_[l] = SolveStatus::kStopped;
    return status_[l] == SolveStatus::kOk;
  }

 private:
  const GeneralizedAlpha alone_;
  double dt_;
  const double* const (&params_)[W];
  const EvalContext& ctx_;
  Lanes::Spaces ws_;
  SolveStatus (&status_)[W];
  LaneObserver* observer_;
  int steps_[W] = {};
};

}  // namespace

LaneSteps step_lanes(const Model& model, const IntegratorSettings& settings,
                     const double* const (&params)[W], const EvalContext& ctx, Lanes::Spaces ws,
                     int steps, SolveStatus (&status)[W], LaneObserver* observer) {
  std::fill(status, status + W, SolveStatus::kOk);
  Plain client(model, settings, params, ctx, ws, status, observer);
  bool alive[W];
  std::fill(alive, alive + W, true);
  return run_lanes(model, settings, params, ctx, ws, 1, steps, client, alive);
}

}  // namespace kessel::lpn
