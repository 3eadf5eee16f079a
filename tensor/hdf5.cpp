// pm::h5 on top of the HDF5 C API (1.10). Every call that can fail goes through fail()/ok(), which
// build the pm::Error; identifiers are owned by Handle so an exception never leaks one.
#include "tensor/hdf5.h"

#include <hdf5.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <limits>
#include <type_traits>

#include "tensor/check.h"

namespace pm::h5 {

// Handle stores hid_t / herr_t through plain integer types so that tensor/hdf5.h does not pull
// <hdf5.h> into every file that includes it.
static_assert(std::is_same_v<hid_t, int64_t>, "pm::h5::Handle assumes 64-bit hid_t (HDF5 >= 1.10)");
static_assert(std::is_same_v<herr_t, int>, "pm::h5::Handle assumes herr_t is int");

namespace {


constexpr size_t kMaxListed = 20;  // names shown in "found: ..." hints before "and N more"

// HDF5 prints its whole error stack to stderr by default; we turn each failure into a pm::Error
// instead. The default stack is per thread in thread-safe builds, hence once per thread.
void silence_hdf5() {
  thread_local bool done = false;
  if (!done) {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    done = true;
  }
}

// The innermost message of HDF5's error stack (the most specific one, e.g. "truncated file: eof =
// ..."), then clears the stack so the next failure starts clean.
std::string hdf5_reason() {
  std::string reason;
  auto walk = [](unsigned, const H5E_error2_t* e, void* data) -> herr_t {
    if (e->desc != nullptr && e->desc[0] != '\0') *static_cast<std::string*>(data) = e->desc;
    return 0;
  };
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_DOWNWARD, walk, &reason);
  H5Eclear2(H5E_DEFAULT);
  return reason.empty() ? std::string() : " [HDF5: " + reason + "]";
}

template <class... Parts>
[[noreturn]] void fail(const Parts&... parts) {
  throw Error(detail::concat(parts...) + hdf5_reason());
}

// Checks an HDF5 return value (negative means failure) and passes it through.
template <class R, class... Parts>
R ok(R r, const Parts&... parts) {
  if (r < 0) fail(parts...);
  return r;
}

std::string abs_path(const std::string& p) {
  std::string s = p.empty() || p[0] != '/' ? "/" + p : p;
  while (s.size() > 1 && s.back() == '/') s.pop_back();
  return s;
}

std::string parent_of(const std::string& p) {
  const size_t slash = p.find_last_of('/');
  return slash == 0 || slash == std::string::npos ? "/" : p.substr(0, slash);
}

std::string join(const std::string& group, const std::string& name) {
  return group == "/" ? "/" + name : group + "/" + name;
}

// "a, b, c and 3 more"
std::string listing(const std::vector<std::string>& names) {
  std::string s;
  for (size_t i = 0; i < names.size() && i < kMaxListed; ++i) s += (i ? ", " : "") + names[i];
  if (names.size() > kMaxListed) s += " and " + std::to_string(names.size() - kMaxListed) + " more";
  return s;
}

std::string type_name(hid_t type) {
  const H5T_class_t cls = H5Tget_class(type);
  const size_t bits = H5Tget_size(type) * 8;
  switch (cls) {
    case H5T_FLOAT: return "float" + std::to_string(bits);
    case H5T_INTEGER:
      return (H5Tget_sign(type) == H5T_SGN_NONE ? "uint" : "int") + std::to_string(bits);
    case H5T_STRING: return "string";
    // h5py stores numpy bool as a 1-byte enum {FALSE, TRUE}.
    case H5T_ENUM: return bits == 8 && H5Tget_nmembers(type) == 2 ? "bool" : "enum" + std::to_string(bits);
    case H5T_COMPOUND: return "compound";
    case H5T_ARRAY: return "array";
    case H5T_VLEN: return "vlen";
    case H5T_OPAQUE: return "opaque";
    case H5T_BITFIELD: return "bitfield";
    case H5T_REFERENCE: return "reference";
    default: return "unknown";
  }
}

Handle make_string_type(H5T_cset_t cset = H5T_CSET_UTF8) {
  Handle t(ok(H5Tcopy(H5T_C_S1), "h5: H5Tcopy failed"), H5Tclose);
  ok(H5Tset_size(t.get(), H5T_VARIABLE), "h5: H5Tset_size failed");
  ok(H5Tset_cset(t.get(), cset), "h5: H5Tset_cset failed");
  return t;
}

Handle make_space(const Shape& shape) {
  if (shape.ndim() == 0) return Handle(ok(H5Screate(H5S_SCALAR), "h5: H5Screate failed"), H5Sclose);
  std::vector<hsize_t> dims(shape.begin(), shape.end());
  return Handle(ok(H5Screate_simple(shape.ndim(), dims.data(), nullptr), "h5: H5Screate_simple failed"),
                H5Sclose);
}

}  // namespace

