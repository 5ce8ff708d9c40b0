#include "io/posterior_file.hpp"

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

template <class Member>
std::vector<std::int64_t> stage_column(const std::vector<PosteriorStage>& stages, Member m) {
  std::vector<std::int64_t> out;
  for (const PosteriorStage& s : stages) out.push_back(s.*m);
  return out;
}

template <class Member>
std::vector<double> stage_values(const std::vector<PosteriorStage>& stages, Member m) {
  std::vector<double> out;
  for (const PosteriorStage& s : stages) out.push_back(s.*m);
  return out;
}

void write_layout(netcdf::Group& root, const PosteriorData& data) {
  root.set_attribute("config", data.config);
  root.set_attribute("kessel_version", data.kessel_version);
  root.set_attribute("warnings", data.warnings);
  root.set_attribute("seed", data.seed);
  root.set_attribute("log_evidence", data.log_evidence);
  for (const auto& [name, value] : data.attributes) root.set_attribute(name, value);

  const std::int64_t n = data.draws.cols();
  const std::span<const std::string> parameters(data.parameter_names);
  const std::span<const std::string> observables(data.observable_names);
  {
    netcdf::Group g = root.create_group("posterior");
    g.add_index_dimension("chain", 1);
    g.add_index_dimension("draw", n);
    g.add_dimension("parameter", parameters);
    g.add_variable("theta", {"chain", "draw", "parameter"}, flat(data.draws));
  }
  {
    netcdf::Group g = root.create_group("sample_stats");
    g.add_index_dimension("chain", 1);
    g.add_index_dimension("draw", n);
    g.add_variable("log_likelihood", {"chain", "draw"}, flat(data.draw_log_likelihood));
    g.add_variable("log_prior", {"chain", "draw"}, flat(data.draw_log_prior));
  }
  {
    netcdf::Group g = root.create_group("smc_stages");
    const auto& s = data.stages;
    g.add_index_dimension("stage", static_cast<std::int64_t>(s.size()));
    g.add_variable("zeta", {"stage"}, stage_values(s, &PosteriorStage::zeta));
    g.add_variable("beta", {"stage"}, stage_values(s, &PosteriorStage::beta));
    g.add_variable("ess", {"stage"}, stage_values(s, &PosteriorStage::ess));
    g.add_variable("acceptance_rate", {"stage"}, stage_values(s, &PosteriorStage::acceptance_rate));
    g.add_variable("mcmc_steps", {"stage"}, stage_column(s, &PosteriorStage::mcmc_steps));
    g.add_variable("evaluations", {"stage"}, stage_column(s, &PosteriorStage::evaluations));
    g.add_variable("failed_evaluations", {"stage"},
                   stage_column(s, &PosteriorStage::failed_evaluations));
    g.add_variable("log_evidence_increment", {"stage"},
                   stage_values(s, &PosteriorStage::log_evidence_increment));
    g.add_variable("surrogate_evaluations", {"stage"},
                   stage_column(s, &PosteriorStage::surrogate_evaluations));
    g.add_variable("screened", {"stage"}, stage_column(s, &PosteriorStage::screened));
  }
  {
    netcdf::Group g = root.create_group("smc_particles");
    g.add_index_dimension("particle", data.particle_theta.cols());
    g.add_dimension("parameter", parameters);
    g.add_variable("theta", {"particle", "parameter"}, flat(data.particle_theta));
    g.add_variable("log_weight", {"particle"}, flat(data.particle_log_weight));
    g.add_variable("log_likelihood", {"particle"}, flat(data.particle_log_likelihood));
    g.add_variable("log_prior", {"particle"}, flat(data.particle_log_prior));
  }
  {
    netcdf::Group g = root.create_group("observed_data");
    g.add_dimension("observable", observables);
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
  {
    netcdf::Group g = root.create_group("posterior_predictive");
    g.add_index_dimension("chain", 1);
    g.add_index_dimension("draw", n);
    g.add_dimension("observable", observables);
    g.add_variable("y", {"chain", "draw", "observable"}, flat(data.predictive));
    for (std::size_t w = 0; w < data.waveforms.size(); ++w) {
      const PosteriorWaveform& wf = data.waveforms[w];
      const std::string name = "waveform_" + std::to_string(w), time = "time_" + std::to_string(w);
      g.add_dimension(time, std::span<const double>(wf.times));
      // m × n column-major rows [first, first + size): the (draw, time) array, row-major.
      const Eigen::MatrixXd rows = data.predictive.middleRows(wf.first, static_cast<Eigen::Index>(wf.times.size()));
      g.add_variable(name, {"chain", "draw", time}, flat(rows));
      g.set_variable_attribute(name, "variable", wf.variable);
    }
  }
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
  for (const char* fixed : {"config", "kessel_version", "warnings", "seed", "log_evidence"})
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
