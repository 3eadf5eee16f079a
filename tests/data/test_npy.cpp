// NumPy .npy reading and writing: round trips for every dtype and rank, the three format versions,
// and the refusals (each must name the file and say what was wrong).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "data/npy.h"
#include "support/expect.h"

namespace pm::data {
namespace {

namespace fs = std::filesystem;
using pm::testing::expect_error;

// A fresh directory per test, removed afterwards.
struct TempDir {
  fs::path path;
  TempDir() {
    std::string tmpl = (fs::temp_directory_path() / "pm_npy_XXXXXX").string();
    PM_CHECK(mkdtemp(tmpl.data()) != nullptr, "mkdtemp failed for ", tmpl);
    path = tmpl;
  }
  ~TempDir() { fs::remove_all(path); }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

void write_bytes(const std::string& path, const std::vector<uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

// A .npy image with a hand-written header dict, in any format version (header padded like NumPy's).
std::vector<uint8_t> image(int major, const std::string& dict, const std::vector<uint8_t>& body) {
  const size_t preamble = major == 1 ? 10 : 12;
  std::string header = dict;
  while ((preamble + header.size() + 1) % 64 != 0) header.push_back(' ');
  header.push_back('\n');
  std::vector<uint8_t> out = {0x93, 'N', 'U', 'M', 'P', 'Y', static_cast<uint8_t>(major), 0};
  for (size_t i = 0; i < preamble - 8; ++i) out.push_back(static_cast<uint8_t>(header.size() >> (8 * i)));
  out.insert(out.end(), header.begin(), header.end());
  out.insert(out.end(), body.begin(), body.end());
  return out;
}

std::vector<uint8_t> counting_bytes(size_t n) {
  std::vector<uint8_t> b(n);
  for (size_t i = 0; i < n; ++i) b[i] = static_cast<uint8_t>(i * 37 + 11);
  return b;
}

TEST(Npy, RoundTripEveryDtypeAndRank) {
  TempDir dir;
  const std::vector<Shape> shapes = {Shape{}, Shape{5}, Shape{2, 3}, Shape{2, 1, 3}, Shape{2, 3, 1, 2}, Shape{0, 263}};
  for (NpyType type : {NpyType::f32, NpyType::f64, NpyType::i32, NpyType::i64, NpyType::b1}) {
    for (const Shape& shape : shapes) {
      NpyArray a;
      a.type = type;
      a.shape = shape;
      a.bytes = counting_bytes(static_cast<size_t>(shape.numel()) * npy_itemsize(type));
      if (type == NpyType::b1)
        for (auto& b : a.bytes) b &= 1;
      const std::string path = dir.file("a.npy");
      write_npy(path, a);
      const NpyArray b = read_npy(path);
      EXPECT_EQ(b.type, type) << npy_descr(type) << " " << shape;
      EXPECT_EQ(b.shape, shape) << npy_descr(type);
      EXPECT_EQ(b.bytes, a.bytes) << npy_descr(type) << " " << shape;
      EXPECT_EQ(fs::file_size(path) % 64, a.bytes.size() % 64) << "data must start 64-byte aligned";
    }
  }
}

TEST(Npy, HeaderMatchesNumPysBytes) {
  // np.save of a (2, 3) float32 array: header length 118 ('v'), dict, space padding, newline.
  const std::vector<uint8_t> img = encode_npy(NpyArray{NpyType::f32, Shape{2, 3}, counting_bytes(24)});
  const std::string dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }";
  ASSERT_EQ(img.size(), 128u + 24u);
  EXPECT_EQ(img[6], 1);
  EXPECT_EQ(img[8], 118);
  EXPECT_EQ(img[9], 0);
  EXPECT_EQ(std::string(img.begin() + 10, img.begin() + 10 + static_cast<long>(dict.size())), dict);
  EXPECT_EQ(img[127], '\n');
  const std::vector<uint8_t> one = encode_npy(NpyArray{NpyType::i64, Shape{3}, counting_bytes(24)});
  EXPECT_NE(std::string(one.begin(), one.end()).find("'shape': (3,)"), std::string::npos);
  const std::vector<uint8_t> zero = encode_npy(NpyArray{NpyType::b1, Shape{}, {1}});
  EXPECT_NE(std::string(zero.begin(), zero.end()).find("'shape': ()"), std::string::npos);
}

TEST(Npy, ReadsVersions2And3AndLooseHeaders) {
  TempDir dir;
  const std::vector<uint8_t> body = counting_bytes(2 * 4 * 4);
  for (int major : {1, 2, 3}) {
    const std::string path = dir.file("v" + std::to_string(major) + ".npy");
    write_bytes(path, image(major, "{'descr': '<i4', 'fortran_order': False, 'shape': (2, 4), }", body));
    const NpyArray a = read_npy(path);
    EXPECT_EQ(a.type, NpyType::i32) << major;
    EXPECT_EQ(a.shape, (Shape{2, 4})) << major;
    EXPECT_EQ(a.bytes, body) << major;
  }
  // Key order, double quotes, no trailing comma, tuple spacing, Python 2 longs: NumPy reads all of these.
  const std::string path = dir.file("loose.npy");
  write_bytes(path, image(1, "{\"shape\":(2,4L),'fortran_order':False,\"descr\":\"<i4\"}", body));
  const NpyArray a = read_npy(path);
  EXPECT_EQ(a.shape, (Shape{2, 4}));
}

TEST(Npy, TensorAndInt64Writers) {
  TempDir dir;
  const Tensor t = Tensor::from_vector(Shape{2, 3}, {1.5f, -2.0f, 0.0f, 3.25f, 1e-7f, -1e7f});
  write_npy(dir.file("t.npy"), t);
  const Tensor r = read_npy_tensor(dir.file("t.npy"));
  EXPECT_EQ(r.shape(), t.shape());
  EXPECT_EQ(r.to_vector(), t.to_vector());

  write_npy(dir.file("i.npy"), std::vector<int64_t>{-3, 0, 1LL << 40, 7}, Shape{2, 2});
  const NpyArray i = read_npy(dir.file("i.npy"));
  EXPECT_EQ(i.type, NpyType::i64);
  EXPECT_EQ(npy_to_int64(i, "i"), (std::vector<int64_t>{-3, 0, 1LL << 40, 7}));
  expect_error([&] { write_npy(dir.file("bad.npy"), std::vector<int64_t>{1, 2, 3}, Shape{2, 2}); }, {"bad.npy", "4", "3"});
}

TEST(Npy, ConvertsToFloat32) {
  TempDir dir;
  const double f64[3] = {0.5, -1e300, 3.0};
  std::vector<uint8_t> b(24);
  std::memcpy(b.data(), f64, 24);
  write_bytes(dir.file("d.npy"), image(1, "{'descr': '<f8', 'fortran_order': False, 'shape': (3,), }", b));
  const std::vector<float> d = read_npy_tensor(dir.file("d.npy")).to_vector();
  EXPECT_EQ(d[0], 0.5f);
  EXPECT_TRUE(std::isinf(d[1]) && d[1] < 0);
  EXPECT_EQ(d[2], 3.0f);
  write_bytes(dir.file("b.npy"), image(3, "{'descr': '|b1', 'fortran_order': False, 'shape': (3,), }", {1, 0, 1}));
  EXPECT_EQ(read_npy_tensor(dir.file("b.npy")).to_vector(), (std::vector<float>{1, 0, 1}));
  EXPECT_THROW(npy_to_int64(read_npy(dir.file("d.npy")), "d"), Error);
}

TEST(Npy, RefusalsNameTheFileAndTheProblem) {
  TempDir dir;
  const std::vector<uint8_t> body = counting_bytes(24);
  struct Case {
    std::string file;
    std::vector<uint8_t> bytes;
    std::string needle;
  };
  std::vector<uint8_t> overflow = image(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (6,), }", body);
  overflow[8] = 0xff, overflow[9] = 0xff;  // header length 65535 in a 152-byte file
  std::vector<uint8_t> overflow3 = image(3, "{'descr': '<f4', 'fortran_order': False, 'shape': (6,), }", body);
  overflow3[8] = overflow3[9] = overflow3[10] = overflow3[11] = 0xff;
  std::vector<uint8_t> bad_magic = image(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (6,), }", body);
  bad_magic[1] = 'X';
  std::vector<uint8_t> truncated = image(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (6,), }", body);
  truncated.erase(truncated.end() - 5, truncated.end());
  const std::vector<Case> cases = {
      {"big.npy", image(1, "{'descr': '>f4', 'fortran_order': False, 'shape': (6,), }", body), "big-endian"},
      {"fortran.npy", image(1, "{'descr': '<f4', 'fortran_order': True, 'shape': (2, 3), }", body), "Fortran"},
      {"object.npy", image(1, "{'descr': '|O', 'fortran_order': False, 'shape': (3,), }", body), "object"},
      {"int16.npy", image(1, "{'descr': '<i2', 'fortran_order': False, 'shape': (12,), }", body), "unsupported dtype"},
      {"struct.npy", image(1, "{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (6,), }", body), "structured"},
      {"notuple.npy", image(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (6), }", body), "not a tuple"},
      {"nokey.npy", image(1, "{'descr': '<f4', 'shape': (6,), }", body), "lacks 'fortran_order'"},
      {"extra.npy", image(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (6,), 'x': 1}", body), "unexpected key"},
      {"trailing.npy", image(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (6,), } x", body), "trailing"},
      {"version.npy", image(4, "{'descr': '<f4', 'fortran_order': False, 'shape': (6,), }", body), "version"},
      {"long.npy", image(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (7,), }", body), "truncated"},
      {"short.npy", image(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (5,), }", body), "data size mismatch"},
      {"huge.npy", image(1, "{'descr': '<f8', 'fortran_order': False, 'shape': (4611686018427387904, 8), }", body), "too large"},
      {"hugezero.npy", image(1, "{'descr': '|b1', 'fortran_order': False, 'shape': (4611686018427387904, 4, 0), }", {}),
       "too large"},
      {"rank9.npy", image(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (1,1,1,1,1,1,1,1,1), }", body), "rank"},
      {"overflow.npy", overflow, "overruns"},
      {"overflow3.npy", overflow3, "overruns"},
      {"magic.npy", bad_magic, "magic"},
      {"truncated.npy", truncated, "truncated"},
      {"tiny.npy", {0x93, 'N', 'U'}, "magic"},
  };
  for (const Case& c : cases) {
    const std::string path = dir.file(c.file);
    write_bytes(path, c.bytes);
    SCOPED_TRACE(c.file);
    expect_error([&] { read_npy(path); }, {path, c.needle});
  }
  expect_error([&] { read_npy(dir.file("missing.npy")); }, {"missing.npy", "cannot open"});
}

}  // namespace
}  // namespace pm::data
