#include "io/smc_checkpoint.hpp"

#include <bit>
#include <cstring>
#include <fstream>
#include <limits>
#include <filesystem>
#include <type_traits>

#include "io/csv_output.hpp"
#include "io/hash.hpp"
#include "io/input_error.hpp"

namespace kessel::io {

namespace {

static_assert(std::endian::native == std::endian::little, "checkpoints are little-endian");
constexpr char kMagic[8] = {'K', 'S', 'L', 'C', 'K', 'P', 'T', '1'};
// 2: with the particles' warm-start payloads; 3: with the surrogate ℓ̃ (delayed acceptance);
// 4: with the fidelity exponent β (multifidelity tempering) in the state and every record;
// 5: with the run's options (smc::SmcState::options, checked by smc::resume);
// 6: several runs' states, each with the particles' eves, and the Student-t share of the
// independent proposals (smc::KernelAdaptation::t_share); 7: with SmcOptions::waste_free
constexpr std::uint32_t kFormatVersion = 7;
// Runs per checkpoint at most (smc.runs is bounded far below).
constexpr std::uint32_t kMaxRuns = 4096;

class Writer {
 public:
  template <class T>
  void put(T v) {
    static_assert(std::is_trivially_copyable_v<T>);
    bytes_.append(reinterpret_cast<const char*>(&v), sizeof v);
  }
  void put(const Eigen::VectorXd& v) { raw(v.data(), v.size()); }
  void put(const Eigen::MatrixXd& m) { raw(m.data(), m.size()); }
  std::string& bytes() { return bytes_; }

 private:
  void raw(const double* p, Eigen::Index n) {
    if (n == 0) return;  // an empty matrix's data() may be null
    bytes_.append(reinterpret_cast<const char*>(p), static_cast<std::size_t>(n) * sizeof(double));
  }
  std::string bytes_;
};

class Reader {
 public:
  Reader(const std::string& path, std::string_view bytes) : path_(path), bytes_(bytes) {}
  template <class T>
  T get() {
    T v;
    take(&v, sizeof v);
    return v;
  }
  void get(Eigen::VectorXd& v) { take(v.data(), static_cast<std::size_t>(v.size()) * sizeof(double)); }
  void get(Eigen::MatrixXd& m) { take(m.data(), static_cast<std::size_t>(m.size()) * sizeof(double)); }
  bool at_end() const { return pos_ == bytes_.size(); }
  [[noreturn]] void fail(const std::string& problem) const { throw InputError(path_, "", problem); }

