#include "io/netcdf_h5.hpp"

#include "io/csv_output.hpp"

#include <fcntl.h>
#include <hdf5.h>
#include <hdf5_hl.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <optional>
#include <type_traits>

#include "io/input_error.hpp"

namespace kessel::io::netcdf {

static_assert(std::is_same_v<hid_t, std::int64_t>, "Group and File keep hid_t as std::int64_t");

namespace {

constexpr unsigned kCreationOrder = H5P_CRT_ORDER_TRACKED | H5P_CRT_ORDER_INDEXED;

// Names readers treat as netCDF/HDF5 bookkeeping; an attribute with one of them would be hidden
// or would corrupt the dimension structure.
constexpr std::array<const char*, 8> kReservedAttributes = {"CLASS",          "NAME",
                                                            "REFERENCE_LIST", "DIMENSION_LIST",
                                                            "_Netcdf4Dimid",  "_Netcdf4Coordinates",
                                                            "_NCProperties",  "_nc3_strict"};

// The most specific message on HDF5's error stack (where the failure was detected, e.g.
// "unable to open file: name = …, errno = 2, …"); clears the stack.
std::string hdf5_reason() {
  std::string reason;
  H5Ewalk2(
      H5E_DEFAULT, H5E_WALK_UPWARD,
      [](unsigned n, const H5E_error2_t* err, void* data) -> herr_t {
        if (n == 0 && err->desc != nullptr) *static_cast<std::string*>(data) = err->desc;
        return 0;
      },
      &reason);
  H5Eclear2(H5E_DEFAULT);
  return reason.empty() ? std::string("no message from HDF5") : reason;
}

[[noreturn]] void fail(const std::string& what) { throw Hdf5Error(what + ": " + hdf5_reason()); }

hid_t check_id(hid_t id, const std::string& what) {
  if (id < 0) fail(what);
  return id;
}

void check(herr_t status, const std::string& what) {
  if (status < 0) fail(what);
}

// Owns one HDF5 identifier and closes it with the function of its kind.
class Handle {
 public:
  explicit Handle(hid_t id) : id_(id) {}
  Handle(Handle&& other) noexcept : id_(std::exchange(other.id_, H5I_INVALID_HID)) {}
  Handle& operator=(Handle&&) = delete;
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  ~Handle() { close(id_); }
  operator hid_t() const { return id_; }  // NOLINT(google-explicit-constructor): reads like hid_t
  hid_t release() { return std::exchange(id_, H5I_INVALID_HID); }

  static void close(hid_t id) noexcept {
    if (id < 0) return;
    switch (H5Iget_type(id)) {
      case H5I_FILE:
        H5Fclose(id);
        break;
      case H5I_GROUP:
        H5Gclose(id);
        break;
      case H5I_DATATYPE:
        H5Tclose(id);
        break;
      case H5I_DATASPACE:
        H5Sclose(id);
        break;
      case H5I_DATASET:
        H5Dclose(id);
        break;
      case H5I_ATTR:
        H5Aclose(id);
        break;
      case H5I_GENPROP_LST:
        H5Pclose(id);
        break;
      default:
        break;
    }
  }

