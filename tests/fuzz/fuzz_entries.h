// The bodies of the fuzz targets, shared by the libFuzzer binaries (clang, PRIORMDM_FUZZ) and the
// GoogleTest that replays the committed corpus under g++ (tests/data/test_fuzz_corpus.cpp).
// A parser may refuse any input with pm::Error; anything else (a crash, a sanitizer report, an
// abort from a broken round trip) is a finding.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "data/humanml_dataset.h"
#include "data/npy.h"

namespace pm::fuzz {

// parse_npy, then whatever a reader does next: convert to float32, and re-encode and re-parse,
// which must give back the same array.
inline int run_npy(const uint8_t* data, size_t size) {
  try {
    const data::NpyArray a = data::parse_npy(data, size, "fuzz.npy");
    const Tensor t = data::npy_to_tensor(a, "fuzz.npy");
    if (t.numel() != a.shape.numel()) std::abort();
    if (a.type != data::NpyType::f32 && a.type != data::NpyType::f64) (void)data::npy_to_int64(a, "fuzz.npy");
    const std::vector<uint8_t> image = data::encode_npy(a);
    const data::NpyArray b = data::parse_npy(image.data(), image.size(), "re-encoded");
    if (b.type != a.type || b.shape != a.shape || b.bytes != a.bytes) std::abort();
  } catch (const Error&) {
  }
  return 0;
}

// The caption parser, line by line (parse_text_file) and on the whole input as one line.
inline int run_text(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    for (const data::TextLine& line : data::parse_text_file(text, "fuzz.txt"))
      if (line.caption.find('#') != std::string::npos) std::abort();  // fields are split on '#'
  } catch (const Error&) {
  }
  try {
    (void)data::parse_text_line(text, "fuzz.txt");
  } catch (const Error&) {
  }
  return 0;
}

}  // namespace pm::fuzz
