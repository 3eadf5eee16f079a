// pm::h5: round trips of every stored type, the error messages, and bad files that must give a
// pm::Error instead of a crash. A few fixtures are written with the raw C API to stand in for
// h5py-made files (float64, int32, bool enums, fixed-length strings).
#include <gtest/gtest.h>
#include <hdf5.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "support/expect.h"
#include "support/temp_dir.h"
#include "tensor/hdf5.h"
#include "tensor/random.h"
#include "tensor/tensor.h"

namespace pm {
namespace {

using testing::contains;

using testing::error_of;

using testing::expect_error;

namespace fs = std::filesystem;
using h5::File;

// Each test gets its own scratch directory (support/temp_dir.h).
class H5 : public testing::TempDirTest {
 protected:
};


bool same_bits(const Tensor& a, const Tensor& b) {
  return a.shape() == b.shape() && std::memcmp(a.data(), b.data(), sizeof(float) * a.numel()) == 0;
}

void write_bytes(const std::string& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary);
  out << bytes;
}

TEST_F(H5, FloatTensorsOfRanks0To5RoundTripBitExact) {
  Generator gen(3);
  const std::vector<Shape> shapes = {Shape{}, Shape{17}, Shape{3, 33}, Shape{2, 3, 5},
                                     Shape{1, 2, 3, 4}, Shape{2, 1, 3, 1, 4}, Shape{0, 3}};
  std::vector<Tensor> written;
  {
    File f = File::create(path("a.h5"));
    for (size_t i = 0; i < shapes.size(); ++i) {
      written.push_back(Tensor::randn(shapes[i], gen));
      f.write("/g/t" + std::to_string(i), written.back());
    }
    // Values whose bits a careless conversion would change.
    Tensor special = Tensor::from_vector(Shape{7}, {-0.0f, std::numeric_limits<float>::infinity(),
                                                    -std::numeric_limits<float>::infinity(),
                                                    std::numeric_limits<float>::denorm_min(),
                                                    std::numeric_limits<float>::max(), 1e-30f,
                                                    std::numeric_limits<float>::quiet_NaN()});
    written.push_back(special);
    f.write("/special", special);
    f.close();
  }
  File f = File::open(path("a.h5"));
  EXPECT_FALSE(f.writable());
  for (size_t i = 0; i < shapes.size(); ++i) {
    const std::string p = "/g/t" + std::to_string(i);
    EXPECT_EQ(f.shape(p), shapes[i]) << p;
    EXPECT_EQ(f.dtype(p), "float32") << p;
    Tensor back = f.read_tensor(p);
    EXPECT_TRUE(same_bits(back, written[i])) << p << " " << describe(back);
  }
  EXPECT_EQ(f.read_tensor("/g/t0").ndim(), 0);
  EXPECT_TRUE(same_bits(f.read_tensor("/special"), written.back()));
  EXPECT_TRUE(std::signbit(f.read_tensor("/special").data()[0]));
}

// Deflate: compressible data shrinks, every value comes back bit-exact, small datasets stay plain,
// and a bad level is refused.
TEST_F(H5, DeflateCompressesLargeFloatDatasetsLosslessly) {
  Tensor smooth = Tensor::zeros(Shape{64, 256});
  for (int64_t i = 0; i < smooth.numel(); ++i) smooth.data()[i] = static_cast<float>(i % 97) * 0.25f;
  Generator g(3);
  const Tensor noise = Tensor::randn(Shape{5000}, g);
  const Tensor tiny = Tensor::from_vector(Shape{3}, {1.0f, -2.0f, 3.5f});
  for (int level : {0, 6}) {
    const std::string p = path("d" + std::to_string(level) + ".h5");
    {
      File f = File::create(p);
      f.set_deflate(level);
      f.write("/smooth", smooth);
      f.write("/noise", noise);
      f.write("/tiny", tiny);
      f.write("/empty", Tensor::zeros(Shape{0, 4}));
    }
    File f = File::open(p);
    EXPECT_TRUE(same_bits(f.read_tensor("/smooth"), smooth));
    EXPECT_TRUE(same_bits(f.read_tensor("/noise"), noise));
    EXPECT_TRUE(same_bits(f.read_tensor("/tiny"), tiny));
    EXPECT_EQ(f.read_tensor("/empty").shape(), (Shape{0, 4}));
  }
  // 64 KiB of a 97-value cycle: deflate must do far better than half.
  EXPECT_LT(fs::file_size(path("d6.h5")) * 2, fs::file_size(path("d0.h5")));
  File f = File::create(path("bad.h5"));
  expect_error([&] { f.set_deflate(10); }, {"deflate level must be 0..9, got 10"});
}

TEST_F(H5, Int64AndUint8RoundTrip) {
  const std::vector<int64_t> ints = {std::numeric_limits<int64_t>::min(), -1, 0, 196, 1LL << 40,
                                     std::numeric_limits<int64_t>::max()};
  std::vector<uint8_t> bytes(256);
  for (int i = 0; i < 256; ++i) bytes[i] = static_cast<uint8_t>(i);
  {
    File f = File::create(path("i.h5"));
    f.write_int64("/lengths", ints, Shape{2, 3});
    f.write("/t", IndexTensor(Shape{4}, {7, 0, 999, -3}));
    f.write_int64("/scalar", {42}, Shape{});
    f.write_uint8("/uncond", bytes, Shape{16, 16});
    EXPECT_THROW(f.write_int64("/bad", {1, 2}, Shape{3}), Error);
  }
  File f = File::open(path("i.h5"));
  IndexTensor l = f.read_int64("/lengths");
  EXPECT_EQ(l.shape, (Shape{2, 3}));
  EXPECT_EQ(l.values, ints);
  EXPECT_EQ(f.read_int64("/t").values, (std::vector<int64_t>{7, 0, 999, -3}));
  EXPECT_EQ(f.read_int64("/scalar").shape, Shape{});
  EXPECT_EQ(f.read_int64("/scalar").values, (std::vector<int64_t>{42}));
  h5::ByteArray u = f.read_uint8("/uncond");
  EXPECT_EQ(u.shape, (Shape{16, 16}));
  EXPECT_EQ(u.values, bytes);
  EXPECT_EQ(f.dtype("/lengths"), "int64");
  EXPECT_EQ(f.dtype("/uncond"), "uint8");
}

TEST_F(H5, AttributesRoundTripOnRootGroupsAndDatasets) {
  const std::string json = "{\"arch\": \"trans_enc\", \"latent_dim\": 512}\nsecond line";
  const std::vector<std::string> texts = {"a person walks forward", "", "ünïcödé ✓", "x"};
  {
    File f = File::create(path("attr.h5"));
    f.create_group("/motion");
    f.write("/motion/joints", Tensor::zeros(Shape{1, 2, 22, 3}));
    f.set_attr("/", "config", json);
    f.set_attr("/", "empty", std::string());
    f.set_attr("/", "texts", texts);
    f.set_attr("/", "no_texts", std::vector<std::string>{});
    f.set_attr("/motion", "fps", 20.0);
    f.set_attr("/motion", "pi", 3.141592653589793);
    f.set_attr("/motion/joints", "step", int64_t{-1234567890123});
    f.set_attr("/motion/joints", "small", 7);
    f.set_attr("/motion/joints", "kind", "literal");
    // Replacing an attribute may change its type.
    f.set_attr("/", "replaced", int64_t{1});
    f.set_attr("/", "replaced", "now a string");
  }
  File f = File::open(path("attr.h5"));
  EXPECT_EQ(f.get_attr<std::string>("/", "config"), json);
  EXPECT_EQ(f.get_attr<std::string>("/", "empty"), "");
  EXPECT_EQ(f.get_attr<std::vector<std::string>>("/", "texts"), texts);
  EXPECT_TRUE(f.get_attr<std::vector<std::string>>("/", "no_texts").empty());
  EXPECT_EQ(f.get_attr<double>("/motion", "fps"), 20.0);
  EXPECT_EQ(f.get_attr<double>("/motion", "pi"), 3.141592653589793);
  EXPECT_EQ(f.get_attr<int64_t>("/motion/joints", "step"), -1234567890123);
  EXPECT_EQ(f.get_attr<int64_t>("/motion/joints", "small"), 7);
  EXPECT_EQ(f.get_attr<double>("/motion/joints", "small"), 7.0);  // integers widen to double
  EXPECT_EQ(f.get_attr<std::string>("/motion/joints", "kind"), "literal");
  EXPECT_EQ(f.get_attr<std::string>("/", "replaced"), "now a string");
  EXPECT_TRUE(f.has_attr("/", "config"));
  EXPECT_FALSE(f.has_attr("/", "nope"));
  EXPECT_FALSE(f.has_attr("/missing", "config"));
  EXPECT_EQ(f.attr_names("/"), (std::vector<std::string>{"config", "empty", "no_texts", "replaced", "texts"}));
}

TEST_F(H5, LongStringListsExceedTheCompactAttributeLimit) {
  // 20000 texts of ~60 bytes: over 1 MB of strings, well past the 64 KiB compact-attribute limit.
  std::vector<std::string> texts;
  for (int i = 0; i < 20000; ++i) texts.push_back("text number " + std::to_string(i) + std::string(48, 'x'));
  const std::string big(200000, 'j');
  {
    File f = File::create(path("long.h5"));
    f.set_attr("/", "texts", texts);
    f.set_attr("/", "big", big);
  }
  File f = File::open(path("long.h5"));
  EXPECT_EQ(f.get_attr<std::vector<std::string>>("/", "texts"), texts);
  EXPECT_EQ(f.get_attr<std::string>("/", "big"), big);
}

TEST_F(H5, GroupsPathsAndListing) {
  File f = File::create(path("g.h5"));
  f.create_group("/a/b/c");
  f.create_group("a/b");  // relative paths start at the root; existing groups are fine
  f.write("/a/z", Tensor::zeros(Shape{1}));
  f.write("/a/m", Tensor::zeros(Shape{1}));
  f.write("/state_dict/seqTransEncoder.layers.0.self_attn.in_proj_weight", Tensor::zeros(Shape{6, 2}));
  f.write("/state_dict/embed_text.bias", Tensor::zeros(Shape{2}));
  f.write("/x/y/z", Tensor::zeros(Shape{}));  // creates /x and /x/y
  EXPECT_TRUE(f.exists("/"));
  EXPECT_TRUE(f.exists("/a/b/c"));
  EXPECT_TRUE(f.is_group("/a/b/c"));
  EXPECT_FALSE(f.is_dataset("/a/b/c"));
  EXPECT_TRUE(f.is_dataset("/a/z"));
  EXPECT_TRUE(f.is_group("/x/y"));
  EXPECT_FALSE(f.exists("/a/q"));
  EXPECT_FALSE(f.exists("/a/z/under_a_dataset"));
  EXPECT_FALSE(f.exists("/nope/deeper"));
  EXPECT_EQ(f.list("/a"), (std::vector<std::string>{"m", "z"}));
  EXPECT_EQ(f.list_groups("/a"), (std::vector<std::string>{"b"}));
  EXPECT_EQ(f.list_groups("/"), (std::vector<std::string>{"a", "state_dict", "x"}));
  EXPECT_TRUE(f.list("/").empty());
  // Dotted keys stay single names, not nested groups.
  EXPECT_EQ(f.list("/state_dict"),
            (std::vector<std::string>{"embed_text.bias", "seqTransEncoder.layers.0.self_attn.in_proj_weight"}));
  EXPECT_TRUE(f.list_groups("/state_dict").empty());
  EXPECT_FALSE(f.exists("/state_dict/seqTransEncoder"));
  EXPECT_TRUE(contains(error_of([&] { f.create_group("/a/z/sub"); }), "/a/z exists and is a dataset"));
  EXPECT_TRUE(contains(error_of([&] { f.list("/a/z"); }), "/a/z is a dataset, expected a group"));
}

TEST_F(H5, WritesThatMustFail) {
  const std::string p = path("w.h5");
  {
    File f = File::create(p);
    f.write("/t", Tensor::ones(Shape{2}));
    EXPECT_TRUE(contains(error_of([&] { f.write("/t", Tensor::ones(Shape{2})); }), "/t: it already exists"));
    EXPECT_TRUE(contains(error_of([&] { f.write("/u", Tensor()); }), "undefined"));
    EXPECT_TRUE(contains(error_of([&] { f.set_attr("/nope", "a", int64_t{1}); }), "no object /nope"));
    EXPECT_TRUE(contains(error_of([&] { f.set_attr("/", "nul", std::string("a\0b", 3)); }), "NUL"));
    f.close();
    EXPECT_TRUE(contains(error_of([&] { f.read_tensor("/t"); }), "file is closed"));
  }
  File f = File::open(p);
  const std::string e = error_of([&] { f.write("/v", Tensor::ones(Shape{2})); });
  EXPECT_TRUE(contains(e, "read-only")) << e;
  EXPECT_TRUE(contains(e, p)) << e;
  EXPECT_THROW(f.set_attr("/", "a", 1.0), Error);
  EXPECT_TRUE(contains(error_of([] { File::create("/nonexistent_dir_pm/x.h5"); }), "does not exist"));
}

TEST_F(H5, WrongTypesSayExpectedAndFound) {
  const std::string p = path("x.h5");
  {
    File f = File::create(p);
    f.write_int64("/state_dict/foo", {1, 2}, Shape{2});
    f.write("/f", Tensor::ones(Shape{2}));
    f.set_attr("/", "config", "{}");
    f.set_attr("/", "step", int64_t{3});
  }
  File f = File::open(p);
  auto expect_msg = [&](auto&& fn, const std::string& part) {
    const std::string e = error_of(fn);
    EXPECT_TRUE(contains(e, part)) << e;
    EXPECT_TRUE(contains(e, p)) << e;
  };
  expect_msg([&] { f.read_tensor("/state_dict/foo"); },
             "dataset /state_dict/foo has type int64, expected float32");
  expect_msg([&] { f.read_int64("/f"); }, "dataset /f has type float32, expected int64");
  expect_msg([&] { f.read_uint8("/state_dict/foo"); }, "has type int64, expected uint8");
  expect_msg([&] { f.get_attr<int64_t>("/", "config"); },
             "attribute 'config' on / has type string, expected int64");
  expect_msg([&] { f.get_attr<std::string>("/", "step"); },
             "attribute 'step' on / has type int64, expected string");
  expect_msg([&] { f.get_attr<std::vector<std::string>>("/", "config"); }, "expected a 1-D list of strings");
  expect_msg([&] { f.read_tensor("/state_dict"); }, "/state_dict is a group, expected a dataset");
}

TEST_F(H5, MissingObjectsListWhatIsThere) {
  const std::string p = path("fixture.h5");
  {
    File f = File::create(p);
    f.write("/t", Tensor::zeros(Shape{2}));
    f.write("/text_embedding", Tensor::zeros(Shape{2, 4}));
    f.create_group("/empty");
    f.set_attr("/", "fps", 20.0);
  }
  File f = File::open(p);
  std::string e = error_of([&] { f.read_tensor("/x_t"); });
  EXPECT_TRUE(contains(e, p + ": no dataset /x_t (found: /empty/, /t, /text_embedding)")) << e;
  e = error_of([&] { f.read_tensor("/empty/x"); });
  EXPECT_TRUE(contains(e, "no dataset /empty/x (found: nothing)")) << e;
  e = error_of([&] { f.read_int64("/a/b/c"); });
  EXPECT_TRUE(contains(e, "no dataset /a/b/c (no group /a/b; / holds: ")) << e;
  e = error_of([&] { f.list("/nope"); });
  EXPECT_TRUE(contains(e, "no group /nope")) << e;
  e = error_of([&] { f.get_attr<std::string>("/", "texts"); });
  EXPECT_TRUE(contains(e, "no attribute 'texts' on / (found: fps)")) << e;
}

// Files as h5py would write them: float64 arrays, int32 lengths, numpy bool (an int8 enum),
// fixed-length byte strings. Written with the C API since pm::h5 itself writes only its own types.
TEST_F(H5, ReadsForeignTypesWithConversion) {
  const std::string p = path("foreign.h5");
  {
    const hid_t file = H5Fcreate(p.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    ASSERT_GE(file, 0);
    const hsize_t dims[1] = {3};
    const hid_t space = H5Screate_simple(1, dims, nullptr);
    const double d[3] = {0.1, -2.5, 1e300};
    hid_t ds = H5Dcreate2(file, "/f64", H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, d);
    H5Dclose(ds);
    const int32_t l[3] = {196, -7, 40};
    ds = H5Dcreate2(file, "/i32", H5T_STD_I32LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(ds, H5T_NATIVE_INT32, H5S_ALL, H5S_ALL, H5P_DEFAULT, l);
    H5Dclose(ds);
    const hid_t boolean = H5Tenum_create(H5T_NATIVE_INT8);
    int8_t v = 0;
    H5Tenum_insert(boolean, "FALSE", &v);
    v = 1;
    H5Tenum_insert(boolean, "TRUE", &v);
    const int8_t b[3] = {1, 0, 1};
    ds = H5Dcreate2(file, "/bool", boolean, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    H5Dwrite(ds, boolean, H5S_ALL, H5S_ALL, H5P_DEFAULT, b);
    H5Dclose(ds);
    H5Tclose(boolean);
    const hid_t str = H5Tcopy(H5T_C_S1);
    H5Tset_size(str, 8);
    H5Tset_strpad(str, H5T_STR_NULLPAD);
    char texts[3][8] = {};
    std::memcpy(texts[0], "walk", 4);
    std::memcpy(texts[1], "run fast", 8);  // fills all 8 bytes: no terminator, as NULLPAD allows
    std::memcpy(texts[2], "jump", 4);
    const hid_t attr = H5Acreate2(file, "texts", str, space, H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(attr, str, texts);
    H5Aclose(attr);
    H5Tclose(str);
    H5Sclose(space);
    H5Fclose(file);
  }
  File f = File::open(p);
  EXPECT_EQ(f.dtype("/f64"), "float64");
  EXPECT_EQ(f.read_tensor("/f64").to_vector(),
            (std::vector<float>{0.1f, -2.5f, std::numeric_limits<float>::infinity()}));
  EXPECT_EQ(f.read_int64("/i32").values, (std::vector<int64_t>{196, -7, 40}));
  EXPECT_EQ(f.dtype("/i32"), "int32");
  EXPECT_EQ(f.dtype("/bool"), "bool");
  EXPECT_EQ(f.read_uint8("/bool").values, (std::vector<uint8_t>{1, 0, 1}));
  EXPECT_EQ(f.get_attr<std::vector<std::string>>("/", "texts"),
            (std::vector<std::string>{"walk", "run fast", "jump"}));
}

// Every malformed file must give a pm::Error naming the file, from open or from the first read.
TEST_F(H5, BadFilesGiveErrorsNotCrashes) {
  auto open_and_read = [](const std::string& p) {
    File f = File::open(p);
    f.read_tensor("/x");
    f.get_attr<std::string>("/", "config");
  };
  auto expect_error = [&](const std::string& p, const std::string& part) {
    const std::string e = error_of([&] { open_and_read(p); });
    EXPECT_TRUE(contains(e, p)) << e;
    EXPECT_TRUE(contains(e, part)) << e;
  };
  const std::string good = path("good.h5");
  {
    File f = File::create(good);
    Generator gen(1);
    f.write("/x", Tensor::randn(Shape{64, 263}, gen));
    f.set_attr("/", "config", "{\"arch\": \"trans_enc\"}");
  }
  EXPECT_TRUE(File::is_hdf5(good));
  EXPECT_NO_THROW(open_and_read(good));
  const auto full = fs::file_size(good);

  const std::string half = path("half.h5");
  fs::copy_file(good, half);
  fs::resize_file(half, full / 2);
  expect_error(half, "is not an HDF5 file (or is truncated)");
  // Cut anywhere: inside the superblock, the metadata, or the data.
  for (const auto cut : {full / 64, full / 8, full / 3, full - full / 8, full - 1}) {
    const std::string p = path("cut_" + std::to_string(cut) + ".h5");
    fs::copy_file(good, p);
    fs::resize_file(p, cut);
    EXPECT_THROW(open_and_read(p), Error) << cut;
  }

  std::mt19937 rng(5);
  std::string noise(4096, '\0');
  for (char& c : noise) c = static_cast<char>(rng());
  const std::string random = path("random.h5");
  write_bytes(random, noise);
  EXPECT_FALSE(File::is_hdf5(random));
  expect_error(random, "is not an HDF5 file (or is truncated)");

  // The 8-byte HDF5 signature followed by noise gets past H5Fis_hdf5 and must still fail cleanly.
  const std::string spoof = path("spoof.h5");
  write_bytes(spoof, std::string("\x89HDF\r\n\x1a\n", 8) + noise);
  EXPECT_THROW(open_and_read(spoof), Error);

  const std::string empty = path("empty.h5");
  write_bytes(empty, "");
  EXPECT_FALSE(File::is_hdf5(empty));
  expect_error(empty, "is not an HDF5 file (or is truncated)");

  const std::string missing = path("missing.h5");
  EXPECT_FALSE(File::is_hdf5(missing));
  expect_error(missing, "no such file");

  const std::string directory = path("adir.h5");
  fs::create_directory(directory);
  EXPECT_FALSE(File::is_hdf5(directory));
  expect_error(directory, "is a directory");
}

TEST(Hdf5, HalfToFloatIsExactForEveryHalf) {
  // Every one of the 65,536 bit patterns: the value is sign · 2^(e−15) · (1 + m/1024) (normal),
  // sign · 2^−14 · m/1024 (subnormal), ±inf, or a NaN keeping its payload in the top mantissa bits.
  for (uint32_t h = 0; h < 65536; ++h) {
    const float f = h5::half_to_float(static_cast<uint16_t>(h));
    const uint32_t e = (h >> 10) & 0x1f, m = h & 0x3ff;
    const double sign = (h & 0x8000) ? -1.0 : 1.0;
    if (e == 0x1f) {
      if (m == 0) ASSERT_EQ(f, static_cast<float>(sign * INFINITY)) << h;
      else ASSERT_TRUE(std::isnan(f)) << h;
      continue;
    }
    const double want = e == 0 ? sign * std::ldexp(m / 1024.0, -14) : sign * std::ldexp(1.0 + m / 1024.0, static_cast<int>(e) - 15);
    ASSERT_EQ(static_cast<double>(f), want) << h;
    ASSERT_EQ(std::signbit(f), (h & 0x8000) != 0) << h;
  }
}

}  // namespace
}  // namespace pm