 private:
  hid_t id_;
};

Handle make(hid_t id, const std::string& what) { return Handle(check_id(id, what)); }

Handle utf8_string_type() {
  Handle type = make(H5Tcopy(H5T_C_S1), "copying the string type");
  check(H5Tset_size(type, H5T_VARIABLE), "making the string type variable-length");
  check(H5Tset_cset(type, H5T_CSET_UTF8), "making the string type UTF-8");
  return type;
}

void check_string(const std::string& s, const std::string& where) {
  if (s.find('\0') != std::string::npos)
    throw std::invalid_argument(where + ": string contains a NUL character");
}

// Object creation properties shared by groups, datasets and the root: no timestamps (they would
// make the bytes depend on the clock), attributes listed in creation order.
void set_object_creation(hid_t plist, const std::string& what) {
  check(H5Pset_obj_track_times(plist, 0), what + ": turning object timestamps off");
  check(H5Pset_attr_creation_order(plist, kCreationOrder), what + ": tracking attribute order");
}

// One scalar attribute of a fixed-size type.
void write_scalar_attribute(hid_t object, const std::string& name, hid_t file_type,
                            hid_t memory_type, const void* value, const std::string& what) {
  const Handle space = make(H5Screate(H5S_SCALAR), what);
  const Handle attr =
      make(H5Acreate2(object, name.c_str(), file_type, space, H5P_DEFAULT, H5P_DEFAULT), what);
  check(H5Awrite(attr, memory_type, value), what);
}

void write_attribute(hid_t object, const std::string& object_path, const std::string& name,
                     const Attribute& value) {
  const std::string what = "writing attribute " + name + " of " + object_path;
  if (name.empty() || name.find('\0') != std::string::npos)
    throw std::invalid_argument(what + ": invalid attribute name");
  for (const char* reserved : kReservedAttributes)
    if (name == reserved) throw std::invalid_argument(what + ": the name is reserved by netCDF");
  const htri_t exists = H5Aexists(object, name.c_str());
  check(exists, what);
  if (exists > 0) throw std::invalid_argument(what + ": the attribute already exists");

  if (const auto* s = std::get_if<std::string>(&value)) {
    check_string(*s, what);
    const Handle type = utf8_string_type();
    const char* text = s->c_str();
    write_scalar_attribute(object, name, type, type, &text, what);
  } else if (const auto* d = std::get_if<double>(&value)) {
    write_scalar_attribute(object, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, d, what);
  } else {
    write_scalar_attribute(object, name, H5T_STD_I64LE, H5T_NATIVE_INT64,
                           &std::get<std::int64_t>(value), what);
  }
}

// netCDF-C's provenance attribute on the root group (fixed-length ASCII, as netCDF-C writes it).
void write_nc_properties(hid_t root) {
  unsigned major = 0, minor = 0, release = 0;
  check(H5get_libversion(&major, &minor, &release), "reading the HDF5 version");
  const std::string text = "version=2,kessel=" KESSEL_VERSION ",hdf5=" + std::to_string(major) +
                           "." + std::to_string(minor) + "." + std::to_string(release);
  const std::string what = "writing _NCProperties";
  const Handle type = make(H5Tcopy(H5T_C_S1), what);
  check(H5Tset_size(type, text.size() + 1), what);
  check(H5Tset_strpad(type, H5T_STR_NULLTERM), what);
  check(H5Tset_cset(type, H5T_CSET_ASCII), what);
  write_scalar_attribute(root, "_NCProperties", type, type, text.c_str(), what);
}

std::string join_path(const std::string& parent, const std::string& name) {
  return parent == "/" ? "/" + name : parent + "/" + name;
}

std::mutex& hdf5_mutex() {
  static std::mutex m;
  return m;
}

}  // namespace

// ---- Group ----------------------------------------------------------------------------------

Group::Group(std::int64_t id, std::string path, int* next_dimid)
    : id_(id), path_(std::move(path)), next_dimid_(next_dimid) {}

Group::Group(Group&& other) noexcept
    : id_(std::exchange(other.id_, H5I_INVALID_HID)),
      path_(std::move(other.path_)),
      next_dimid_(other.next_dimid_),
      dims_(std::move(other.dims_)),
      names_(std::move(other.names_)) {}

Group& Group::operator=(Group&& other) noexcept {
  if (this != &other) {
    close();
    id_ = std::exchange(other.id_, H5I_INVALID_HID);
    path_ = std::move(other.path_);
    next_dimid_ = other.next_dimid_;
    dims_ = std::move(other.dims_);
    names_ = std::move(other.names_);
  }
  return *this;
}

Group::~Group() { close(); }

void Group::close() noexcept {
  Handle::close(id_);
  id_ = H5I_INVALID_HID;
}

void Group::check_new_name(const std::string& name) const {
  const std::string where = join_path(path_, name);
  if (name.empty() || name == "." || name.find_first_of(std::string("/\0", 2)) != name.npos)
    throw std::invalid_argument("invalid netCDF name '" + where + "'");
  if (std::find(names_.begin(), names_.end(), name) != names_.end())
    throw std::invalid_argument(where + " is defined twice");
  if (id_ < 0) throw std::invalid_argument(where + ": the group is closed");
}

Group Group::create_group(const std::string& name) {
  check_new_name(name);
  const std::string path = join_path(path_, name);
  const std::string what = "creating group " + path;
  const Handle gcpl = make(H5Pcreate(H5P_GROUP_CREATE), what);
  set_object_creation(gcpl, what);
  check(H5Pset_link_creation_order(gcpl, kCreationOrder), what);
  const hid_t id = check_id(H5Gcreate2(id_, name.c_str(), H5P_DEFAULT, gcpl, H5P_DEFAULT), what);
  names_.push_back(name);
  return Group(id, path, next_dimid_);
}

std::int64_t Group::create_dataset(std::int64_t group, const std::string& name,
                                   const std::vector<std::size_t>& shape, Kind kind,
                                   const void* values, const std::string& what) {
  std::vector<hsize_t> dims(shape.begin(), shape.end());
  std::size_t count = 1;
  for (std::size_t n : shape) count *= n;
  const Handle space =
      make(dims.empty() ? H5Screate(H5S_SCALAR)
                        : H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr),
           what);
  const Handle dcpl = make(H5Pcreate(H5P_DATASET_CREATE), what);
  set_object_creation(dcpl, what);

