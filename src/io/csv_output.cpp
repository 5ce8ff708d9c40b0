#include "io/csv_output.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "io/input_error.hpp"

namespace kessel::io {

void StateRecorder::record(double t, const double* y, const double* ydot) {
  times.push_back(t);
  ys.insert(ys.end(), y, y + n_);
  ydots.insert(ydots.end(), ydot, ydot + n_);
}

namespace {

void append_number(std::string& out, double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, ",%.16e", v);
  out += buf;
}

// One row: name, time (empty for means), then values.
void append_row(std::string& out, const std::string& name, const double* time,
                const std::vector<double>& values) {
  out += name;
  if (time != nullptr) {
    append_number(out, *time);
  } else {
    out += ',';
  }
  for (double v : values) append_number(out, v);
  out += '\n';
}

// Rows for one entity whose values at state k are given by fill(k, values).
template <class Fill>
void append_series(std::string& out, const std::string& name, const StateRecorder& st,
                   bool mean_only, std::size_t width, Fill fill) {
  std::vector<double> values(width), sum(width, 0.0);
  for (int k = 0; k < st.size(); ++k) {
    fill(k, values);
    if (mean_only) {
      for (std::size_t j = 0; j < width; ++j) sum[j] += values[j];
    } else {
      append_row(out, name, &st.times[k], values);
    }
  }
  if (!mean_only) return;
  for (double& v : sum) v /= st.size();
  append_row(out, name, nullptr, sum);
}

}  // namespace

std::string format_csv(const LoadedModel& m, const StateRecorder& st) {
  const lpn::Model& model = *m.model;
  const bool d = m.output.derivative;
  std::string out;
  if (m.output.variable_based) {
    out += d ? "name,time,y,ydot\n" : "name,time,y\n";
    for (const auto& [name, v] : model.named_variables())
      append_series(out, name, st, m.output.mean_only, d ? 2 : 1,
                    [&, v = v](int k, std::vector<double>& x) {
                      x[0] = st.y(k)[v];
                      if (d) x[1] = st.ydot(k)[v];
                    });
    return out;
  }
  out += "name,time,flow_in,flow_out,pressure_in,pressure_out";
  out += d ? ",d_flow_in,d_flow_out,d_pressure_in,d_pressure_out\n" : "\n";
  for (int e : m.vessel_blocks) {
    const lpn::Element& el = model.element(e);
    const int in = el.inlet_nodes()[0], outn = el.outlet_nodes()[0];
    const int vars[4] = {model.node_flow(in), model.node_flow(outn), model.node_pressure(in),
                         model.node_pressure(outn)};
    append_series(out, el.name(), st, m.output.mean_only, d ? 8 : 4,
                  [&](int k, std::vector<double>& x) {
                    for (int j = 0; j < 4; ++j) {
                      x[j] = st.y(k)[vars[j]];
                      if (d) x[4 + j] = st.ydot(k)[vars[j]];
                    }
                  });
  }
  return out;
}

