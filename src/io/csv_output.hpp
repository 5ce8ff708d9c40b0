#pragma once
// svZeroDSolver-compatible CSV results: vessel-based (name,time,flow_in,flow_out,pressure_in,
// pressure_out[,d_…]) or variable-based (name,time,y[,ydot]), optionally means only; every
// number printed as %.16e. Written to a temporary file and renamed, so a failed run leaves no
// partial output.
#include <string>
#include <vector>

#include "io/svzerod_model.hpp"
#include "lpn/simulation.hpp"

namespace kessel::io {

// Keeps every stored state (what the CSV needs).
class StateRecorder final : public lpn::StateObserver {
 public:
  explicit StateRecorder(int n) : n_(n) {}
  void record(double t, const double* y, const double* ydot) override;
  int size() const { return static_cast<int>(times.size()); }
  const double* y(int k) const { return ys.data() + static_cast<std::size_t>(k) * n_; }
  const double* ydot(int k) const { return ydots.data() + static_cast<std::size_t>(k) * n_; }
  std::vector<double> times, ys, ydots;

 private:
  int n_;
};

// The CSV text for the recorded states.
std::string format_csv(const LoadedModel& model, const StateRecorder& states);
// Writes text atomically (temporary file + rename); throws InputError with the system's error if
// it cannot (the previous file, if any, is then left as it was).
void write_file_atomically(const std::string& path, const std::string& text);
// Refuses (InputError naming path) an existing input that is not a regular file: a folder, a
// device, a FIFO or a socket (reading one could block, or never end). A missing one passes: its
// reader names the error.
void check_input_file(const std::string& path);
// A file a config names at json_path (its resolved path): refused, naming the config and the
// key, if it does not exist or is not a regular file; its own errors then name the file itself.
void check_named_file(const std::string& path, const std::string& config_file, const std::string& json_path);
// The file an output path names, checked: a symlink's target; refused (InputError naming path)
// if it names a folder ("", "dir/", an existing folder) or an existing device, FIFO or socket,
// which the atomic writers would otherwise replace.
std::string output_file(const std::string& path);
// Checks, before a long run, that a file can be created next to path (where the atomic writers
// put their temporary files): creates and removes a probe file; throws InputError naming path
// and the system's error (a missing or read-only folder, a path through a file, ...) if not.
void check_writable(const std::string& path);

}  // namespace kessel::io