 private:
  void take(void* dst, std::size_t n) {
    if (n == 0) return;  // an empty matrix's data() may be null
    if (bytes_.size() - pos_ < n) fail("SMC checkpoint is truncated");
    std::memcpy(dst, bytes_.data() + pos_, n);
    pos_ += n;
  }
  const std::string& path_;
  std::string_view bytes_;
  std::size_t pos_ = 0;
};

void put_record(Writer& w, const smc::StageRecord& r) {
  w.put<std::int32_t>(r.stage);
  w.put(r.zeta);
  w.put(r.beta);
  w.put(r.ess);
  w.put<std::uint8_t>(r.resampled ? 1 : 0);
  w.put<std::int32_t>(r.mcmc_steps);
  for (double x : {r.acceptance_rate, r.rw_acceptance, r.imh_acceptance, r.imh_share, r.rw_scale,
                   r.decorrelation})
    w.put(x);
  for (long x : {r.evaluations, r.failed_evaluations, r.outside_support, r.surrogate_evaluations,
                 r.screened})
    w.put<std::int64_t>(x);
  for (double x : {r.log_evidence_increment, r.log_evidence, r.seconds, r.likelihood_seconds}) w.put(x);
}

void put_options(Writer& w, const smc::SmcOptions& o) {
  for (int x : {o.particles, static_cast<int>(o.resampling), static_cast<int>(o.kernel), o.mcmc_steps,
                o.min_mcmc_steps, o.max_mcmc_steps, o.surrogate_tempering ? 1 : 0, o.threads, o.max_stages,
                o.waste_free})
    w.put<std::int32_t>(x);
  for (double x : {o.ess_target, o.resample_threshold, o.decorrelation_target, o.final_decorrelation_target,
                   o.rw_target_acceptance, o.imh_inflation, o.min_kernel_share})
    w.put(x);
  w.put(o.seed);
}

smc::SmcOptions get_options(Reader& in) {
  smc::SmcOptions o;
  int resampling = 0, kernel = 0, tempering = 0;
  for (int* x : {&o.particles, &resampling, &kernel, &o.mcmc_steps, &o.min_mcmc_steps, &o.max_mcmc_steps,
                 &tempering, &o.threads, &o.max_stages, &o.waste_free})
    *x = in.get<std::int32_t>();
  o.resampling = static_cast<smc::ResamplingScheme>(resampling);
  o.kernel = static_cast<smc::KernelType>(kernel);
  o.surrogate_tempering = tempering != 0;
  for (double* x : {&o.ess_target, &o.resample_threshold, &o.decorrelation_target, &o.final_decorrelation_target,
                    &o.rw_target_acceptance, &o.imh_inflation, &o.min_kernel_share})
    *x = in.get<double>();
  o.seed = in.get<std::uint64_t>();
  return o;
}

smc::StageRecord get_record(Reader& in) {
  smc::StageRecord r;
  r.stage = in.get<std::int32_t>();
  r.zeta = in.get<double>();
  r.beta = in.get<double>();
  r.ess = in.get<double>();
  r.resampled = in.get<std::uint8_t>() != 0;
  r.mcmc_steps = in.get<std::int32_t>();
  for (double* x : {&r.acceptance_rate, &r.rw_acceptance, &r.imh_acceptance, &r.imh_share,
                    &r.rw_scale, &r.decorrelation})
    *x = in.get<double>();
  for (long* x : {&r.evaluations, &r.failed_evaluations, &r.outside_support,
                  &r.surrogate_evaluations, &r.screened})
    *x = static_cast<long>(in.get<std::int64_t>());
  for (double* x : {&r.log_evidence_increment, &r.log_evidence, &r.seconds, &r.likelihood_seconds})
    *x = in.get<double>();
  return r;
}

void put_state(Writer& w, const smc::SmcState& s) {
  w.put<std::int32_t>(s.stage);
  w.put(s.zeta);
  w.put(s.beta);
  w.put(s.log_evidence);
  w.put<std::int32_t>(s.particles.dimension());
  w.put<std::int32_t>(s.particles.size());
  w.put(s.particles.theta);
  w.put(s.particles.log_weight);
  w.put(s.particles.log_likelihood);
  w.put(s.particles.log_prior);
  const Eigen::VectorXd& lt = s.particles.surrogate_log_likelihood;  // NaN: not evaluated
  w.put(lt.size() == s.particles.size()
            ? lt : Eigen::VectorXd::Constant(s.particles.size(), std::numeric_limits<double>::quiet_NaN()).eval());
  w.put<std::int32_t>(static_cast<std::int32_t>(s.particles.payload.rows()));
  w.put(s.particles.payload);
  const bool eves = s.particles.eve.size() == static_cast<std::size_t>(s.particles.size());
  w.put<std::uint8_t>(eves ? 1 : 0);
  for (std::size_t i = 0; eves && i < s.particles.eve.size(); ++i) w.put<std::int32_t>(s.particles.eve[i]);
  w.put(s.adaptation.rw_scale);
  w.put(s.adaptation.imh_share);
  w.put(s.adaptation.t_share);
  w.put(s.seed);
  w.put<std::int32_t>(s.stream_version);
  put_options(w, s.options);
  w.put<std::int32_t>(static_cast<std::int32_t>(s.records.size()));
  for (const auto& r : s.records) put_record(w, r);
}

smc::SmcState get_state(Reader& body, std::size_t file_size) {
  smc::SmcState s;
  s.stage = body.get<std::int32_t>();
  s.zeta = body.get<double>();
  s.beta = body.get<double>();
  s.log_evidence = body.get<double>();
  const int d = body.get<std::int32_t>(), n = body.get<std::int32_t>();
  // θ and the four per-particle vectors take at least (d + 4)·n·8 bytes of the file.
  if (d < 0 || n < 0 || (static_cast<double>(d) + 4.0) * n * 8.0 > static_cast<double>(file_size))
    body.fail("SMC checkpoint has an impossible cloud size");
  s.particles.resize(d, n);
  body.get(s.particles.theta);
  body.get(s.particles.log_weight);
  body.get(s.particles.log_likelihood);
  body.get(s.particles.log_prior);
  body.get(s.particles.surrogate_log_likelihood);
  // What the engine never stores: a non-finite θ, and NaN or +∞ log-weights or log-likelihoods
  // (−∞ is a zero weight or a failed evaluation).
  auto below_inf = [](const Eigen::VectorXd& v) { return (v.array() < std::numeric_limits<double>::infinity()).all(); };
  if (!s.particles.theta.allFinite() || !below_inf(s.particles.log_weight) || !below_inf(s.particles.log_likelihood))
    body.fail("SMC checkpoint has a non-finite parameter, or a NaN or +inf weight or log-likelihood");
  const int p = body.get<std::int32_t>();
  if (p < 0 || static_cast<double>(p) * n * 8.0 > static_cast<double>(file_size))
    body.fail("SMC checkpoint has an impossible payload size");
  s.particles.payload.resize(p, n);
  body.get(s.particles.payload);
  s.particles.eve.clear();
  if (body.get<std::uint8_t>() != 0) {
    for (int i = 0; i < n; ++i) {
      const std::int32_t e = body.get<std::int32_t>();
      if (e < 0 || e >= n) body.fail("SMC checkpoint has an eve outside the cloud");
      s.particles.eve.push_back(e);
    }
  }
  s.adaptation.rw_scale = body.get<double>();
  s.adaptation.imh_share = body.get<double>();
  s.adaptation.t_share = body.get<double>();
  s.seed = body.get<std::uint64_t>();
  s.stream_version = body.get<std::int32_t>();
  s.options = get_options(body);
  const int records = body.get<std::int32_t>();
  if (records < 0 || records > 1000000) body.fail("SMC checkpoint has an impossible stage count");
  for (int k = 0; k < records; ++k) s.records.push_back(get_record(body));
  return s;
}

}  // namespace

void write_smc_checkpoint(const std::string& path, const std::vector<const smc::SmcState*>& states,
                          std::uint64_t identity) {
  Writer w;
  w.bytes().append(kMagic, sizeof kMagic);
  w.put(kFormatVersion);
  w.put(identity);
  w.put<std::uint32_t>(static_cast<std::uint32_t>(states.size()));
  for (const smc::SmcState* s : states) put_state(w, *s);
  w.put(fnv1a(w.bytes()));
  write_file_atomically(path, w.bytes());
}

void write_smc_checkpoint(const std::string& path, const smc::SmcState& state, std::uint64_t identity) {
  write_smc_checkpoint(path, std::vector<const smc::SmcState*>{&state}, identity);
}

bool is_smc_checkpoint(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  char magic[sizeof kMagic] = {};
  return in.read(magic, sizeof magic) && std::memcmp(magic, kMagic, sizeof kMagic) == 0;
}

std::optional<SmcCheckpoint> read_smc_checkpoint(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return std::nullopt;
  const std::string bytes = read_file_bytes(path);
  Reader in(path, bytes);
  if (bytes.size() < sizeof kMagic + sizeof(std::uint64_t) ||
      std::memcmp(bytes.data(), kMagic, sizeof kMagic) != 0)
    in.fail("not a kessel SMC checkpoint");
  std::uint64_t stored;
  std::memcpy(&stored, bytes.data() + bytes.size() - sizeof stored, sizeof stored);
  if (fnv1a(std::string_view(bytes).substr(0, bytes.size() - sizeof stored)) != stored)
    in.fail("SMC checkpoint is corrupt (checksum mismatch)");
  Reader body(path, std::string_view(bytes).substr(sizeof kMagic, bytes.size() - sizeof kMagic - sizeof stored));
  if (body.get<std::uint32_t>() != kFormatVersion) in.fail("SMC checkpoint of another format version");
  SmcCheckpoint c;
  c.identity = body.get<std::uint64_t>();
  const std::uint32_t runs = body.get<std::uint32_t>();
  if (runs == 0 || runs > kMaxRuns) in.fail("SMC checkpoint has an impossible run count");
  for (std::uint32_t k = 0; k < runs; ++k) c.states.push_back(get_state(body, bytes.size()));
  if (!body.at_end()) in.fail("SMC checkpoint has trailing bytes");
  return c;
}

}  // namespace kessel::io
