#pragma once
// Activation functions A(t) ∈ [0, 1] of the elastance chambers (svZeroDSolver's
// `activation_function` object of a chamber): the fraction of active elastance at time t of a
// heart beat of period T. Each is periodic in t with period T.
//   half_cosine      (t_active, t_twitch):  τ = t mod T, τ_c = max(0, τ − t_active),
//                    A = ½[1 − cos(2π·τ_c/t_twitch)] while τ_c ≤ t_twitch, else 0.
//   piecewise_cosine (contract_start t_C, relax_start t_R, contract_duration T_C,
//                    relax_duration T_R):  u = (t − t_C) mod T, v = (t − t_R) mod T in [0, T),
//                    A = ½[1 − cos(πu/T_C)] if u < T_C, else ½[1 + cos(πv/T_R)] if v < T_R, else 0.
//                    (svZeroDSolver takes C's fmod, negative before t_C in the first beat; kessel
//                    wraps into [0, T), so a window that crosses the end of a beat is periodic
//                    from the first beat on. The two agree whenever t_C + T_C ≤ T and
//                    t_R + T_R ≤ T, as in the peer's cases.)
//   two_hill         (t_shift, tau_1, tau_2, m1, m2):  s = (t − t_shift) mod T in [0, T),
//                    g_i = (s/τ_i)^m_i,  A = N·g₁/(1 + g₁)·1/(1 + g₂), N = 1/max over [0, T) of
//                    the product (Kaiser et al. 2022), so that max A = 1. The maximum is found
//                    exactly (the root of d ln A/ds, bisection); the peer samples s every 10⁻⁵.
//   wrapping_cosine  (Tsa, tpwave):  the atrial activation of Sankaran et al. 2012 / Menon et al.
//                    2023, a raised cosine of duration T_sa = Tsa·T that ends at t_p = T/tpwave
//                    and wraps across the start of the beat:  τ = t mod T,
//                    A = ½[1 − cos(2π(τ − t_p + T_sa)/T_sa)] if τ ≤ t_p,
//                    A = ½[1 − cos(2π(τ − t_p − T + T_sa)/T_sa)] if τ ≥ T − T_sa + t_p, else 0.
//   fourier          (no parameters): the 25-mode ventricular elastance series of J. Tran's
//                    tuning framework (Menon et al. 2023), θ = 2π(t mod T)/T,
//                    f(θ) = Σₖ aₖ·cos(kθ) − bₖ·sin(kθ),  A = (f − min f)/(max f − min f),
//                    min and max over the scan θ = 2πk/10⁴ as svZeroDSolver defines them: the
//                    chambers' Emax, Emin were tuned with that scaling, and the true extremes
//                    move the peer's closedLoopHeart_singleVessel_decomposed results by 5·10⁻⁷.
#include <span>
#include <string>
#include <vector>

namespace kessel::lpn {

enum class ActivationKind { kHalfCosine, kPiecewiseCosine, kTwoHill, kWrappingCosine, kFourier };

struct ActivationSpec {
  std::string type;  // the JSON "type"
  ActivationKind kind;
  std::vector<std::string> parameters;  // JSON keys, in the element's parameter order
  std::vector<bool> positive;           // must be > 0 (durations, time constants, exponents)
};

const std::vector<ActivationSpec>& activation_specs();
// nullptr if unknown.
const ActivationSpec* find_activation(const std::string& type);
std::string activation_types();  // "half_cosine, piecewise_cosine, two_hill"

// A(t) for parameters `a` (in ActivationSpec order); `normalization` is two_hill's N.
double activation(ActivationKind kind, const double* a, double t, double T, double normalization);
// two_hill's N from its parameters a (t_shift, tau_1, tau_2, m1, m2) and T.
double two_hill_normalization(const double* a, double T);
// two_hill's A(t) from constants fixed once per solve, c = {N, ln tau_1, ln tau_2}: the two
// powers as exponentials of one logarithm (activation's value within a few ulps, a third of
// its cost, at every step of a four-chamber heart).
constexpr int kTwoHillConstants = 3;
void two_hill_constants(const double* a, double T, double* c);
double two_hill_activation(const double* a, const double* c, double t, double T);
// fourier's coefficients (aₖ, bₖ), k = 0 … 24.
struct FourierMode {
  double a, b;
};
std::span<const FourierMode> fourier_modes();
// The series itself, Σₖ aₖ·cos(kθ) − bₖ·sin(kθ) at θ = 2π·t/T, before fourier scales it to [0, 1]
// (ClosedLoopHeartAndPulmonary's ventricular elastance).
double fourier_elastance(double t, double T);

}  // namespace kessel::lpn