Handle& Handle::operator=(Handle&& o) noexcept {
  if (this != &o) {
    reset();
    id_ = o.id_;
    close_ = o.close_;
    o.id_ = -1;
  }
  return *this;
}

bool Handle::reset() {
  bool good = true;
  if (id_ >= 0 && close_ != nullptr) good = close_(id_) >= 0;
  id_ = -1;
  return good;
}

// ---------------------------------------------------------------------------------------------
// Opening and closing

namespace {
// Explains why `path` cannot be opened before HDF5 is asked, so the message is about the file
// system rather than an HDF5 stack.
void check_openable(const std::string& path) {
  std::error_code ec;
  const auto st = std::filesystem::status(path, ec);
  PM_CHECK(std::filesystem::exists(st), path, ": no such file");
  PM_CHECK(!std::filesystem::is_directory(st), path, " is a directory, expected an HDF5 file");
  PM_CHECK(std::filesystem::is_regular_file(st), path, " is not a regular file, expected an HDF5 file");
}

Handle make_fapl(bool for_writing) {
  Handle fapl(ok(H5Pcreate(H5P_FILE_ACCESS), "h5: H5Pcreate failed"), H5Pclose);
#if H5_VERSION_GE(1, 10, 7)
  // Keep HDF5's lock, but do not fail on file systems without lock support (some CI mounts).
  ok(H5Pset_file_locking(fapl.get(), true, true), "h5: H5Pset_file_locking failed");
#endif
  // The 1.8 object-header format stores attributes over 64 KiB densely instead of failing; every
  // h5py and HDF5 release of the last decade reads it.
  if (for_writing)
    ok(H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_V18, H5F_LIBVER_LATEST), "h5: H5Pset_libver_bounds failed");
  return fapl;
}
}  // namespace

bool File::is_hdf5(const std::string& path) {
  silence_hdf5();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return false;
  const htri_t r = H5Fis_hdf5(path.c_str());
  H5Eclear2(H5E_DEFAULT);
  return r > 0;
}

File File::open(const std::string& path) {
  silence_hdf5();
  check_openable(path);
  PM_CHECK(is_hdf5(path), path, " is not an HDF5 file (or is truncated)");
  Handle fapl = make_fapl(false);
  const hid_t id = H5Fopen(path.c_str(), H5F_ACC_RDONLY, fapl.get());
  if (id < 0) fail(path, " is not an HDF5 file (or is truncated): cannot open it");
  return File(path, Handle(id, H5Fclose), false);
}

File File::create(const std::string& path) {
  silence_hdf5();
  std::error_code ec;
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  PM_CHECK(dir.empty() || std::filesystem::is_directory(dir, ec), path, ": cannot create: directory ",
           dir.string(), " does not exist");
  PM_CHECK(!std::filesystem::is_directory(path, ec), path, ": cannot create: it is a directory");
  Handle fapl = make_fapl(true);
  const hid_t id = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl.get());
  if (id < 0) fail(path, ": cannot create HDF5 file");
  return File(path, Handle(id, H5Fclose), true);
}

int64_t File::id() const {
  PM_CHECK(id_.valid(), path_, ": file is closed");
  return id_.get();
}

void File::flush() { ok(H5Fflush(id(), H5F_SCOPE_GLOBAL), path_, ": flush failed"); }

void File::close() {
  if (!id_.valid()) return;
  if (!id_.reset()) fail(path_, ": close failed");
}

void File::require_writable(const char* what, const std::string& path) const {
  PM_CHECK(writable_, path_, ": cannot ", what, " ", path, ": file is open read-only");
}

// ---------------------------------------------------------------------------------------------
// Groups and lookup

