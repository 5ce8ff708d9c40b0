#include "io/posterior_file.hpp"

#include <algorithm>
#include <limits>
#include <set>
#include <span>
#include <stdexcept>

namespace kessel::io {

namespace {

// An Eigen array's memory; column-major d × n is the row-major (n, d) array the file stores.
template <class Derived>
std::span<const double> flat(const Eigen::PlainObjectBase<Derived>& m) {
  return {m.data(), static_cast<std::size_t>(m.size())};
}

std::string size_text(Eigen::Index rows, Eigen::Index cols) {
  return std::to_string(rows) + " × " + std::to_string(cols);
}

bool unique(const std::vector<std::string>& names) {
  return std::set<std::string>(names.begin(), names.end()).size() == names.size();
}

std::size_t longest(const std::vector<std::vector<PosteriorStage>>& runs) {
  std::size_t S = 0;
  for (const auto& r : runs) S = std::max(S, r.size());
  return S;
}

// The (chain, stage) table of one stage variable, NaN after a shorter run's last stage.
template <class Member>
std::vector<double> stage_table(const std::vector<std::vector<PosteriorStage>>& runs, Member m) {
  const std::size_t S = longest(runs);
  std::vector<double> out(runs.size() * S, std::numeric_limits<double>::quiet_NaN());
  for (std::size_t k = 0; k < runs.size(); ++k)
    for (std::size_t s = 0; s < runs[k].size(); ++s) out[k * S + s] = static_cast<double>(runs[k][s].*m);
  return out;
}

void write_stages(netcdf::Group& root, const std::vector<std::vector<PosteriorStage>>& runs) {
  netcdf::Group g = root.create_group("smc_stages");
  g.add_index_dimension("chain", static_cast<std::int64_t>(runs.size()));
  g.add_index_dimension("stage", static_cast<std::int64_t>(longest(runs)));
  const std::vector<std::string> dims = {"chain", "stage"};
  g.add_variable("zeta", dims, stage_table(runs, &PosteriorStage::zeta));
  g.add_variable("beta", dims, stage_table(runs, &PosteriorStage::beta));
  g.add_variable("ess", dims, stage_table(runs, &PosteriorStage::ess));
  g.add_variable("acceptance_rate", dims, stage_table(runs, &PosteriorStage::acceptance_rate));
  g.add_variable("mcmc_steps", dims, stage_table(runs, &PosteriorStage::mcmc_steps));
  g.add_variable("evaluations", dims, stage_table(runs, &PosteriorStage::evaluations));
  g.add_variable("failed_evaluations", dims, stage_table(runs, &PosteriorStage::failed_evaluations));
  g.add_variable("log_evidence_increment", dims, stage_table(runs, &PosteriorStage::log_evidence_increment));
  g.add_variable("surrogate_evaluations", dims, stage_table(runs, &PosteriorStage::surrogate_evaluations));
  g.add_variable("screened", dims, stage_table(runs, &PosteriorStage::screened));
}

void write_diagnostics(netcdf::Group& root, const PosteriorData& data) {
  const PosteriorDiagnostics& x = data.diagnostics;
  netcdf::Group g = root.create_group("diagnostics");
  g.add_index_dimension("chain", data.chains);
  g.add_dimension("parameter", std::span<const std::string>(data.parameter_names));
  g.add_variable("rhat", {"parameter"}, flat(x.rhat));
  g.add_variable("ess_bulk", {"parameter"}, flat(x.ess_bulk));
  g.add_variable("ess_tail", {"parameter"}, flat(x.ess_tail));
  g.add_variable("mcse_mean", {"parameter"}, flat(x.mcse_mean));
  g.add_variable("mean", {"parameter"}, flat(x.mean));
  g.add_variable("sd", {"parameter"}, flat(x.sd));
  g.add_variable("log_evidence", {"chain"}, flat(x.chain_log_evidence));
  g.add_variable("log_evidence_sd", {"chain"}, flat(x.chain_log_evidence_sd));
  g.add_variable("eves", {"chain"}, std::span<const std::int64_t>(x.chain_eves));
  g.add_variable("genealogy_mcse_mean", {"chain", "parameter"}, flat(x.genealogy_mcse_mean));
}

void write_root_attributes(netcdf::Group& root, const PosteriorData& data) {
  root.set_attribute("config", data.config);
  root.set_attribute("kessel_version", data.kessel_version);
  root.set_attribute("warnings", data.warnings);
  root.set_attribute("seed", data.seed);
  root.set_attribute("log_evidence", data.log_evidence);
  root.set_attribute("log_evidence_se", data.diagnostics.log_evidence_se);
  for (const auto& [name, value] : data.attributes) root.set_attribute(name, value);
}

// A group over (chain, draw): K chains of the draws' n = columns / K each.
netcdf::Group create_draws_group(netcdf::Group& root, const std::string& name, const PosteriorData& data) {
  netcdf::Group g = root.create_group(name);
  g.add_index_dimension("chain", data.chains);
  g.add_index_dimension("draw", data.draws.cols() / data.chains);
  return g;
}

// posterior and sample_stats: the draws, (chain, draw).
void write_draws(netcdf::Group& root, const PosteriorData& data) {
  {
    netcdf::Group g = create_draws_group(root, "posterior", data);
    g.add_dimension("parameter", std::span<const std::string>(data.parameter_names));
    g.add_variable("theta", {"chain", "draw", "parameter"}, flat(data.draws));
  }
  netcdf::Group g = create_draws_group(root, "sample_stats", data);
  g.add_variable("log_likelihood", {"chain", "draw"}, flat(data.draw_log_likelihood));
  g.add_variable("log_prior", {"chain", "draw"}, flat(data.draw_log_prior));
}

void write_particles(netcdf::Group& root, const PosteriorData& data) {
  const std::int64_t K = data.chains;
  netcdf::Group g = root.create_group("smc_particles");
  g.add_index_dimension("chain", K);
  g.add_index_dimension("particle", data.particle_theta.cols() / K);
  g.add_dimension("parameter", std::span<const std::string>(data.parameter_names));
  g.add_variable("theta", {"chain", "particle", "parameter"}, flat(data.particle_theta));
  g.add_variable("log_weight", {"chain", "particle"}, flat(data.particle_log_weight));
  g.add_variable("log_likelihood", {"chain", "particle"}, flat(data.particle_log_likelihood));
  g.add_variable("log_prior", {"chain", "particle"}, flat(data.particle_log_prior));
}

void write_observed(netcdf::Group& root, const PosteriorData& data) {
  netcdf::Group g = root.create_group("observed_data");
  g.add_dimension("observable", std::span<const std::string>(data.observable_names));
  g.add_variable("y", {"observable"}, flat(data.observed));
  g.add_variable("sigma", {"observable"}, flat(data.sigma));
  for (std::size_t w = 0; w < data.waveforms.size(); ++w) {
    const PosteriorWaveform& wf = data.waveforms[w];
    const std::string name = "waveform_" + std::to_string(w), time = "time_" + std::to_string(w);
    const auto size = static_cast<Eigen::Index>(wf.times.size());
    g.add_dimension(time, std::span<const double>(wf.times));
    g.add_variable(name, {time}, flat(Eigen::VectorXd(data.observed.segment(wf.first, size))));
    g.add_variable(name + "_sigma", {time}, flat(Eigen::VectorXd(data.sigma.segment(wf.first, size))));
    g.set_variable_attribute(name, "variable", wf.variable);
  }
}

void write_predictive(netcdf::Group& root, const PosteriorData& data) {
  netcdf::Group g = create_draws_group(root, "posterior_predictive", data);
  g.add_dimension("observable", std::span<const std::string>(data.observable_names));
  g.add_variable("y", {"chain", "draw", "observable"}, flat(data.predictive));
  for (std::size_t w = 0; w < data.waveforms.size(); ++w) {
    const PosteriorWaveform& wf = data.waveforms[w];
    const std::string name = "waveform_" + std::to_string(w), time = "time_" + std::to_string(w);
    g.add_dimension(time, std::span<const double>(wf.times));
    // m × Kn column-major rows [first, first + size): the (chain, draw, time) array, row-major.
    const Eigen::MatrixXd rows = data.predictive.middleRows(wf.first, static_cast<Eigen::Index>(wf.times.size()));
    g.add_variable(name, {"chain", "draw", time}, flat(rows));
    g.set_variable_attribute(name, "variable", wf.variable);
  }
}

// The groups in the order of posterior_file.hpp.
void write_layout(netcdf::Group& root, const PosteriorData& data) {
  write_root_attributes(root, data);
  write_draws(root, data);
  write_diagnostics(root, data);
  write_stages(root, data.stages);
  write_particles(root, data);
  write_observed(root, data);
  write_predictive(root, data);
}

}  // namespace

bool PosteriorData::validate(std::string* why) const {
  const auto d = static_cast<Eigen::Index>(parameter_names.size());
  const auto m = static_cast<Eigen::Index>(observable_names.size());
  const Eigen::Index n = draws.cols(), N = particle_theta.cols();
  const auto fail = [&](const std::string& message) {
    if (why != nullptr) *why = message;
    return false;
  };
  const auto vector_of = [&](const Eigen::VectorXd& v, Eigen::Index size, const char* name,
                             const char* what) -> std::string {
    if (v.size() == size) return "";
    return std::string(name) + " has " + std::to_string(v.size()) + " entries, " + what + " has " +
           std::to_string(size);
  };
  if (d == 0) return fail("parameter_names is empty");
  if (chains < 1 || n % chains != 0 || N % chains != 0)
    return fail("chains = " + std::to_string(chains) + " does not divide the " + std::to_string(n) +
                " draws and " + std::to_string(N) + " particles into equal blocks");
  if (static_cast<int>(stages.size()) != chains)
    return fail("stages has " + std::to_string(stages.size()) + " runs, chains is " + std::to_string(chains));
  const PosteriorDiagnostics& x = diagnostics;
  for (const Eigen::VectorXd* v : {&x.rhat, &x.ess_bulk, &x.ess_tail, &x.mcse_mean, &x.mean, &x.sd})
    if (v->size() != d) return fail("diagnostics has a per-parameter vector of " + std::to_string(v->size()) + " entries, expected " + std::to_string(d));
  if (x.chain_log_evidence.size() != chains || x.chain_log_evidence_sd.size() != chains ||
      static_cast<int>(x.chain_eves.size()) != chains || x.genealogy_mcse_mean.rows() != d ||
      x.genealogy_mcse_mean.cols() != chains)
    return fail("diagnostics' per-chain arrays do not have chains = " + std::to_string(chains) + " entries");
  if (!unique(parameter_names)) return fail("parameter_names has duplicates");
  if (!unique(observable_names)) return fail("observable_names has duplicates");
  if (draws.rows() != d)
    return fail("draws is " + size_text(draws.rows(), n) + ", expected " + std::to_string(d) +
                " rows (one per parameter)");
  if (predictive.rows() != m || predictive.cols() != n)
    return fail("predictive is " + size_text(predictive.rows(), predictive.cols()) + ", expected " +
                size_text(m, n) + " (observables × draws)");
  if (particle_theta.rows() != d)
    return fail("particle_theta is " + size_text(particle_theta.rows(), N) + ", expected " +
                std::to_string(d) + " rows (one per parameter)");
  for (const std::string& problem :
       {vector_of(draw_log_likelihood, n, "draw_log_likelihood", "draws"),
        vector_of(draw_log_prior, n, "draw_log_prior", "draws"),
        vector_of(observed, m, "observed", "observable_names"),
        vector_of(sigma, m, "sigma", "observable_names"),
        vector_of(particle_log_weight, N, "particle_log_weight", "particle_theta"),
        vector_of(particle_log_likelihood, N, "particle_log_likelihood", "particle_theta"),
        vector_of(particle_log_prior, N, "particle_log_prior", "particle_theta")})
    if (!problem.empty()) return fail(problem);
  for (std::size_t w = 0; w < waveforms.size(); ++w)
    if (waveforms[w].times.empty() || waveforms[w].first < 0 ||
        waveforms[w].first + static_cast<Eigen::Index>(waveforms[w].times.size()) > m)
      return fail("waveforms[" + std::to_string(w) + "] lies outside the " + std::to_string(m) + " observables");
  for (const char* fixed : {"config", "kessel_version", "warnings", "seed", "log_evidence", "log_evidence_se"})
    if (attributes.count(fixed) != 0)
      return fail(std::string("attributes[\"") + fixed + "\"] would replace a fixed attribute");
  return true;
}

void write_posterior_file(const std::string& path, const PosteriorData& data) {
  std::string why;
  if (!data.validate(&why)) throw std::invalid_argument("PosteriorData for " + path + ": " + why);
  netcdf::write_netcdf_atomically(path, [&](netcdf::Group& root) { write_layout(root, data); });
}

}  // namespace kessel::io
