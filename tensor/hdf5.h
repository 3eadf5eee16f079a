// pm::h5: a small RAII wrapper over the HDF5 C API, for the few things priormdm stores on disk
// (checkpoints, motion files, parity fixtures): float32 / int64 / uint8 datasets of any rank, groups
// addressed by path, and string / int64 / double / string-list attributes.
// Float datasets can be written deflate-compressed (File::set_deflate); readers need nothing extra.
// Not here: chunked partial reads, or any knowledge of what the files mean; the
// checkpoint layout lives in nn/checkpoint.h, the motion layout in data/.
//
// Every failing HDF5 call becomes a pm::Error that names the file, the object path, and what was
// expected versus found; HDF5's own printing to stderr is switched off. A bad file (missing, empty,
// truncated, not HDF5, a directory) is an error, never a crash.
//
// On-disk conventions (what h5py and h5dump see):
// - float tensors: H5T_IEEE_F32LE datasets, shape as in PyTorch; a 0-dim tensor is a scalar dataspace.
// - int64: H5T_STD_I64LE; uint8: H5T_STD_U8LE.
// - string attributes: one variable-length UTF-8 string (h5py reads a `str`).
// - string-list attributes (e.g. a motion file's `texts`): a 1-D array of variable-length UTF-8
//   strings (h5py reads a numpy object array of `str`); variable-length strings live on the global
//   heap, so long lists do not hit the 64 KiB attribute-header limit.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "tensor/shape.h"
#include "tensor/tensor.h"

namespace pm::h5 {

// A row-major uint8 array (masks, flags: the `uncond` field of parity fixtures).
struct ByteArray {
  Shape shape;
  std::vector<uint8_t> values;
};

// IEEE binary16 bits -> float, exactly (how fp16 datasets are read).
float half_to_float(uint16_t h);

// An owned HDF5 identifier: closes itself with the matching H5*close. Move-only.
class Handle {
 public:
  using Closer = int (*)(int64_t);
  Handle() = default;
  Handle(int64_t id, Closer close) : id_(id), close_(close) {}
  Handle(Handle&& o) noexcept : id_(o.id_), close_(o.close_) { o.id_ = -1; }
  Handle& operator=(Handle&& o) noexcept;
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  ~Handle() { reset(); }
  int64_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }
  // Closes now; returns false when HDF5 reports a failure (only File::close cares).
  bool reset();

 private:
  int64_t id_ = -1;
  Closer close_ = nullptr;
};

class File {
 public:
  // True when `path` is a regular file that starts with an HDF5 signature. A truncated file may
  // still pass; opening or reading it then fails with a pm::Error.
  static bool is_hdf5(const std::string& path);
  // Read-only. Throws "<path> is not an HDF5 file (or is truncated)", "<path>: no such file", ...
  static File open(const std::string& path);
  // Creates, truncating an existing file.
  static File create(const std::string& path);

  File(File&&) noexcept = default;
  File& operator=(File&&) noexcept = default;
  ~File() = default;  // closes quietly; call close() to see a failure

  const std::string& path() const { return path_; }
  bool writable() const { return writable_; }
  // Writes buffered data to disk (H5Fflush), then closes; both throw on failure.
  void flush();
  void close();

  // Paths are absolute ("/state_dict/a.b.c"); a relative path is taken from the root. Dots are
  // ordinary characters in names.
  bool exists(const std::string& path) const;
  bool is_group(const std::string& path) const;
  bool is_dataset(const std::string& path) const;
  // Creates the group and any missing parents (like mkdir -p); an existing group is fine.
  void create_group(const std::string& path);
  // Names (not paths) of the datasets / subgroups directly in `group`, sorted.
  std::vector<std::string> list(const std::string& group = "/") const;
  std::vector<std::string> list_groups(const std::string& group = "/") const;

  // Float datasets written after this are stored with the byte-shuffle and deflate filters at
  // `level` (1..9; 0: off, the default), as one chunk each. Only datasets of 1024 values or more.
  void set_deflate(int level);

  // Datasets. Writers create missing parent groups and refuse to overwrite an existing object.
  Shape shape(const std::string& path) const;
  // The stored element type in words: "float32", "float64", "int64", "uint8", "string", ...
  std::string dtype(const std::string& path) const;
  void write(const std::string& path, const Tensor& t);
  void write(const std::string& path, const IndexTensor& t);
  void write_int64(const std::string& path, const std::vector<int64_t>& values, const Shape& shape);
  void write_uint8(const std::string& path, const std::vector<uint8_t>& values, const Shape& shape);
  // Any floating dataset (float16/32/64); float64 values are rounded to float32 by HDF5.
  Tensor read_tensor(const std::string& path) const;
  // Any signed or unsigned integer dataset of up to 32 bits, or int64; converted to int64.
  IndexTensor read_int64(const std::string& path) const;
  // uint8 / int8 datasets, or h5py's bool (a 1-byte enum); values copied as bytes.
  ByteArray read_uint8(const std::string& path) const;

  // Attributes on an existing group or dataset (`path` "/" is the root). Setting replaces any
  // attribute of the same name, whatever its type.
  bool has_attr(const std::string& path, const std::string& name) const;
  std::vector<std::string> attr_names(const std::string& path) const;  // sorted
  void set_attr(const std::string& path, const std::string& name, const std::string& value);
  void set_attr(const std::string& path, const std::string& name, const char* value) {
    set_attr(path, name, std::string(value));
  }
  void set_attr(const std::string& path, const std::string& name, const std::vector<std::string>& value);
  void set_attr(const std::string& path, const std::string& name, int64_t value);
  void set_attr(const std::string& path, const std::string& name, int value) {
    set_attr(path, name, static_cast<int64_t>(value));
  }
  void set_attr(const std::string& path, const std::string& name, double value);
  // T is one of std::string, std::vector<std::string>, int64_t, double. Strings may be fixed- or
  // variable-length; int64_t accepts any integer attribute; double accepts integer or float.
  template <class T>
  T get_attr(const std::string& path, const std::string& name) const;

 private:
  File(std::string path, Handle id, bool writable)
      : path_(std::move(path)), id_(std::move(id)), writable_(writable) {}
  int64_t id() const;
  void require_writable(const char* what, const std::string& path) const;
  Handle open_dataset(const std::string& path) const;
  Handle open_group(const std::string& path) const;
  Handle open_attr(const std::string& path, const std::string& name) const;
  Handle create_dataset(const std::string& path, int64_t file_type, const Shape& shape, bool compress = false);
  Handle create_attr(const std::string& path, const std::string& name, int64_t type, int64_t space);
  std::vector<std::string> list_of(const std::string& group, bool want_groups) const;
  std::string describe_missing(const std::string& path) const;

  std::string path_;
  Handle id_;
  bool writable_ = false;
  int deflate_ = 0;
};

template <>
std::string File::get_attr<std::string>(const std::string& path, const std::string& name) const;
template <>
std::vector<std::string> File::get_attr<std::vector<std::string>>(const std::string& path,
                                                                  const std::string& name) const;
template <>
int64_t File::get_attr<int64_t>(const std::string& path, const std::string& name) const;
template <>
double File::get_attr<double>(const std::string& path, const std::string& name) const;

}  // namespace pm::h5