bool File::exists(const std::string& path_in) const {
  const std::string path = abs_path(path_in);
  if (path == "/") return true;
  // H5Lexists needs every parent to exist, so walk down one component at a time.
  size_t pos = 0;
  while (pos != std::string::npos) {
    pos = path.find('/', pos + 1);
    const std::string prefix = path.substr(0, pos);
    if (H5Lexists(id(), prefix.c_str(), H5P_DEFAULT) <= 0) {
      H5Eclear2(H5E_DEFAULT);  // a dataset in the middle of the path is "not found", not an error
      return false;
    }
  }
  return true;
}

namespace {
H5I_type_t object_type(hid_t file, const std::string& path) {
  const hid_t obj = H5Oopen(file, path.c_str(), H5P_DEFAULT);
  if (obj < 0) {
    H5Eclear2(H5E_DEFAULT);
    return H5I_BADID;
  }
  const H5I_type_t t = H5Iget_type(obj);
  H5Oclose(obj);
  return t;
}
}  // namespace

bool File::is_group(const std::string& path) const {
  return exists(path) && object_type(id(), abs_path(path)) == H5I_GROUP;
}

bool File::is_dataset(const std::string& path) const {
  return exists(path) && object_type(id(), abs_path(path)) == H5I_DATASET;
}

void File::create_group(const std::string& path_in) {
  const std::string path = abs_path(path_in);
  require_writable("create group", path);
  if (path == "/") return;
  size_t pos = 0;
  while (pos != std::string::npos) {
    pos = path.find('/', pos + 1);
    const std::string prefix = path.substr(0, pos);
    if (exists(prefix)) {
      PM_CHECK(is_group(prefix), path_, ": cannot create group ", path, ": ", prefix,
               " exists and is a dataset, expected a group");
      continue;
    }
    Handle g(ok(H5Gcreate2(id(), prefix.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), path_,
                ": cannot create group ", prefix),
             H5Gclose);
  }
}

Handle File::open_group(const std::string& path_in) const {
  const std::string path = abs_path(path_in);
  if (!exists(path)) throw Error(path_ + ": no group " + path + describe_missing(path));
  PM_CHECK(is_group(path), path_, ": ", path, " is a dataset, expected a group");
  return Handle(ok(H5Gopen2(id(), path.c_str(), H5P_DEFAULT), path_, ": cannot open group ", path), H5Gclose);
}

Handle File::open_dataset(const std::string& path_in) const {
  const std::string path = abs_path(path_in);
  if (!exists(path)) throw Error(path_ + ": no dataset " + path + describe_missing(path));
  PM_CHECK(is_dataset(path), path_, ": ", path, " is a group, expected a dataset");
  return Handle(ok(H5Dopen2(id(), path.c_str(), H5P_DEFAULT), path_, ": cannot open dataset ", path),
                H5Dclose);
}

std::vector<std::string> File::list_of(const std::string& group_in, bool want_groups) const {
  const std::string group = abs_path(group_in);
  Handle g = open_group(group);
  H5G_info_t info;
  ok(H5Gget_info(g.get(), &info), path_, ": cannot read group ", group);
  std::vector<std::string> names;
  for (hsize_t i = 0; i < info.nlinks; ++i) {
    // First call sizes the name, second fills it.
    const ssize_t len = ok(H5Lget_name_by_idx(g.get(), ".", H5_INDEX_NAME, H5_ITER_INC, i, nullptr, 0,
                                              H5P_DEFAULT),
                           path_, ": cannot read link names in ", group);
    std::string name(static_cast<size_t>(len), '\0');
    ok(H5Lget_name_by_idx(g.get(), ".", H5_INDEX_NAME, H5_ITER_INC, i, name.data(), name.size() + 1,
                          H5P_DEFAULT),
       path_, ": cannot read link names in ", group);
    const H5I_type_t t = object_type(g.get(), name);
    if (t == (want_groups ? H5I_GROUP : H5I_DATASET)) names.push_back(std::move(name));
  }
  std::sort(names.begin(), names.end());
  return names;
}

std::vector<std::string> File::list(const std::string& group) const { return list_of(group, false); }

std::vector<std::string> File::list_groups(const std::string& group) const { return list_of(group, true); }

