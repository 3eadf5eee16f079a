// NumPy .npy reader and writer (see npy.h). The header is a Python dict literal; it is parsed by a
// small recursive-descent reader that accepts exactly what NumPy's own reader accepts for the keys
// 'descr', 'fortran_order' and 'shape' (quotes of either kind, True/False, tuples of ints with an
// optional trailing comma, any whitespace) and nothing more. Not a general Python-literal parser:
// structured dtypes, escapes in strings and unknown keys are refused.
#include "data/npy.h"

#include <bit>
#include <cfloat>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>
#include <string_view>

#include "tensor/check.h"

namespace pm::data {

// Values are copied byte for byte, so the host must store numbers as .npy files do.
static_assert(std::endian::native == std::endian::little, "npy: only little-endian hosts are supported");

namespace {

constexpr char kMagic[] = "\x93NUMPY";
constexpr size_t kMagicLen = 6;

struct Header {
  NpyType type = NpyType::f32;
  std::vector<int64_t> shape;
};

// Reads the header dict. Every error names the file and quotes what it found.
class HeaderParser {
 public:
  HeaderParser(std::string_view text, const std::string& name) : s_(text), name_(name) {}

  Header parse() {
    std::optional<std::string> descr;
    std::optional<bool> fortran;
    std::optional<std::vector<int64_t>> shape;
    skip_ws();
    expect('{');
    skip_ws();
    while (peek() != '}') {
      const std::string key = parse_string();
      skip_ws();
      expect(':');
      skip_ws();
      if (key == "descr") {
        PM_CHECK(!descr, name_, ": npy header has 'descr' twice");
        PM_CHECK(peek() != '[', name_, ": structured dtypes are not supported (expected a descr such as '<f4', got a list)");
        descr = parse_string();
      } else if (key == "fortran_order") {
        PM_CHECK(!fortran, name_, ": npy header has 'fortran_order' twice");
        fortran = parse_bool();
      } else if (key == "shape") {
        PM_CHECK(!shape, name_, ": npy header has 'shape' twice");
        shape = parse_shape();
      } else {
        fail("unexpected key '", key, "' (expected only 'descr', 'fortran_order' and 'shape')");
      }
      skip_ws();
      if (peek() == ',') {
        ++pos_;
        skip_ws();
      } else if (peek() != '}') {
        fail("expected ',' or '}' after the value of '", key, "', got ", quote_here());
      }
    }
    ++pos_;  // '}'
    skip_ws();
    PM_CHECK(pos_ == s_.size(), name_, ": npy header has trailing characters after the dict: ", quote_here());
    PM_CHECK(descr && fortran && shape, name_, ": npy header lacks ", !descr ? "'descr'" : !fortran ? "'fortran_order'" : "'shape'");
    PM_CHECK(!*fortran, name_, ": Fortran-order arrays are not supported (expected fortran_order False, got True); "
             "save with np.ascontiguousarray");
    Header h;
    h.type = dtype_of(*descr);
    h.shape = std::move(*shape);
    return h;
  }

 private:
  template <class... Parts>
  [[noreturn]] void fail(const Parts&... parts) const {
    throw Error(detail::concat(name_, ": malformed npy header: ", parts...));
  }

  char peek() const { return pos_ < s_.size() ? s_[pos_] : '\0'; }
  bool at_end() const { return pos_ >= s_.size(); }

  std::string quote_here() const {
    if (at_end()) return "the end of the header";
    return "'" + std::string(s_.substr(pos_, 16)) + "'";
  }

  void skip_ws() {
    while (!at_end() && (s_[pos_] == ' ' || s_[pos_] == '\t' || s_[pos_] == '\n' || s_[pos_] == '\r')) ++pos_;
  }

  void expect(char c) {
    if (peek() != c || at_end()) fail("expected '", c, "', got ", quote_here());
    ++pos_;
  }

  std::string parse_string() {
    const char q = peek();
    if (q != '\'' && q != '"') fail("expected a quoted string, got ", quote_here());
    const size_t begin = ++pos_;
    while (!at_end() && s_[pos_] != q) {
      if (s_[pos_] == '\\') fail("escapes in strings are not supported");
      ++pos_;
    }
    if (at_end()) fail("unterminated string");
    return std::string(s_.substr(begin, pos_++ - begin));
  }

