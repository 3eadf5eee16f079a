// The HTML viewer: self-contained (no network), escaped captions, a few MB for a 10-minute motion,
// and, when Debian's `chromium` is installed, a headless screenshot that must show the figures in
// their colours where the layout puts them. Without chromium those tests skip.
//
// Set PM_SCREENSHOT_DIR to keep the pages and screenshots for a look.
#include <gtest/gtest.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "data/export_html.h"
#include "data/motion_file.h"
#include "data/skeleton.h"
#include "support/expect.h"
#include "support/synthetic_motion.h"

namespace pm::data {
namespace {

namespace fs = std::filesystem;
using pm::testing::contains;

// S samples of T frames (sample s starts 5·s frames later in the synthetic walk); P persons, person
// p shifted 1.2·p m along x.
MotionFile walks(int64_t S, int64_t P, int64_t T) {
  const Tensor src = pm::testing::synthetic_motion(T + 5 * S);
  MotionFile mf;
  mf.joints = P > 1 ? Tensor::empty(Shape{S, P, T, kJoints, 3}) : Tensor::empty(Shape{S, T, kJoints, 3});
  float* out = mf.joints.data();
  for (int64_t s = 0; s < S; ++s)
    for (int64_t p = 0; p < P; ++p)
      for (int64_t t = 0; t < T; ++t)
        for (int j = 0; j < kJoints; ++j)
          for (int i = 0; i < 3; ++i) *out++ = src.data()[((t + 5 * s) * kJoints + j) * 3 + i] + (i == 0 ? 1.2f * p : 0.0f);
  for (int64_t s = 0; s < S; ++s) mf.texts.push_back("sample " + std::to_string(s) + ": a person walks and turns");
  return mf;
}

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(Html, IsSelfContainedAndEscapesCaptions) {
  MotionFile mf = walks(2, 1, 20);
  mf.texts = {"a person </script><img src=x onerror=alert(1)> waves", "plain"};
  const std::string page = motion_to_html(mf, {"demo & <test>"});
  EXPECT_FALSE(contains(page, "http://"));
  EXPECT_FALSE(contains(page, "https://"));
  EXPECT_FALSE(contains(page, "<script src"));
  EXPECT_FALSE(contains(page, "<link"));
  EXPECT_FALSE(contains(page, "</script><img")) << "a caption closed the data block";
  EXPECT_TRUE(contains(page, "\\u003c/script\\u003e"));
  EXPECT_TRUE(contains(page, "<title>demo &amp; &lt;test&gt;</title>"));
  EXPECT_EQ(std::count(page.begin(), page.end(), '\0'), 0);
}

TEST(Html, TenMinutesAt20FpsIsAFewMegabytes) {
  MotionFile mf;
  mf.joints = pm::testing::synthetic_motion(12000).reshape(Shape{1, 12000, kJoints, 3});
  mf.texts = {"walk", "turn", "sit"};
  mf.segment.assign(12000, 0);
  mf.frame_kind.assign(12000, kFrameInterval);
  for (int64_t t = 4000; t < 12000; ++t) mf.segment[t] = t < 8000 ? 1 : 2;
  const size_t bytes = motion_to_html(mf).size();
  RecordProperty("html_bytes_12000_frames", std::to_string(bytes));
  EXPECT_LT(bytes, 3u << 20);
  EXPECT_GT(bytes, 2u << 20);  // ~190 bytes per frame: nothing silently dropped
  const size_t small = motion_to_html(walks(10, 1, 196)).size();
  RecordProperty("html_bytes_10x196_frames", std::to_string(small));
  EXPECT_LT(small, 600u << 10);
}

// --- headless chromium -----------------------------------------------------------------------

struct Image {
  int w = 0, h = 0;
  std::vector<uint8_t> rgb;  // (h, w, 3)
  const uint8_t* at(int x, int y) const { return rgb.data() + (static_cast<size_t>(y) * w + x) * 3; }
};

uint32_t be32(const uint8_t* p) { return (uint32_t(p[0]) << 24) | (uint32_t(p[1]) << 16) | (uint32_t(p[2]) << 8) | p[3]; }

// 8-bit RGB / RGBA, non-interlaced PNG (what chromium writes): chunks, zlib, then the per-row filters.
Image read_png(const std::string& path) {
  const std::string file = slurp(path);
  const auto* d = reinterpret_cast<const uint8_t*>(file.data());
  Image img;
  if (file.size() < 8 || file.compare(0, 8, "\x89PNG\r\n\x1a\n") != 0) {
    ADD_FAILURE() << path << " is not a PNG";
    return img;
  }
  int channels = 0;
  std::string idat;
  for (size_t pos = 8; pos + 12 <= file.size();) {
    const uint32_t len = be32(d + pos);
    const std::string type = file.substr(pos + 4, 4);
    const uint8_t* body = d + pos + 8;
    if (type == "IHDR") {
      img.w = static_cast<int>(be32(body));
      img.h = static_cast<int>(be32(body + 4));
      EXPECT_EQ(body[8], 8) << "bit depth";
      EXPECT_TRUE(body[9] == 2 || body[9] == 6) << "colour type " << int(body[9]);
      EXPECT_EQ(body[12], 0) << "interlaced";
      channels = body[9] == 6 ? 4 : 3;
    } else if (type == "IDAT") {
      idat.append(reinterpret_cast<const char*>(body), len);
    }
    pos += 12 + len;
  }
  const size_t stride = static_cast<size_t>(img.w) * channels;
  std::vector<uint8_t> raw(img.h * (stride + 1));
  uLongf raw_len = raw.size();
  EXPECT_EQ(uncompress(raw.data(), &raw_len, reinterpret_cast<const Bytef*>(idat.data()), idat.size()), Z_OK);
  EXPECT_EQ(raw_len, raw.size());
  std::vector<uint8_t> prev(stride, 0), cur(stride);
  img.rgb.resize(static_cast<size_t>(img.w) * img.h * 3);
  for (int y = 0; y < img.h; ++y) {
    const uint8_t filter = raw[y * (stride + 1)];
    const uint8_t* src = raw.data() + y * (stride + 1) + 1;
    for (size_t i = 0; i < stride; ++i) {
      const int a = i >= size_t(channels) ? cur[i - channels] : 0, b = prev[i];
      const int c = i >= size_t(channels) ? prev[i - channels] : 0;
      int pred = 0;
      switch (filter) {
        case 1: pred = a; break;
        case 2: pred = b; break;
        case 3: pred = (a + b) / 2; break;
        case 4: {
          const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
          pred = pa <= pb && pa <= pc ? a : (pb <= pc ? b : c);
          break;
        }
        default: break;
      }
      cur[i] = static_cast<uint8_t>(src[i] + pred);
    }
    for (int x = 0; x < img.w; ++x)
      for (int k = 0; k < 3; ++k) img.rgb[(static_cast<size_t>(y) * img.w + x) * 3 + k] = cur[x * channels + k];
    std::swap(prev, cur);
  }
  return img;
}

bool have_chromium() { return std::system("command -v chromium > /dev/null 2>&1") == 0; }

class Chromium : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!have_chromium())
      GTEST_SKIP() << "chromium is not installed (Debian: apt-get install -y chromium); skipping the screenshot test";
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() / ("pm_html_" + std::string(info->name()) + "_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (dir_.empty()) return;
    if (const char* keep = std::getenv("PM_SCREENSHOT_DIR")) {
      const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
      std::error_code ec;
      fs::create_directories(keep, ec);
      fs::copy_file(dir_ / "shot.png", fs::path(keep) / (std::string(info->name()) + ".png"),
                    fs::copy_options::overwrite_existing, ec);
      fs::copy_file(dir_ / "page.html", fs::path(keep) / (std::string(info->name()) + ".html"),
                    fs::copy_options::overwrite_existing, ec);
    }
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  // Writes the page, screenshots it at 900x600 with the given URL fragment, decodes the PNG.
  Image shoot(const MotionFile& mf, const std::string& fragment) {
    const fs::path html = dir_ / "page.html", png = dir_ / "shot.png";
    write_html(html.string(), mf);
    const std::string cmd =
        "timeout 120 chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run "
        "--disable-background-networking --disable-component-update --disable-sync --hide-scrollbars "
        "--user-data-dir=" + (dir_ / "profile").string() + " --screenshot=" + png.string() +
        " --window-size=900,600 --virtual-time-budget=2000 'file://" + html.string() + "#" + fragment + "' > " +
        (dir_ / "chromium.log").string() + " 2>&1";
    const int rc = std::system(cmd.c_str());
    EXPECT_EQ(rc, 0) << cmd << "\n" << slurp((dir_ / "chromium.log").string());
    EXPECT_TRUE(fs::exists(png)) << slurp((dir_ / "chromium.log").string());
    if (!fs::exists(png)) return {};
    return read_png(png.string());
  }
  fs::path dir_;
};

// Pixels classified by colour family, for the figure palette (each shaded ±25%).
bool orange(const uint8_t* p) { return p[0] > 150 && p[1] > 60 && p[1] < 190 && p[2] < 130 && p[0] - p[2] > 100; }
bool blue(const uint8_t* p) { return p[2] > 140 && p[0] < 140 && p[2] - p[0] > 70; }
bool purple(const uint8_t* p) { return p[0] > 90 && p[2] > 150 && p[1] < 130 && p[2] - p[1] > 60 && p[0] - p[1] > 30; }
bool red(const uint8_t* p) { return p[0] > 180 && p[1] < 90 && p[2] < 90; }

struct Blob {
  int64_t count = 0;
  double cx = 0, cy = 0;  // centroid, as fractions of the image
};
Blob find(const Image& img, const std::function<bool(const uint8_t*)>& is, int x0 = 0, int x1 = -1) {
  if (x1 < 0) x1 = img.w;
  Blob b;
  for (int y = 0; y < img.h; ++y)
    for (int x = x0; x < x1; ++x)
      if (is(img.at(x, y))) {
        ++b.count;
        b.cx += x;
        b.cy += y;
      }
  if (b.count) b.cx /= b.count * double(img.w), b.cy /= b.count * double(img.h);
  return b;
}

void expect_not_blank(const Image& img) {
  ASSERT_EQ(img.w, 900);
  ASSERT_EQ(img.h, 600);
  std::set<uint32_t> colours;
  int64_t non_white = 0;
  for (int y = 0; y < img.h; ++y)
    for (int x = 0; x < img.w; ++x) {
      const uint8_t* p = img.at(x, y);
      colours.insert((p[0] << 16) | (p[1] << 8) | p[2]);
      non_white += p[0] < 245 || p[1] < 245 || p[2] < 245;
    }
  EXPECT_GT(colours.size(), 30u);
  EXPECT_GT(non_white, int64_t(img.w) * img.h / 4) << "the canvas background should fill most of the page";
}

TEST_F(Chromium, OneFigureIsDrawnInTheMiddleOfItsCell) {
  MotionFile mf = walks(1, 1, 40);
  const Image img = shoot(mf, "paused&frame=10");
  expect_not_blank(img);
  const Blob fig = find(img, orange);
  EXPECT_GT(fig.count, 400) << "no orange stick figure";
  EXPECT_GT(fig.cx, 0.3);
  EXPECT_LT(fig.cx, 0.7);
  EXPECT_GT(fig.cy, 0.2);
  EXPECT_LT(fig.cy, 0.9);
  EXPECT_LT(find(img, purple).count, 20) << "no frame kinds, so no purple";
}

TEST_F(Chromium, SamplesSideBySideAndPersonsInTheirColours) {
  const MotionFile mf = walks(3, 2, 40);
  const Image img = shoot(mf, "paused&frame=12");
  expect_not_blank(img);
  // Three cells in a row: each third holds an orange person 0 and a blue person 1.
  for (int c = 0; c < 3; ++c) {
    const int x0 = c * img.w / 3, x1 = (c + 1) * img.w / 3;
    EXPECT_GT(find(img, orange, x0, x1).count, 150) << "cell " << c;
    EXPECT_GT(find(img, blue, x0, x1).count, 150) << "cell " << c;
  }
}

TEST_F(Chromium, FrameKindsColourTheFigureAndTargetsAreDrawn) {
  MotionFile mf = walks(1, 1, 40);
  mf.frame_kind.assign(40, kFrameInterval);
  for (int t = 0; t < 10; ++t) mf.frame_kind[t] = kFrameHandshake;
  for (int t = 20; t < 30; ++t) mf.frame_kind[t] = kFrameBlend;
  mf.targets = Tensor::full(Shape{1, 40, 1, 3}, NAN);
  for (int t = 0; t < 40; ++t) {  // a path the left wrist should follow, 0.4 m in front
    const float* w = mf.joints.data() + (t * kJoints + kLeftWrist) * 3;
    float* g = mf.targets.data() + t * 3;
    g[0] = w[0], g[1] = w[1] + 0.3f, g[2] = w[2] + 0.4f;
  }
  mf.target_joints = {"left_wrist"};
  const Image img = shoot(mf, "paused&frame=5");
  expect_not_blank(img);
  const Blob fig = find(img, purple);
  EXPECT_GT(fig.count, 400) << "a handshake frame draws the figure purple";
  EXPECT_GT(fig.cx, 0.3);
  EXPECT_LT(fig.cx, 0.7);
  EXPECT_GT(find(img, red).count, 100) << "the target path";
  EXPECT_GT(find(img, orange).count, 20) << "the timeline bar and legend show the interval colour";
}

}  // namespace
}  // namespace pm::data