// " (found: /a, /b/)" for a missing object whose group exists, otherwise names the missing group and
// what its nearest existing ancestor holds. Groups end in '/'.
std::string File::describe_missing(const std::string& path) const {
  const std::string parent = parent_of(path);
  std::string ancestor = parent;
  while (!is_group(ancestor)) ancestor = parent_of(ancestor);
  std::vector<std::string> found;
  for (const auto& n : list(ancestor)) found.push_back(join(ancestor, n));
  for (const auto& n : list_groups(ancestor)) found.push_back(join(ancestor, n) + "/");
  std::sort(found.begin(), found.end());
  const std::string held = found.empty() ? "nothing" : listing(found);
  if (ancestor == parent) return " (found: " + held + ")";
  return " (no group " + parent + "; " + ancestor + " holds: " + held + ")";
}

// ---------------------------------------------------------------------------------------------
// Datasets

namespace {
struct DatasetInfo {
  Handle type;
  Shape shape;
};

DatasetInfo inspect(const std::string& file, const std::string& path, hid_t ds) {
  DatasetInfo info{Handle(ok(H5Dget_type(ds), file, ": cannot read the type of ", path), H5Tclose), Shape()};
  Handle space(ok(H5Dget_space(ds), file, ": cannot read the shape of ", path), H5Sclose);
  const H5S_class_t cls = H5Sget_simple_extent_type(space.get());
  PM_CHECK(cls == H5S_SCALAR || cls == H5S_SIMPLE, file, ": dataset ", path,
           " has an empty (null) dataspace, expected an array");
  const int ndim = ok(H5Sget_simple_extent_ndims(space.get()), file, ": cannot read the rank of ", path);
  PM_CHECK(ndim <= Shape::kMaxDims, file, ": dataset ", path, " has rank ", ndim, ", expected at most ",
           Shape::kMaxDims);
  hsize_t dims[H5S_MAX_RANK] = {};
  ok(H5Sget_simple_extent_dims(space.get(), dims, nullptr), file, ": cannot read the shape of ", path);
  // A corrupt header can claim any size; refuse before the product overflows or the allocation
  // takes the machine down.
  const int64_t limit = std::numeric_limits<int64_t>::max() / 16;
  int64_t numel = 1;
  for (int i = 0; i < ndim; ++i) {
    PM_CHECK(dims[i] <= static_cast<hsize_t>(limit) &&
                 (dims[i] == 0 || numel <= limit / static_cast<int64_t>(dims[i])),
             file, ": dataset ", path, " claims an implausible size (dim ", i, " = ", dims[i], ")");
    numel *= static_cast<int64_t>(dims[i]);
    info.shape.push_back(static_cast<int64_t>(dims[i]));
  }
  return info;
}
}  // namespace

Shape File::shape(const std::string& path) const {
  Handle ds = open_dataset(path);
  return inspect(path_, abs_path(path), ds.get()).shape;
}

std::string File::dtype(const std::string& path) const {
  Handle ds = open_dataset(path);
  return type_name(inspect(path_, abs_path(path), ds.get()).type.get());
}

void File::set_deflate(int level) {
  PM_CHECK(level >= 0 && level <= 9, path_, ": deflate level must be 0..9, got ", level);
  PM_CHECK(!level || H5Zfilter_avail(H5Z_FILTER_DEFLATE) > 0, path_, ": this HDF5 library has no deflate filter");
  deflate_ = level;
}

Handle File::create_dataset(const std::string& path_in, int64_t file_type, const Shape& shape, bool compress) {
  const std::string path = abs_path(path_in);
  require_writable("write dataset", path);
  PM_CHECK(path != "/", path_, ": cannot write a dataset at the root path /");
  PM_CHECK(!exists(path), path_, ": cannot write dataset ", path, ": it already exists");
  create_group(parent_of(path));
  Handle space = make_space(shape);
  Handle dcpl(ok(H5Pcreate(H5P_DATASET_CREATE), path_, ": H5Pcreate failed"), H5Pclose);
  if (compress && deflate_ > 0 && shape.ndim() > 0 && shape.numel() >= 1024) {
    std::vector<hsize_t> chunk(static_cast<size_t>(shape.ndim()));
    for (int i = 0; i < shape.ndim(); ++i) chunk[static_cast<size_t>(i)] = static_cast<hsize_t>(shape[i]);
    ok(H5Pset_chunk(dcpl.get(), shape.ndim(), chunk.data()), path_, ": cannot chunk dataset ", path);
    ok(H5Pset_shuffle(dcpl.get()), path_, ": cannot set the shuffle filter on ", path);
    ok(H5Pset_deflate(dcpl.get(), static_cast<unsigned>(deflate_)), path_, ": cannot set deflate on ", path);
  }
  return Handle(ok(H5Dcreate2(id(), path.c_str(), file_type, space.get(), H5P_DEFAULT, dcpl.get(), H5P_DEFAULT),
                   path_, ": cannot create dataset ", path, " of shape ", shape),
                H5Dclose);
}

