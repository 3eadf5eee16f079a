// Replays the committed fuzz seed corpus (tests/fuzz/corpus/{npy,text}) through the fuzz targets'
// own entry functions, so the parsers' robustness is checked by every g++ build, not only by the
// clang fuzzing build. Also checks that the corpus says what it should: `valid_*` files parse and
// `bad_*` files are refused with a pm::Error.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "data/humanml_dataset.h"
#include "data/npy.h"
#include "fuzz/fuzz_entries.h"

namespace pm {
namespace {

namespace fs = std::filesystem;

std::vector<fs::path> corpus(const std::string& kind) {
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(fs::path(PM_SOURCE_DIR) / "tests" / "fuzz" / "corpus" / kind))
    if (e.is_regular_file()) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  return files;
}

std::vector<uint8_t> bytes_of(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

bool starts_with(const fs::path& p, const char* prefix) { return p.filename().string().rfind(prefix, 0) == 0; }

TEST(FuzzCorpus, NpyFilesReplayCleanly) {
  const std::vector<fs::path> files = corpus("npy");
  ASSERT_GE(files.size(), 10u);
  for (const fs::path& p : files) {
    SCOPED_TRACE(p.filename().string());
    const std::vector<uint8_t> b = bytes_of(p);
    EXPECT_EQ(fuzz::run_npy(b.data(), b.size()), 0);
    if (starts_with(p, "valid_")) {
      EXPECT_NO_THROW(data::read_npy(p.string()));
    }
    if (starts_with(p, "bad_")) {
      EXPECT_THROW(data::read_npy(p.string()), Error);
    }
  }
}

TEST(FuzzCorpus, TextFilesReplayCleanly) {
  const std::vector<fs::path> files = corpus("text");
  ASSERT_GE(files.size(), 5u);
  for (const fs::path& p : files) {
    SCOPED_TRACE(p.filename().string());
    const std::vector<uint8_t> b = bytes_of(p);
    EXPECT_EQ(fuzz::run_text(b.data(), b.size()), 0);
    const std::string text(b.begin(), b.end());
    if (starts_with(p, "valid_")) {
      EXPECT_NO_THROW(data::parse_text_file(text, p.string()));
    }
    if (starts_with(p, "bad_")) {
      EXPECT_THROW(data::parse_text_file(text, p.string()), Error);
    }
  }
}

}  // namespace
}  // namespace pm