namespace {

[[noreturn]] void cannot_write(const std::string& path, int error) {
  throw InputError(path, "", std::string("cannot write output file: ") + std::strerror(error));
}

// Writes all of text to fd and syncs it; 0 or the errno of the first failure.
int write_all(int fd, const std::string& text) {
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = write(fd, text.data() + done, text.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return n < 0 ? errno : ENOSPC;
    done += static_cast<std::size_t>(n);
  }
  return fsync(fd) != 0 ? errno : 0;
}

// The temporary name next to path (one per output, so that a killed run's is reused).
std::string temporary_name(const std::string& path) { return path + ".tmp"; }

// The text written to an unnamed file in path's folder (O_TMPFILE) and then given its name: a
// process killed while writing leaves nothing behind. false (nothing visible done) where the
// file system or kernel cannot make or link such a file (no O_TMPFILE, no /proc, a FUSE file
// system without links); throws on a write error.
bool write_unnamed(const std::string& path, const std::string& text) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  const int fd = open(parent.empty() ? "." : parent.c_str(), O_TMPFILE | O_WRONLY | O_CLOEXEC, 0644);
  if (fd < 0) return false;
  if (const int error = write_all(fd, text); error != 0) {
    close(fd);
    cannot_write(path, error);
  }
  const std::string self = "/proc/self/fd/" + std::to_string(fd);
  // A new file takes its name at once; an existing one is replaced by rename(2).
  int error = 0;
  if (linkat(AT_FDCWD, self.c_str(), AT_FDCWD, path.c_str(), AT_SYMLINK_FOLLOW) != 0) {
    error = errno;
    if (error != EEXIST && error != ENOSPC && error != EDQUOT && error != EACCES && error != EROFS) {
      close(fd);
      return false;  // links unsupported here: the named way
    }
    if (error == EEXIST) {
      const std::string tmp = temporary_name(path);
      ::unlink(tmp.c_str());
      error = linkat(AT_FDCWD, self.c_str(), AT_FDCWD, tmp.c_str(), AT_SYMLINK_FOLLOW) != 0 ? errno : 0;
      if (error == 0 && std::rename(tmp.c_str(), path.c_str()) != 0) {
        error = errno;
        ::unlink(tmp.c_str());
      }
    }
  }
  if (close(fd) != 0 && error == 0) error = errno;
  if (error != 0) cannot_write(path, error);
  return true;
}

}  // namespace

void write_file_atomically(const std::string& given, const std::string& text) {
  const std::string path = output_file(given);
  if (write_unnamed(path, text)) return;
  // Written and fsync'ed before the rename, so that after a crash the file is the old or the new
  // version, never a truncated one.
  const std::string tmp = temporary_name(path);
  const int fd = open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) cannot_write(path, errno);
  int error = write_all(fd, text);
  if (close(fd) != 0 && error == 0) error = errno;
  if (error == 0 && std::rename(tmp.c_str(), path.c_str()) != 0) error = errno;
  if (error != 0) {
    ::unlink(tmp.c_str());
    cannot_write(path, error);
  }
}

namespace {

// What is wrong with path as a file to read (message "" if nothing): missing, a folder, not a
// regular file, or the system's error reaching it (a folder without permission, a symlink loop).
struct FileProblem {
  bool missing = false;
  std::string message;
};
FileProblem input_file_problem(const std::string& path) {
  std::error_code ec;
  const std::filesystem::file_status st = std::filesystem::status(path, ec);
  if (ec && ec != std::errc::no_such_file_or_directory && ec != std::errc::not_a_directory) return {false, ec.message()};
  if (!std::filesystem::exists(st)) return {true, "does not exist"};
  if (std::filesystem::is_directory(st)) return {false, "is a folder, not a file"};
  if (!std::filesystem::is_regular_file(st)) return {false, "is not a regular file (a device, FIFO or socket)"};
  return {};
}

}  // namespace

void check_input_file(const std::string& path) {
  const FileProblem problem = input_file_problem(path);
  if (!problem.message.empty() && !problem.missing) throw InputError(path, "", problem.message);  // the reader says it
}

void check_named_file(const std::string& path, const std::string& config_file, const std::string& json_path) {
  const FileProblem problem = input_file_problem(path);
  if (!problem.message.empty()) throw InputError(config_file, json_path, "'" + path + "' " + problem.message);
}

std::string output_file(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (path.empty() || path.back() == '/' || fs::is_directory(path, ec))
    throw InputError(path, "", "names a folder, not a file");
  const std::string target = fs::is_symlink(path, ec) ? fs::weakly_canonical(path, ec).string() : path;
  const fs::file_status st = fs::status(target, ec);
  if (fs::exists(st) && !fs::is_regular_file(st))
    throw InputError(path, "", "exists and is not a regular file (a device, FIFO or socket): kessel writes its "
                               "outputs as files, replacing the previous one");
  return target;
}

void check_writable(const std::string& given) {
  const std::string path = output_file(given);
  const std::string probe = path + ".probe-" + std::to_string(::getpid());
  const int fd = open(probe.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) throw InputError(path, "", std::string("cannot create files here: ") + std::strerror(errno));
  close(fd);
  ::unlink(probe.c_str());
}

}  // namespace kessel::io