void File::write(const std::string& path, const Tensor& t) {
  PM_CHECK(t.defined(), path_, ": cannot write dataset ", abs_path(path), ": the tensor is undefined");
  Handle ds = create_dataset(path, H5T_IEEE_F32LE, t.shape(), /*compress=*/true);
  if (t.numel() > 0)
    ok(H5Dwrite(ds.get(), H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, t.data()), path_,
       ": cannot write dataset ", abs_path(path));
}

void File::write(const std::string& path, const IndexTensor& t) { write_int64(path, t.values, t.shape); }

void File::write_int64(const std::string& path, const std::vector<int64_t>& values, const Shape& shape) {
  PM_CHECK(static_cast<int64_t>(values.size()) == shape.numel(), path_, ": cannot write dataset ",
           abs_path(path), ": shape ", shape, " needs ", shape.numel(), " values, got ", values.size());
  Handle ds = create_dataset(path, H5T_STD_I64LE, shape);
  if (!values.empty())
    ok(H5Dwrite(ds.get(), H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()), path_,
       ": cannot write dataset ", abs_path(path));
}

void File::write_uint8(const std::string& path, const std::vector<uint8_t>& values, const Shape& shape) {
  PM_CHECK(static_cast<int64_t>(values.size()) == shape.numel(), path_, ": cannot write dataset ",
           abs_path(path), ": shape ", shape, " needs ", shape.numel(), " values, got ", values.size());
  Handle ds = create_dataset(path, H5T_STD_U8LE, shape);
  if (!values.empty())
    ok(H5Dwrite(ds.get(), H5T_NATIVE_UINT8, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()), path_,
       ": cannot write dataset ", abs_path(path));
}

// IEEE binary16 -> binary32, exactly (subnormals, infinities and NaNs included).
float half_to_float(uint16_t h) {
  const uint32_t sign = static_cast<uint32_t>(h & 0x8000u) << 16, exp = (h >> 10) & 0x1fu, man = h & 0x3ffu;
  uint32_t bits;
  if (exp == 0x1f) {
    bits = sign | 0x7f800000u | (man << 13);
  } else if (exp != 0) {
    bits = sign | ((exp + 112) << 23) | (man << 13);
  } else if (man == 0) {
    bits = sign;
  } else {  // subnormal: normalise
    int e = -1;
    uint32_t m = man;
    do {
      ++e;
      m <<= 1;
    } while ((m & 0x400u) == 0);
    bits = sign | (static_cast<uint32_t>(112 - e) << 23) | ((m & 0x3ffu) << 13);
  }
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
}

namespace {
// IEEE binary16, little-endian (what numpy's float16 writes; HDF5 1.10 predefines no such type).
bool is_ieee_half(hid_t t) {
  size_t spos, epos, esize, mpos, msize;
  return H5Tget_class(t) == H5T_FLOAT && H5Tget_size(t) == 2 && H5Tget_order(t) == H5T_ORDER_LE &&
         H5Tget_fields(t, &spos, &epos, &esize, &mpos, &msize) >= 0 && spos == 15 && epos == 10 && esize == 5 &&
         mpos == 0 && msize == 10 && H5Tget_ebias(t) == 15;
}
}  // namespace

