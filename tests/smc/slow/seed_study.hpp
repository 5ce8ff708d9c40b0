#pragma once
// Multi-seed studies of the sampler: run kessel::smc::run on S seeds, collect one estimate per
// seed for each quantity, and compare the seeds' mean with the truth and their spread with the
// Monte Carlo error of N independent exact draws.
//
// For S per-seed estimates x_s with mean x̄ and sample sd s:
//   z = (x̄ − truth) / (s / √S)                  must satisfy |z| ≤ 4 (a bias test);
//   κ = s² / σ_iid²,  σ_iid = MC error of N iid draws  (variance inflation of the sampler)
// must lie in [kappa_min, kappa_max]. A correct SMC sampler has κ ≳ 1 (its particles are
// positively correlated through resampling) and κ of a few; a kernel that does not mix or
// particles that share randomness blow κ up, and a sampler that reports too little spread
// pushes it below 1. log Z has no iid reference: its sd over seeds is bounded directly, and its
// z-score uses the lognormal bias of a log of an unbiased Ẑ, E[log Ẑ] ≈ log Z − Var(log Ẑ)/2.

#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

namespace kessel::smc::test {

struct Series {
  std::string name;
  double truth = 0.0;
  double iid_sd = 0.0;  // σ_iid; 0 for log Z (then max_sd bounds s)
  std::vector<double> x;
};

struct SeriesSummary {
  double mean = 0.0, sd = 0.0, z = 0.0, kappa = 0.0;
};

inline SeriesSummary summarize(const Series& s, bool log_normal_bias) {
  const double S = static_cast<double>(s.x.size());
  SeriesSummary r;
  for (double v : s.x) r.mean += v / S;
  double ss = 0.0;
  for (double v : s.x) ss += (v - r.mean) * (v - r.mean);
  r.sd = std::sqrt(ss / (S - 1.0));
  const double truth = log_normal_bias ? s.truth - 0.5 * r.sd * r.sd : s.truth;
  r.z = (r.mean - truth) / (r.sd / std::sqrt(S));
  r.kappa = s.iid_sd > 0.0 ? (r.sd * r.sd) / (s.iid_sd * s.iid_sd) : 0.0;
  return r;
}

// Measured at N = 2000 over 200 seeds, mixture kernel: κ = 0.91–1.13 (conjugate Gaussian),
// 0.95–1.07 (banana), 1.31–1.66 (two modes; 1.58 for the mode weight), sd of log Z 0.054, 0.051,
// 0.073; random walk: κ = 0.88–1.20 and 0.94–1.03, sd of log Z 0.085 and 0.049. The sampling sd
// of κ over 200 seeds is ≈ 0.1 κ, so [0.6, 3] leaves ≥ 4 of them on either side, and 0.15 is
// 1.8 times the largest log Z spread. Particles that share their move streams in groups of four
// give κ = 3.3–5.8 with every |z| < 3: only the spread check sees that.
struct SpreadBounds {
  double kappa_min = 0.6;
  double kappa_max = 3.0;
  double log_z_max_sd = 0.15;
};

// Checks |z| ≤ 4 and the spread of every series; prints one line per series, after label
// (ctest -V shows them). Series named "log Z" get the lognormal correction and the absolute sd bound.
inline void check_series(const std::vector<Series>& all, const SpreadBounds& bounds,
                         std::string_view label) {
  for (const Series& s : all) {
    const bool log_z = s.name == "log Z";
    const SeriesSummary r = summarize(s, log_z);
    char line[200];
    std::snprintf(line, sizeof line, "%-10s truth %+.5f  mean %+.5f  sd %.5f  z %+.2f  kappa %.2f",
                  s.name.c_str(), s.truth, r.mean, r.sd, r.z, r.kappa);
    MESSAGE(label << ": " << line);
    CAPTURE(line);
    CHECK(std::fabs(r.z) <= 4.0);
    if (log_z) {
      CHECK(r.sd <= bounds.log_z_max_sd);
    } else {
      CHECK(r.kappa >= bounds.kappa_min);
      CHECK(r.kappa <= bounds.kappa_max);
    }
  }
}

// σ_iid of a sample sd from N draws of a marginal with variance v and fourth central moment μ₄:
// Var(ŝ) ≈ (μ₄ − v²) / (4 v N).
inline double iid_sd_of_sd(double v, double mu4, int n) {
  return std::sqrt((mu4 - v * v) / (4.0 * v * n));
}

}  // namespace kessel::smc::test