  bool parse_bool() {
    if (s_.substr(pos_, 4) == "True") {
      pos_ += 4;
      return true;
    }
    if (s_.substr(pos_, 5) == "False") {
      pos_ += 5;
      return false;
    }
    fail("expected True or False for 'fortran_order', got ", quote_here());
  }

  int64_t parse_int() {
    // Dims beyond 2^62 cannot describe a file anyway; the limit keeps the arithmetic exact.
    constexpr int64_t kLimit = int64_t{1} << 62;
    if (peek() < '0' || peek() > '9') fail("expected a non-negative integer in 'shape', got ", quote_here());
    int64_t v = 0;
    while (peek() >= '0' && peek() <= '9' && !at_end()) {
      const int digit = s_[pos_++] - '0';
      // Checked before the product: v·10 itself must not overflow (found by fuzz_npy).
      if (v > (kLimit - digit) / 10) fail("dimension in 'shape' is too large (more than 2^62)");
      v = v * 10 + digit;
    }
    if (peek() == 'L' && !at_end()) ++pos_;  // Python 2 long literal, as old NumPy wrote
    return v;
  }

  // A Python tuple: '()' , '(n,)' , '(n, m)' , '(n, m,)'. '(n)' is an int in Python, not a tuple.
  std::vector<int64_t> parse_shape() {
    if (peek() != '(') fail("expected a tuple for 'shape', got ", quote_here());
    ++pos_;
    std::vector<int64_t> dims;
    bool trailing_comma = false;
    skip_ws();
    while (peek() != ')') {
      if (at_end()) fail("unterminated 'shape' tuple");
      dims.push_back(parse_int());
      PM_CHECK(dims.size() <= static_cast<size_t>(Shape::kMaxDims), name_, ": arrays of rank at most ", Shape::kMaxDims,
               " are supported, got a longer shape");
      skip_ws();
      trailing_comma = false;
      if (peek() == ',') {
        ++pos_;
        trailing_comma = true;
        skip_ws();
      } else if (peek() != ')') {
        fail("expected ',' or ')' in 'shape', got ", quote_here());
      }
    }
    ++pos_;
    if (dims.size() == 1 && !trailing_comma) fail("'shape' (n) is not a tuple; expected (n,)");
    return dims;
  }

  NpyType dtype_of(const std::string& d) const {
    if (d == "<f4") return NpyType::f32;
    if (d == "<f8") return NpyType::f64;
    if (d == "<i4") return NpyType::i32;
    if (d == "<i8") return NpyType::i64;
    if (d == "|b1") return NpyType::b1;
    constexpr const char* kSupported = "'<f4', '<f8', '<i4', '<i8' or '|b1'";
    PM_CHECK(d.empty() || d[0] != '>', name_, ": big-endian arrays are not supported (expected ", kSupported, ", got '",
             d, "'); convert with arr.astype(arr.dtype.newbyteorder('<'))");
    PM_CHECK(d.find('O') == std::string::npos, name_, ": object arrays are not supported (expected ", kSupported,
             ", got '", d, "')");
    throw Error(detail::concat(name_, ": unsupported dtype (expected ", kSupported, ", got '", d, "')"));
  }