Tensor File::read_tensor(const std::string& path_in) const {
  const std::string path = abs_path(path_in);
  Handle ds = open_dataset(path);
  DatasetInfo info = inspect(path_, path, ds.get());
  PM_CHECK(H5Tget_class(info.type.get()) == H5T_FLOAT, path_, ": dataset ", path, " has type ",
           type_name(info.type.get()), ", expected float32");
  Tensor t = Tensor::empty(info.shape);
  if (t.numel() == 0) return t;
  if (is_ieee_half(info.type.get())) {
    // fp16 (CLIP's weights): read the raw halves and widen them here; HDF5's own float-to-float
    // conversion walks bits one at a time and takes seconds for CLIP's 63M weights. Exact either way.
    std::vector<uint16_t> h(static_cast<size_t>(t.numel()));
    ok(H5Dread(ds.get(), info.type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, h.data()), path_, ": cannot read dataset ", path,
       " (file damaged or truncated?)");
    for (size_t i = 0; i < h.size(); ++i) t.data()[i] = half_to_float(h[i]);
    return t;
  }
  ok(H5Dread(ds.get(), H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, t.data()), path_, ": cannot read dataset ", path,
     " (file damaged or truncated?)");
  return t;
}

IndexTensor File::read_int64(const std::string& path_in) const {
  const std::string path = abs_path(path_in);
  Handle ds = open_dataset(path);
  DatasetInfo info = inspect(path_, path, ds.get());
  const hid_t type = info.type.get();
  // uint64 is the one integer type whose values int64 cannot hold.
  const bool fits =
      H5Tget_class(type) == H5T_INTEGER && (H5Tget_sign(type) != H5T_SGN_NONE || H5Tget_size(type) < 8);
  PM_CHECK(fits, path_, ": dataset ", path, " has type ", type_name(type), ", expected int64");
  std::vector<int64_t> values(static_cast<size_t>(info.shape.numel()));
  if (!values.empty())
    ok(H5Dread(ds.get(), H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()), path_,
       ": cannot read dataset ", path, " (file damaged or truncated?)");
  return IndexTensor(info.shape, std::move(values));
}