  std::optional<Handle> string_type;
  hid_t file_type = H5T_IEEE_F64LE, memory_type = H5T_NATIVE_DOUBLE;
  std::vector<const char*> text;  // HDF5 writes variable-length strings from char pointers
  const void* buffer = values;
  if (kind == Kind::kInt64) {
    file_type = H5T_STD_I64LE;
    memory_type = H5T_NATIVE_INT64;
  } else if (kind == Kind::kString) {
    string_type.emplace(utf8_string_type());
    file_type = memory_type = *string_type;
    const auto* strings = static_cast<const std::string*>(values);
    for (std::size_t i = 0; i < count; ++i) {
      check_string(strings[i], what);
      text.push_back(strings[i].c_str());
    }
    buffer = text.data();
  }

  Handle dataset =
      make(H5Dcreate2(group, name.c_str(), file_type, space, H5P_DEFAULT, dcpl, H5P_DEFAULT), what);
  if (count > 0) check(H5Dwrite(dataset, memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, buffer), what);
  return dataset.release();
}

void Group::define_dimension(const std::string& name, std::size_t size, Kind kind,
                             const void* coords) {
  check_new_name(name);
  const std::string what = "writing dimension " + join_path(path_, name);
  const Handle dataset(create_dataset(id_, name, {size}, kind, coords, what));
  check(H5DSset_scale(dataset, name.c_str()), what + ": making it a dimension scale");
  const int dimid = (*next_dimid_)++;
  write_scalar_attribute(dataset, "_Netcdf4Dimid", H5T_STD_I32LE, H5T_NATIVE_INT, &dimid, what);
  names_.push_back(name);
  dims_.emplace_back(name, static_cast<std::int64_t>(size));
}

void Group::define_variable(const std::string& name, const std::vector<std::string>& dims,
                            std::size_t size, Kind kind, const void* values) {
  check_new_name(name);
  const std::string what = "writing variable " + join_path(path_, name);
  std::vector<std::size_t> shape;
  std::size_t expected = 1;
  for (const std::string& d : dims) {
    const std::int64_t n = dimension_size(d);
    shape.push_back(static_cast<std::size_t>(n));
    expected *= static_cast<std::size_t>(n);
  }
  if (size != expected)
    throw std::invalid_argument(what + ": " + std::to_string(size) + " values for a shape with " +
                                std::to_string(expected));
  const Handle dataset(create_dataset(id_, name, shape, kind, values, what));
  for (std::size_t axis = 0; axis < dims.size(); ++axis) {
    const Handle scale = make(H5Dopen2(id_, dims[axis].c_str(), H5P_DEFAULT), what);
    check(H5DSattach_scale(dataset, scale, static_cast<unsigned>(axis)),
          what + ": attaching dimension " + dims[axis]);
  }
  names_.push_back(name);
}

std::int64_t Group::dimension_size(const std::string& name) const {
  const auto it = std::find_if(dims_.begin(), dims_.end(),
                               [&](const auto& entry) { return entry.first == name; });
  if (it == dims_.end())
    throw std::invalid_argument("dimension '" + name + "' is not defined in " + path_);
  return it->second;
}

void Group::add_dimension(const std::string& name, std::span<const double> coords) {
  define_dimension(name, coords.size(), Kind::kDouble, coords.data());
}

void Group::add_dimension(const std::string& name, std::span<const std::int64_t> coords) {
  define_dimension(name, coords.size(), Kind::kInt64, coords.data());
}

void Group::add_dimension(const std::string& name, std::span<const std::string> coords) {
  define_dimension(name, coords.size(), Kind::kString, coords.data());
}

void Group::add_index_dimension(const std::string& name, std::int64_t size) {
  if (size < 0) throw std::invalid_argument("dimension '" + name + "' with negative size");
  std::vector<std::int64_t> index(static_cast<std::size_t>(size));
  for (std::int64_t i = 0; i < size; ++i) index[static_cast<std::size_t>(i)] = i;
  add_dimension(name, std::span<const std::int64_t>(index));
}

void Group::add_variable(const std::string& name, const std::vector<std::string>& dims,
                         std::span<const double> values) {
  define_variable(name, dims, values.size(), Kind::kDouble, values.data());
}

void Group::add_variable(const std::string& name, const std::vector<std::string>& dims,
                         std::span<const std::int64_t> values) {
  define_variable(name, dims, values.size(), Kind::kInt64, values.data());
}