  std::string_view s_;
  const std::string& name_;
  size_t pos_ = 0;
};

uint32_t read_le(const uint8_t* p, int bytes) {
  uint32_t v = 0;
  for (int i = bytes - 1; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

// As NumPy prints a shape tuple: (), (3,), (2, 3).
std::string format_shape(const Shape& shape) {
  std::string s = "(";
  for (int d = 0; d < shape.ndim(); ++d) s += (d > 0 ? ", " : "") + std::to_string(shape[d]);
  return s + (shape.ndim() == 1 ? ",)" : ")");
}

std::vector<uint8_t> read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  PM_CHECK(in.good(), path, ": cannot open for reading");
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  PM_CHECK(!in.bad(), path, ": read error");
  return bytes;
}

}  // namespace

size_t npy_itemsize(NpyType type) {
  switch (type) {
    case NpyType::f32: return 4;
    case NpyType::f64: return 8;
    case NpyType::i32: return 4;
    case NpyType::i64: return 8;
    case NpyType::b1: return 1;
  }
  return 0;
}

const char* npy_descr(NpyType type) {
  switch (type) {
    case NpyType::f32: return "<f4";
    case NpyType::f64: return "<f8";
    case NpyType::i32: return "<i4";
    case NpyType::i64: return "<i8";
    case NpyType::b1: return "|b1";
  }
  return "?";
}

NpyArray parse_npy(const uint8_t* data, size_t size, const std::string& name) {
  PM_CHECK(size >= 10 && std::memcmp(data, kMagic, kMagicLen) == 0, name,
           ": not a .npy file (expected the magic bytes \\x93NUMPY at the start, got ",
           size < 10 ? "a file of " + std::to_string(size) + " bytes" : std::string("other bytes"), ")");
  const int major = data[6], minor = data[7];
  PM_CHECK((major >= 1 && major <= 3) && minor == 0, name, ": unsupported npy format version (expected 1.0, 2.0 or 3.0, got ",
           major, ".", minor, ")");
  const size_t len_bytes = major == 1 ? 2 : 4;
  const size_t header_begin = kMagicLen + 2 + len_bytes;
  PM_CHECK(size >= header_begin, name, ": truncated npy preamble (expected ", header_begin, " bytes, got ", size, ")");
  const size_t header_len = read_le(data + kMagicLen + 2, static_cast<int>(len_bytes));
  PM_CHECK(header_len <= size - header_begin, name, ": npy header length ", header_len, " overruns the file (",
           size - header_begin, " bytes after the preamble)");
  const std::string_view text(reinterpret_cast<const char*>(data + header_begin), header_len);
  Header h = HeaderParser(text, name).parse();

  NpyArray a;
  a.type = h.type;
  a.shape = Shape(h.shape);
  const size_t item = npy_itemsize(a.type);
  // numel · itemsize without overflow. The non-zero dims alone must fit as well: Shape::numel()
  // multiplies in order, so (2^40, 2^40, 0) would overflow there before reaching the 0.
  uint64_t nonzero = 1;
  bool has_zero = false;
  for (int64_t d : h.shape) {
    if (d == 0) {
      has_zero = true;
      continue;
    }
    PM_CHECK(nonzero <= static_cast<uint64_t>(std::numeric_limits<int64_t>::max()) / item / static_cast<uint64_t>(d),
             name, ": npy shape ", format_shape(a.shape), " of ", npy_descr(a.type), " is too large (more than 2^63 bytes)");
    nonzero *= static_cast<uint64_t>(d);
  }
  const uint64_t expected = has_zero ? 0 : nonzero * item;
  const size_t body = size - header_begin - header_len;
  PM_CHECK(expected == body, name, ": npy data size mismatch (expected ", expected, " bytes for shape ",
           format_shape(a.shape), " of ", npy_descr(a.type), ", got ", body, ")",
           expected > body ? "; the file is truncated" : "");
  a.bytes.assign(data + header_begin + header_len, data + size);
  return a;
}

NpyArray read_npy(const std::string& path) {
  const std::vector<uint8_t> bytes = read_file(path);
  return parse_npy(bytes.data(), bytes.size(), path);
}

Tensor npy_to_tensor(const NpyArray& a, const std::string& name) {
  const int64_t n = a.shape.numel();
  PM_CHECK(a.bytes.size() == static_cast<size_t>(n) * npy_itemsize(a.type), name, ": npy array holds ", a.bytes.size(),
           " bytes, expected ", static_cast<size_t>(n) * npy_itemsize(a.type), " for shape ", a.shape);
  Tensor t = Tensor::empty(a.shape);
  float* out = t.data();
  const uint8_t* in = a.bytes.data();
  switch (a.type) {
    case NpyType::f32:
      if (n > 0) std::memcpy(out, in, static_cast<size_t>(n) * 4);
      break;
    case NpyType::f64:
      for (int64_t i = 0; i < n; ++i) {
        double v;
        std::memcpy(&v, in + 8 * i, 8);
        // A finite double beyond float's range would be undefined behaviour to cast: saturate to inf.
        out[i] = v > FLT_MAX ? std::numeric_limits<float>::infinity()
                 : v < -FLT_MAX ? -std::numeric_limits<float>::infinity()
                                : static_cast<float>(v);
      }
      break;
    case NpyType::i32:
      for (int64_t i = 0; i < n; ++i) {
        int32_t v;
        std::memcpy(&v, in + 4 * i, 4);
        out[i] = static_cast<float>(v);
      }
      break;
    case NpyType::i64:
      for (int64_t i = 0; i < n; ++i) {
        int64_t v;
        std::memcpy(&v, in + 8 * i, 8);
        out[i] = static_cast<float>(v);
      }
      break;
    case NpyType::b1:
      for (int64_t i = 0; i < n; ++i) out[i] = in[i] != 0 ? 1.0f : 0.0f;
      break;
  }
  return t;
}

std::vector<int64_t> npy_to_int64(const NpyArray& a, const std::string& name) {
  PM_CHECK(a.type == NpyType::i32 || a.type == NpyType::i64 || a.type == NpyType::b1, name,
           ": expected an integer or bool array, got ", npy_descr(a.type));
  const int64_t n = a.shape.numel();
  PM_CHECK(a.bytes.size() == static_cast<size_t>(n) * npy_itemsize(a.type), name, ": npy array holds ", a.bytes.size(),
           " bytes, expected ", static_cast<size_t>(n) * npy_itemsize(a.type), " for shape ", a.shape);
  std::vector<int64_t> out(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) {
    if (a.type == NpyType::i64) {
      std::memcpy(&out[i], a.bytes.data() + 8 * i, 8);
    } else if (a.type == NpyType::i32) {
      int32_t v;
      std::memcpy(&v, a.bytes.data() + 4 * i, 4);
      out[i] = v;
    } else {
      out[i] = a.bytes[i] != 0;
    }
  }
  return out;
}

Tensor read_npy_tensor(const std::string& path) { return npy_to_tensor(read_npy(path), path); }

std::vector<uint8_t> encode_npy(const NpyArray& a) {
  const size_t expected = static_cast<size_t>(a.shape.numel()) * npy_itemsize(a.type);
  PM_CHECK(a.bytes.size() == expected, "encode_npy: expected ", expected, " bytes for shape ", a.shape, " of ",
           npy_descr(a.type), ", got ", a.bytes.size());
  std::string header = std::string("{'descr': '") + npy_descr(a.type) + "', 'fortran_order': False, 'shape': " +
                       format_shape(a.shape) + ", }";
  // Version 1.0's length field is 16 bits; NumPy switches to 2.0 only when the header needs more.
  const int major = header.size() + 1 + 10 <= 65535 ? 1 : 2;
  const size_t preamble = major == 1 ? 10 : 12;
  const size_t total = (preamble + header.size() + 1 + 63) / 64 * 64;  // data starts 64-byte aligned
  header.append(total - preamble - header.size() - 1, ' ');
  header.push_back('\n');
  std::vector<uint8_t> out(kMagic, kMagic + kMagicLen);
  out.push_back(static_cast<uint8_t>(major));
  out.push_back(0);
  for (size_t i = 0; i < preamble - 8; ++i) out.push_back(static_cast<uint8_t>(header.size() >> (8 * i)));
  out.insert(out.end(), header.begin(), header.end());
  out.insert(out.end(), a.bytes.begin(), a.bytes.end());
  return out;
}

void write_npy(const std::string& path, const NpyArray& a) {
  const std::vector<uint8_t> image = encode_npy(a);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  PM_CHECK(out.good(), path, ": cannot open for writing");
  out.write(reinterpret_cast<const char*>(image.data()), static_cast<std::streamsize>(image.size()));
  out.close();
  PM_CHECK(!out.fail(), path, ": write failed (disk full?)");
}

void write_npy(const std::string& path, const Tensor& t) {
  NpyArray a;
  a.type = NpyType::f32;
  a.shape = t.shape();
  const size_t n = static_cast<size_t>(t.numel()) * 4;
  a.bytes.resize(n);
  if (n > 0) std::memcpy(a.bytes.data(), t.data(), n);
  write_npy(path, a);
}

void write_npy(const std::string& path, const std::vector<int64_t>& values, const Shape& shape) {
  PM_CHECK(static_cast<int64_t>(values.size()) == shape.numel(), path, ": write_npy expected ", shape.numel(),
           " values for shape ", shape, ", got ", values.size());
  NpyArray a;
  a.type = NpyType::i64;
  a.shape = shape;
  a.bytes.resize(values.size() * 8);
  if (!values.empty()) std::memcpy(a.bytes.data(), values.data(), values.size() * 8);
  write_npy(path, a);
}

}  // namespace pm::data