ByteArray File::read_uint8(const std::string& path_in) const {
  const std::string path = abs_path(path_in);
  Handle ds = open_dataset(path);
  DatasetInfo info = inspect(path_, path, ds.get());
  const hid_t type = info.type.get();
  const H5T_class_t cls = H5Tget_class(type);
  const bool byte_int = cls == H5T_INTEGER && H5Tget_size(type) == 1 && H5Tget_sign(type) == H5T_SGN_NONE;
  const bool byte_enum = cls == H5T_ENUM && H5Tget_size(type) == 1;  // h5py's numpy bool
  PM_CHECK(byte_int || byte_enum, path_, ": dataset ", path, " has type ", type_name(type), ", expected uint8");
  ByteArray out{info.shape, std::vector<uint8_t>(static_cast<size_t>(info.shape.numel()))};
  if (!out.values.empty()) {
    // HDF5 converts no enum to an integer, so an enum is read as itself: its bytes are its values.
    Handle mem(ok(byte_enum ? H5Tget_native_type(type, H5T_DIR_ASCEND) : H5Tcopy(H5T_NATIVE_UINT8), path_,
                  ": cannot read dataset ", path),
               H5Tclose);
    ok(H5Dread(ds.get(), mem.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, out.values.data()), path_,
       ": cannot read dataset ", path, " (file damaged or truncated?)");
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Attributes

namespace {
// Reads every element of a string attribute, fixed- or variable-length.
std::vector<std::string> read_strings(const std::string& file, const std::string& where, hid_t attr, hid_t type,
                                      int64_t n) {
  std::vector<std::string> out;
  if (n == 0) return out;
  if (H5Tis_variable_str(type) > 0) {
    Handle mem = make_string_type(H5Tget_cset(type));
    std::vector<char*> ptrs(static_cast<size_t>(n), nullptr);
    const herr_t r = H5Aread(attr, mem.get(), ptrs.data());
    for (char* p : ptrs) {
      if (r >= 0) out.emplace_back(p != nullptr ? p : "");
      if (p != nullptr) H5free_memory(p);
    }
    if (r < 0) fail(file, ": cannot read ", where);
    return out;
  }
  const size_t size = H5Tget_size(type);
  std::vector<char> buf(size * static_cast<size_t>(n));
  ok(H5Aread(attr, type, buf.data()), file, ": cannot read ", where);
  const bool space_pad = H5Tget_strpad(type) == H5T_STR_SPACEPAD;
  for (int64_t i = 0; i < n; ++i) {
    std::string s(buf.data() + i * size, size);
    s.resize(std::min(s.size(), s.find('\0')));
    if (space_pad) s.erase(s.find_last_not_of(' ') + 1);
    out.push_back(std::move(s));
  }
  return out;
}

void check_no_nul(const std::string& file, const std::string& where, const std::string& s) {
  PM_CHECK(s.find('\0') == std::string::npos, file, ": cannot write ", where,
           ": the string contains a NUL byte, which HDF5 strings cannot hold");
}
}  // namespace

bool File::has_attr(const std::string& path_in, const std::string& name) const {
  const std::string path = abs_path(path_in);
  if (!exists(path)) return false;
  const htri_t r = H5Aexists_by_name(id(), path.c_str(), name.c_str(), H5P_DEFAULT);
  H5Eclear2(H5E_DEFAULT);
  return r > 0;
}

std::vector<std::string> File::attr_names(const std::string& path_in) const {
  const std::string path = abs_path(path_in);
  PM_CHECK(exists(path), path_, ": no object ", path, describe_missing(path));
  Handle obj(ok(H5Oopen(id(), path.c_str(), H5P_DEFAULT), path_, ": cannot open ", path), H5Oclose);
  std::vector<std::string> names;
  auto collect = [](hid_t, const char* name, const H5A_info_t*, void* data) -> herr_t {
    static_cast<std::vector<std::string>*>(data)->emplace_back(name);
    return 0;
  };
  ok(H5Aiterate2(obj.get(), H5_INDEX_NAME, H5_ITER_INC, nullptr, collect, &names), path_,
     ": cannot list the attributes of ", path);
  std::sort(names.begin(), names.end());
  return names;
}

Handle File::open_attr(const std::string& path_in, const std::string& name) const {
  const std::string path = abs_path(path_in);
  PM_CHECK(exists(path), path_, ": no object ", path, " to read attribute '", name, "' from",
           describe_missing(path));
  if (!has_attr(path, name)) {
    const auto names = attr_names(path);
    throw Error(path_ + ": no attribute '" + name + "' on " + path +
                " (found: " + (names.empty() ? "none" : listing(names)) + ")");
  }
  return Handle(ok(H5Aopen_by_name(id(), path.c_str(), name.c_str(), H5P_DEFAULT, H5P_DEFAULT), path_,
                   ": cannot open attribute '", name, "' on ", path),
                H5Aclose);
}

Handle File::create_attr(const std::string& path_in, const std::string& name, int64_t type, int64_t space) {
  const std::string path = abs_path(path_in);
  require_writable("set an attribute on", path);
  PM_CHECK(exists(path), path_, ": cannot set attribute '", name, "': no object ", path, describe_missing(path));
  PM_CHECK(!name.empty(), path_, ": cannot set an attribute with an empty name on ", path);
  if (has_attr(path, name))
    ok(H5Adelete_by_name(id(), path.c_str(), name.c_str(), H5P_DEFAULT), path_, ": cannot replace attribute '",
       name, "' on ", path);
  return Handle(ok(H5Acreate_by_name(id(), path.c_str(), name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT,
                                     H5P_DEFAULT),
                   path_, ": cannot create attribute '", name, "' on ", path),
                H5Aclose);
}

void File::set_attr(const std::string& path, const std::string& name, const std::string& value) {
  const std::string where = "attribute '" + name + "' on " + abs_path(path);
  check_no_nul(path_, where, value);
  Handle type = make_string_type();
  Handle space = make_space(Shape{});
  Handle attr = create_attr(path, name, type.get(), space.get());
  const char* p = value.c_str();
  ok(H5Awrite(attr.get(), type.get(), &p), path_, ": cannot write ", where);
}

void File::set_attr(const std::string& path, const std::string& name, const std::vector<std::string>& value) {
  const std::string where = "attribute '" + name + "' on " + abs_path(path);
  std::vector<const char*> ptrs;
  for (const auto& s : value) {
    check_no_nul(path_, where, s);
    ptrs.push_back(s.c_str());
  }
  Handle type = make_string_type();
  Handle space = make_space(Shape{static_cast<int64_t>(value.size())});
  Handle attr = create_attr(path, name, type.get(), space.get());
  if (!ptrs.empty()) ok(H5Awrite(attr.get(), type.get(), ptrs.data()), path_, ": cannot write ", where);
}

void File::set_attr(const std::string& path, const std::string& name, int64_t value) {
  Handle space = make_space(Shape{});
  Handle attr = create_attr(path, name, H5T_STD_I64LE, space.get());
  ok(H5Awrite(attr.get(), H5T_NATIVE_INT64, &value), path_, ": cannot write attribute '", name, "' on ",
     abs_path(path));
}

void File::set_attr(const std::string& path, const std::string& name, double value) {
  Handle space = make_space(Shape{});
  Handle attr = create_attr(path, name, H5T_IEEE_F64LE, space.get());
  ok(H5Awrite(attr.get(), H5T_NATIVE_DOUBLE, &value), path_, ": cannot write attribute '", name, "' on ",
     abs_path(path));
}

namespace {
struct AttrInfo {
  Handle type;
  int64_t rank;
  int64_t npoints;
};

AttrInfo inspect_attr(const std::string& file, const std::string& where, hid_t attr) {
  AttrInfo info{Handle(ok(H5Aget_type(attr), file, ": cannot read the type of ", where), H5Tclose), 0, 0};
  Handle space(ok(H5Aget_space(attr), file, ": cannot read the shape of ", where), H5Sclose);
  info.rank = ok(H5Sget_simple_extent_ndims(space.get()), file, ": cannot read the shape of ", where);
  info.npoints = ok(H5Sget_simple_extent_npoints(space.get()), file, ": cannot read the shape of ", where);
  return info;
}
}  // namespace

template <>
std::string File::get_attr<std::string>(const std::string& path, const std::string& name) const {
  const std::string where = "attribute '" + name + "' on " + abs_path(path);
  Handle attr = open_attr(path, name);
  AttrInfo info = inspect_attr(path_, where, attr.get());
  PM_CHECK(H5Tget_class(info.type.get()) == H5T_STRING, path_, ": ", where, " has type ",
           type_name(info.type.get()), ", expected string");
  PM_CHECK(info.npoints == 1, path_, ": ", where, " holds ", info.npoints, " strings, expected one");
  return read_strings(path_, where, attr.get(), info.type.get(), 1)[0];
}

template <>
std::vector<std::string> File::get_attr<std::vector<std::string>>(const std::string& path,
                                                                  const std::string& name) const {
  const std::string where = "attribute '" + name + "' on " + abs_path(path);
  Handle attr = open_attr(path, name);
  AttrInfo info = inspect_attr(path_, where, attr.get());
  PM_CHECK(H5Tget_class(info.type.get()) == H5T_STRING, path_, ": ", where, " has type ",
           type_name(info.type.get()), ", expected a list of strings");
  PM_CHECK(info.rank == 1, path_, ": ", where, " has rank ", info.rank, ", expected a 1-D list of strings");
  return read_strings(path_, where, attr.get(), info.type.get(), info.npoints);
}

template <>
int64_t File::get_attr<int64_t>(const std::string& path, const std::string& name) const {
  const std::string where = "attribute '" + name + "' on " + abs_path(path);
  Handle attr = open_attr(path, name);
  AttrInfo info = inspect_attr(path_, where, attr.get());
  PM_CHECK(H5Tget_class(info.type.get()) == H5T_INTEGER, path_, ": ", where, " has type ",
           type_name(info.type.get()), ", expected int64");
  PM_CHECK(info.npoints == 1, path_, ": ", where, " holds ", info.npoints, " values, expected one");
  int64_t v = 0;
  ok(H5Aread(attr.get(), H5T_NATIVE_INT64, &v), path_, ": cannot read ", where);
  return v;
}

template <>
double File::get_attr<double>(const std::string& path, const std::string& name) const {
  const std::string where = "attribute '" + name + "' on " + abs_path(path);
  Handle attr = open_attr(path, name);
  AttrInfo info = inspect_attr(path_, where, attr.get());
  const H5T_class_t cls = H5Tget_class(info.type.get());
  PM_CHECK(cls == H5T_FLOAT || cls == H5T_INTEGER, path_, ": ", where, " has type ", type_name(info.type.get()),
           ", expected float64");
  PM_CHECK(info.npoints == 1, path_, ": ", where, " holds ", info.npoints, " values, expected one");
  double v = 0;
  ok(H5Aread(attr.get(), H5T_NATIVE_DOUBLE, &v), path_, ": cannot read ", where);
  return v;
}

}  // namespace pm::h5
