#pragma once
// A small writer of netCDF4-compatible HDF5 files, enough for xarray (engine="h5netcdf" or
// "netcdf4") and ArviZ to open every group directly.
//
// netCDF4 conventions followed:
//   - a group is an HDF5 group; attributes are HDF5 attributes on the group or dataset;
//   - every dimension is an HDF5 dimension scale (H5DSset_scale) that is also its coordinate
//     variable: a 1-D dataset with the dimension's name and the coordinate values, carrying
//     _Netcdf4Dimid (numbered file-wide in creation order, as netCDF-C does);
//   - a variable is a dataset with one dimension scale attached per axis (H5DSattach_scale);
//   - strings (attribute values, string variables and coordinates) are variable-length UTF-8;
//     numbers are little-endian IEEE double or int64; attributes are scalars;
//   - link and attribute creation order are tracked and indexed, so readers list groups,
//     variables and attributes in the order they were written;
//   - the root carries _NCProperties ("version=2,kessel=…,hdf5=…").
// A variable's dimensions must be defined in its own group (ArviZ's layout).
//
// Reproducible bytes: the same sequence of calls with the same content gives a byte-identical
// file with the same HDF5 library. Object timestamps are off on every group and dataset, the
// format is pinned to HDF5 1.8 objects (libver bounds V18..V18, readable by HDF5 ≥ 1.8 and not
// dependent on the linked library's "latest" format), data are stored contiguously without
// filters, and nothing reads a clock.
//
// Array layout: every values span is row-major (C order, last dimension fastest), exactly as
// netCDF and numpy store it; values.size() must equal the product of the dimension lengths.
//
// Errors: a failing HDF5 call throws Hdf5Error naming what was being done and HDF5's innermost
// message (HDF5's automatic error printing is off while a File is open). A misuse (unknown or
// duplicate name, size mismatch, string with an embedded NUL) throws std::invalid_argument.
// write_netcdf_atomically() turns "cannot create / cannot rename" into io::InputError.
//
// Ownership and threads: File owns the HDF5 file; a Group owns its HDF5 group handle and must be
// destroyed before its File is closed (File::close() fails otherwise). Debian's HDF5 is built
// without thread safety, so no two threads may use HDF5 at the same time;
// write_netcdf_atomically() serializes its callers with a process-wide mutex.
#include <cstdint>
#include <functional>
#include <span>
#include <stdexcept>
#include <string>
#include <utility>
#include <variant>
#include <vector>

namespace kessel::io::netcdf {

class Hdf5Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// An attribute value: a string (written as variable-length UTF-8), a double or an int64.
using Attribute = std::variant<std::string, double, std::int64_t>;

class File;

class Group {
 public:
  Group(Group&& other) noexcept;
  Group& operator=(Group&& other) noexcept;
  Group(const Group&) = delete;
  Group& operator=(const Group&) = delete;
  ~Group();

  Group create_group(const std::string& name);

  // Defines dimension `name` of length coords.size() and its coordinate variable `name`.
  void add_dimension(const std::string& name, std::span<const double> coords);
  void add_dimension(const std::string& name, std::span<const std::int64_t> coords);
  void add_dimension(const std::string& name, std::span<const std::string> coords);
  // A dimension whose coordinate is 0, 1, …, size − 1 (int64; ArviZ's chain, draw).
  void add_index_dimension(const std::string& name, std::int64_t size);

  // A variable over dims (outermost first, each defined in this group; none = scalar).
  void add_variable(const std::string& name, const std::vector<std::string>& dims,
                    std::span<const double> values);
  void add_variable(const std::string& name, const std::vector<std::string>& dims,
                    std::span<const std::int64_t> values);
  void add_variable(const std::string& name, const std::vector<std::string>& dims,
                    std::span<const std::string> values);

  void set_attribute(const std::string& name, const Attribute& value);
  // On a variable (or coordinate variable) of this group.
  void set_variable_attribute(const std::string& variable, const std::string& name,
                              const Attribute& value);

  std::int64_t dimension_size(const std::string& name) const;  // throws if undefined

 private:
  friend class File;
  enum class Kind { kDouble, kInt64, kString };
  Group(std::int64_t id, std::string path, int* next_dimid);
  void define_dimension(const std::string& name, std::size_t size, Kind kind, const void* coords);
  void define_variable(const std::string& name, const std::vector<std::string>& dims,
                       std::size_t size, Kind kind, const void* values);
  // Creates and fills a contiguous dataset (shape empty = scalar); returns its open hid_t.
  static std::int64_t create_dataset(std::int64_t group, const std::string& name,
                                     const std::vector<std::size_t>& shape, Kind kind,
                                     const void* values, const std::string& what);
  void check_new_name(const std::string& name) const;
  void close() noexcept;

  std::int64_t id_ = -1;                                    // hid_t of the HDF5 group
  std::string path_;                                        // "/", "/posterior", … (for messages)
  int* next_dimid_ = nullptr;                               // the File's _Netcdf4Dimid counter
  std::vector<std::pair<std::string, std::int64_t>> dims_;  // defined here, in order
  std::vector<std::string> names_;                          // every dataset and child group
};

class File {
 public:
  // Creates (or truncates) path; throws io::InputError naming path and the operating system's
  // reason if it cannot.
  explicit File(const std::string& path);
  File(const File&) = delete;
  File& operator=(const File&) = delete;
  ~File();  // closes without checking if close() was not called (an error path)

  Group& root() { return root_; }
  // Flushes and closes the file; throws Hdf5Error on failure (e.g. a Group still open).
  void close();

 private:
  class ErrorSilencer {
   public:
    ErrorSilencer();
    ~ErrorSilencer();
    ErrorSilencer(const ErrorSilencer&) = delete;
    ErrorSilencer& operator=(const ErrorSilencer&) = delete;

   private:
    void (*saved_func_)() = nullptr;  // HDF5's H5E_auto2_t, restored on destruction
    void* saved_data_ = nullptr;
  };
  ErrorSilencer silencer_;  // first member: silent from before open until after close
  int next_dimid_ = 0;
  std::int64_t id_ = -1;
  Group root_;
};

// Writes a file through fill(root) to path + ".tmp", closes and fsyncs it, then renames it to
// path. On any exception nothing is left at path.tmp, path is untouched, and the exception
// propagates; "cannot create path.tmp" and "cannot rename it to path" are io::InputError naming
// the file and the operating system's reason. Groups made inside fill must not escape it.
void write_netcdf_atomically(const std::string& path, const std::function<void(Group&)>& fill);

}  // namespace kessel::io::netcdf
