// BVH reader and forward kinematics (bvh.h).
#include "data/bvh.h"

#include <cctype>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <numbers>
#include <sstream>

#include "tensor/check.h"

namespace pm::data {

namespace {

// Whitespace tokens with their line numbers, so errors can point into the file.
class Tokens {
 public:
  Tokens(const std::string& text, std::string name) : name_(std::move(name)) {
    int line = 1;
    size_t i = 0;
    while (i < text.size()) {
      if (text[i] == '\n') ++line;
      if (std::isspace(static_cast<unsigned char>(text[i]))) {
        ++i;
        continue;
      }
      size_t j = i;
      while (j < text.size() && !std::isspace(static_cast<unsigned char>(text[j]))) ++j;
      toks_.push_back({text.substr(i, j - i), line});
      i = j;
    }
  }
  bool done() const { return pos_ >= toks_.size(); }
  const std::string& peek() const {
    static const std::string eof = "<end of file>";
    return done() ? eof : toks_[pos_].text;
  }
  std::string next(const char* expected_what) {
    PM_CHECK(!done(), name_, ": expected ", expected_what, ", got the end of the file");
    return toks_[pos_++].text;
  }
  void expect(const std::string& word) {
    const std::string got = peek();
    PM_CHECK(got == word, where(), "expected \"", word, "\", got \"", got, "\"");
    ++pos_;
  }
  double number(const char* what) {
    const std::string where_now = where();
    const std::string tok = next(what);
    char* end = nullptr;
    const double v = std::strtod(tok.c_str(), &end);
    PM_CHECK(end != tok.c_str() && *end == '\0', where_now, "expected a number (", what, "), got \"", tok, "\"");
    return v;
  }
  std::string where() const {
    const int line = done() ? (toks_.empty() ? 1 : toks_.back().line) : toks_[pos_].line;
    return name_ + ": line " + std::to_string(line) + ": ";
  }

 private:
  struct Tok {
    std::string text;
    int line;
  };
  std::vector<Tok> toks_;
  size_t pos_ = 0;
  std::string name_;
};

bool known_channel(const std::string& c) {
  return c == "Xposition" || c == "Yposition" || c == "Zposition" || c == "Xrotation" || c == "Yrotation" ||
         c == "Zrotation";
}

// Reads "{ OFFSET ... CHANNELS ... (JOINT ... | End Site {...})* }" for the joint just named.
void parse_joint(Tokens& tk, Bvh& bvh, int parent, std::string name) {
  const int me = static_cast<int>(bvh.joints.size());
  bvh.joints.push_back({});
  bvh.joints[me].name = std::move(name);
  bvh.joints[me].parent = parent;
  tk.expect("{");
  tk.expect("OFFSET");
  for (int k = 0; k < 3; ++k) bvh.joints[me].offset[k] = tk.number("OFFSET component");
  tk.expect("CHANNELS");
  const double n = tk.number("channel count");
  PM_CHECK(n >= 0 && n <= 6 && n == std::floor(n), tk.where(), "expected 0 to 6 channels, got ", n);
  bvh.joints[me].first_channel = bvh.channels;
  for (int k = 0; k < static_cast<int>(n); ++k) {
    const std::string where = tk.where();
    std::string c = tk.next("a channel name");
    PM_CHECK(known_channel(c), where, "expected a channel name (Xposition ... Zrotation), got \"", c, "\"");
    bvh.joints[me].channels.push_back(std::move(c));
  }
  bvh.channels += static_cast<int>(n);
  while (tk.peek() != "}") {
    const std::string where = tk.where();
    const std::string word = tk.next("JOINT, End Site or }");
    if (word == "JOINT") {
      parse_joint(tk, bvh, me, tk.next("a joint name"));
    } else if (word == "End") {
      tk.expect("Site");
      tk.expect("{");
      tk.expect("OFFSET");
      bvh.joints[me].has_end_site = true;
      for (int k = 0; k < 3; ++k) bvh.joints[me].end_offset[k] = tk.number("End Site OFFSET component");
      tk.expect("}");
    } else {
      PM_CHECK(false, where, "expected JOINT, End Site or }, got \"", word, "\"");
    }
  }
  tk.expect("}");
}

using Mat3 = std::array<std::array<double, 3>, 3>;

Mat3 mul(const Mat3& a, const Mat3& b) {
  Mat3 r{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
  return r;
}

Mat3 axis_rotation(char axis, double degrees) {
  const double a = degrees * std::numbers::pi / 180.0, c = std::cos(a), s = std::sin(a);
  switch (axis) {
    case 'X': return {{{1, 0, 0}, {0, c, -s}, {0, s, c}}};
    case 'Y': return {{{c, 0, s}, {0, 1, 0}, {-s, 0, c}}};
    default: return {{{c, -s, 0}, {s, c, 0}, {0, 0, 1}}};
  }
}

}  // namespace

Bvh parse_bvh(const std::string& text, const std::string& name) {
  Tokens tk(text, name);
  Bvh bvh;
  tk.expect("HIERARCHY");
  tk.expect("ROOT");
  parse_joint(tk, bvh, -1, tk.next("the root's name"));
  tk.expect("MOTION");
  tk.expect("Frames:");
  const double frames = tk.number("frame count");
  PM_CHECK(frames >= 0 && frames == std::floor(frames), tk.where(), "expected a whole frame count, got ", frames);
  bvh.frames = static_cast<int64_t>(frames);
  tk.expect("Frame");
  tk.expect("Time:");
  bvh.frame_time = tk.number("frame time");
  bvh.motion.resize(static_cast<size_t>(bvh.frames) * bvh.channels);
  for (auto& v : bvh.motion) v = tk.number("a motion value");
  PM_CHECK(tk.done(), tk.where(), "expected the end of the file after ", bvh.frames, " frames of ", bvh.channels,
           " values, got more (\"", tk.peek(), "\")");
  return bvh;
}

Bvh read_bvh(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  PM_CHECK(in.good(), path, ": cannot open for reading");
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse_bvh(ss.str(), path);
}

Tensor bvh_positions(const Bvh& bvh) {
  const auto J = static_cast<int64_t>(bvh.joints.size());
  Tensor out = Tensor::empty(Shape{bvh.frames, J, 3});
  std::vector<Mat3> rot(J);
  std::vector<std::array<double, 3>> pos(J);
  for (int64_t f = 0; f < bvh.frames; ++f) {
    const double* row = bvh.motion.data() + f * bvh.channels;
    for (int64_t j = 0; j < J; ++j) {
      const BvhJoint& b = bvh.joints[j];
      std::array<double, 3> local = b.offset;
      Mat3 r = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
      for (size_t c = 0; c < b.channels.size(); ++c) {
        const std::string& ch = b.channels[c];
        const double v = row[b.first_channel + c];
        if (ch[1] == 'p') local[ch[0] - 'X'] += v;  // "Xposition"
        else r = mul(r, axis_rotation(ch[0], v));
      }
      if (b.parent < 0) {
        rot[j] = r;
        pos[j] = local;
      } else {
        const Mat3& pr = rot[b.parent];
        for (int i = 0; i < 3; ++i)
          pos[j][i] = pos[b.parent][i] + pr[i][0] * local[0] + pr[i][1] * local[1] + pr[i][2] * local[2];
        rot[j] = mul(pr, r);
      }
      float* o = out.data() + (f * J + j) * 3;
      for (int i = 0; i < 3; ++i) o[i] = static_cast<float>(pos[j][i]);
    }
  }
  return out;
}

}  // namespace pm::data