void Group::add_variable(const std::string& name, const std::vector<std::string>& dims,
                         std::span<const std::string> values) {
  define_variable(name, dims, values.size(), Kind::kString, values.data());
}

void Group::set_attribute(const std::string& name, const Attribute& value) {
  if (id_ < 0) throw std::invalid_argument(path_ + ": the group is closed");
  write_attribute(id_, path_, name, value);
}

void Group::set_variable_attribute(const std::string& variable, const std::string& name,
                                   const Attribute& value) {
  const std::string path = join_path(path_, variable);
  if (id_ < 0 || std::find(names_.begin(), names_.end(), variable) == names_.end())
    throw std::invalid_argument("no variable " + path);
  const Handle dataset = make(H5Dopen2(id_, variable.c_str(), H5P_DEFAULT), "opening " + path);
  write_attribute(dataset, path, name, value);
}

// ---- File -----------------------------------------------------------------------------------

File::ErrorSilencer::ErrorSilencer() {
  H5E_auto2_t func = nullptr;
  H5Eget_auto2(H5E_DEFAULT, &func, &saved_data_);
  saved_func_ = reinterpret_cast<void (*)()>(func);
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
}

File::ErrorSilencer::~ErrorSilencer() {
  H5Eset_auto2(H5E_DEFAULT, reinterpret_cast<H5E_auto2_t>(saved_func_), saved_data_);
}

File::File(const std::string& path) : root_(H5I_INVALID_HID, "/", &next_dimid_) {
  const std::string what = "creating " + path;
  {
    const Handle fcpl = make(H5Pcreate(H5P_FILE_CREATE), what);
    set_object_creation(fcpl, what);  // the root group's properties come from here
    check(H5Pset_link_creation_order(fcpl, kCreationOrder), what);
    const Handle fapl = make(H5Pcreate(H5P_FILE_ACCESS), what);
    // Pinned format: "latest" would change the bytes with the library version.
    check(H5Pset_libver_bounds(fapl, H5F_LIBVER_V18, H5F_LIBVER_V18), what);
    // Closing fails while an object is open, so a leaked handle is an error, not a silent leak.
    check(H5Pset_fclose_degree(fapl, H5F_CLOSE_SEMI), what);
#if H5_VERSION_GE(1, 10, 7)
    // No HDF5 file lock: the file is a temporary one, renamed into place when complete
    // (write_netcdf_atomically), so nothing else opens it meanwhile; and where the file system
    // has no flock (NFS without a lock manager) the lock would fail the write.
    check(H5Pset_file_locking(fapl, false, true), what);
#endif
    errno = 0;
    id_ = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, fcpl, fapl);
    if (id_ < 0) {
      const int err = errno;
      const std::string reason = err != 0 ? std::strerror(err) : hdf5_reason();
      H5Eclear2(H5E_DEFAULT);
      throw InputError(path, "", "cannot create the file (" + reason + ")");
    }
  }
  try {
    root_ = Group(check_id(H5Gopen2(id_, "/", H5P_DEFAULT), what), "/", &next_dimid_);
    write_nc_properties(root_.id_);
  } catch (...) {
    root_.close();
    H5Fclose(id_);
    std::error_code ignored;
    std::filesystem::remove(path, ignored);
    throw;
  }
}

File::~File() {
  root_.close();
  if (id_ >= 0) H5Fclose(id_);
}

void File::close() {
  root_.close();
  check(H5Fclose(id_), "closing the HDF5 file");
  id_ = H5I_INVALID_HID;
}

// ---- Atomic write ---------------------------------------------------------------------------

namespace {

void sync_to_disk(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  const bool ok = fd >= 0 && ::fsync(fd) == 0;
  const int err = errno;
  if (fd >= 0) ::close(fd);
  if (!ok)
    throw InputError(path, "", std::string("cannot sync the file (") + std::strerror(err) + ")");
}

}  // namespace

void write_netcdf_atomically(const std::string& given, const std::function<void(Group&)>& fill) {
  const std::string path = output_file(given);
  const std::lock_guard lock(hdf5_mutex());
  const std::string tmp = path + ".tmp";
  std::optional<File> file;
  file.emplace(tmp);  // if this throws, nothing of ours exists at tmp
  try {
    fill(file->root());
    file->close();
    file.reset();
    sync_to_disk(tmp);
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) throw InputError(path, "", "cannot move " + tmp + " into place (" + ec.message() + ")");
  } catch (...) {
    file.reset();
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    throw;
  }
}

}  // namespace kessel::io::netcdf
