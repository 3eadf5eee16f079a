// HumanML3D reader (see humanml_dataset.h). Loading follows Text2MotionDatasetV2.__init__ step by
// step: the whole clip's length filter comes first (a filtered clip's captions are never read),
// sub-clips become their own items, and the whole clip is an item only when some caption covers it.
// Where the original silently skipped a clip on any exception, this reader stops with an error
// naming the file, so a damaged dataset cannot quietly shrink.
#include "data/humanml_dataset.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <optional>
#include <set>
#include <sstream>

#include "data/npy.h"
#include "data/skeleton.h"
#include "tensor/check.h"

namespace pm::data {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------
// Seeded draws.

uint64_t uniform_below(Generator& rng, uint64_t n) {
  PM_CHECK(n > 0, "uniform_below: expected n > 0, got 0");
  // 2^64 mod n words at the bottom of the range would make small results more likely; redraw them.
  const uint64_t reject_below = (0 - n) % n;
  for (;;) {
    const uint64_t x = rng.next_u64();
    if (x >= reject_below) return x % n;
  }
}

std::vector<int64_t> shuffled_indices(int64_t n, uint64_t seed, int64_t epoch) {
  PM_CHECK(n >= 0 && epoch >= 0, "shuffled_indices: expected n >= 0 and epoch >= 0, got n = ", n, ", epoch = ", epoch);
  Generator rng(seed);
  // Each draw takes one counter, so 2^40 counters per epoch outlast any dataset by far.
  rng.set_state(seed, static_cast<uint64_t>(epoch) << 40);
  std::vector<int64_t> order(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) order[i] = i;
  for (int64_t i = n - 1; i > 0; --i) {
    const auto j = static_cast<int64_t>(uniform_below(rng, static_cast<uint64_t>(i) + 1));
    std::swap(order[i], order[j]);
  }
  return order;
}

// ---------------------------------------------------------------------------------------------
// Captions.

namespace {

constexpr std::string_view kSpaces = " \t\n\r\v\f";

std::string_view strip(std::string_view s) {
  const size_t b = s.find_first_not_of(kSpaces);
  if (b == std::string_view::npos) return {};
  return s.substr(b, s.find_last_not_of(kSpaces) - b + 1);
}

std::vector<std::string_view> split(std::string_view s, char sep) {
  std::vector<std::string_view> parts;
  for (;;) {
    const size_t at = s.find(sep);
    parts.push_back(s.substr(0, at));
    if (at == std::string_view::npos) return parts;
    s.remove_prefix(at + 1);
  }
}

// A whole decimal integer (digits only); false for anything else or an overflow.
bool parse_int(std::string_view s, int64_t& out) {
  if (s.empty()) return false;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  return ec == std::errc() && end == s.data() + s.size();
}

// A quoted excerpt of user text for an error message, cut so a binary file cannot flood it.
std::string excerpt(std::string_view s) {
  constexpr size_t kMax = 80;
  std::string out = "'";
  for (char c : s.substr(0, kMax)) out += (c >= 32 && c < 127) ? c : '?';
  return out + (s.size() > kMax ? "...'" : "'");
}

// Python's float(): surrounding whitespace, an optional sign, decimal or exponent notation, and
// inf/infinity/nan in any case. (Digit-group underscores are not accepted; HumanML3D has none.)
std::optional<double> parse_python_float(std::string_view s) {
  s = strip(s);
  if (!s.empty() && s[0] == '+') s.remove_prefix(1);
  if (s.empty() || s[0] == '+') return std::nullopt;
  double v = 0.0;
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), v, std::chars_format::general);
  // Out-of-range literals overflow to inf (or underflow to 0) in Python; from_chars reports them.
  if (ec == std::errc::result_out_of_range) {
    const bool negative = s[0] == '-';
    const size_t e = s.find_first_of("eE");
    const bool tiny = e != std::string_view::npos && e + 1 < s.size() && s[e + 1] == '-';
    if (ptr != s.data() + s.size()) return std::nullopt;
    return tiny ? (negative ? -0.0 : 0.0) : (negative ? -1.0 : 1.0) * std::numeric_limits<double>::infinity();
  }
  if (ec != std::errc() || ptr != s.data() + s.size()) return std::nullopt;
  // from_chars accepts "nan(chars)", which Python does not.
  if (std::isnan(v) && s.find('(') != std::string_view::npos) return std::nullopt;
  return v;
}

}  // namespace

TextLine parse_text_line(std::string_view line, const std::string& where) {
  const std::string_view s = strip(line);
  const std::vector<std::string_view> fields = split(s, '#');
  PM_CHECK(fields.size() >= 4, where, ": malformed caption line (expected 'caption#tokens#start#end', got ",
           fields.size(), " field", fields.size() == 1 ? "" : "s", "): ", excerpt(s));
  TextLine t;
  t.caption = std::string(fields[0]);
  for (std::string_view tok : split(fields[1], ' ')) t.tokens.emplace_back(tok);
  const char* names[2] = {"start", "end"};
  double* dst[2] = {&t.start, &t.end};
  for (int k = 0; k < 2; ++k) {
    const std::optional<double> v = parse_python_float(fields[2 + k]);
    PM_CHECK(v.has_value(), where, ": malformed caption line (expected a number of seconds for the ", names[k],
             " time, got ", excerpt(fields[2 + k]), "): ", excerpt(s));
    *dst[k] = std::isnan(*v) ? 0.0 : *v;
  }
  // Ours: a fifth field "transition=a:b c:d" (any other fifth field is ignored, as the original does).
  constexpr std::string_view kTransition = "transition=";
  if (fields.size() >= 5 && strip(fields[4]).substr(0, kTransition.size()) == kTransition)
    for (std::string_view range : split(strip(fields[4]).substr(kTransition.size()), ' ')) {
      if (range.empty()) continue;
      const size_t colon = range.find(':');
      int64_t lo = -1, hi = -1;
      const bool ok = colon != std::string_view::npos && parse_int(range.substr(0, colon), lo) &&
                      parse_int(range.substr(colon + 1), hi) && lo >= 0 && lo < hi;
      PM_CHECK(ok, where, ": malformed caption line (expected transition frames as 'from:to' with 0 <= from < to, got ",
               excerpt(range), "): ", excerpt(s));
      t.transition.emplace_back(lo, hi);
    }
  return t;
}

std::vector<TextLine> parse_text_file(std::string_view contents, const std::string& where) {
  std::vector<TextLine> lines;
  int64_t line_no = 0;
  for (std::string_view line : split(contents, '\n')) {
    ++line_no;
    if (strip(line).empty()) continue;  // a trailing blank line is common and harmless
    lines.push_back(parse_text_line(line, where + ":" + std::to_string(line_no)));
  }
  PM_CHECK(!lines.empty(), where, ": empty caption file (expected at least one 'caption#tokens#start#end' line)");
  return lines;
}

std::string read_text_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  PM_CHECK(in.good(), path, ": cannot open for reading");
  std::ostringstream s;
  s << in.rdbuf();
  PM_CHECK(!in.bad(), path, ": read error");
  return s.str();
}

// ---------------------------------------------------------------------------------------------
// Normalisation helpers.

Tensor read_stat(const std::string& path, bool is_std) {
  PM_CHECK(fs::exists(path), path, ": missing ", is_std ? "Std" : "Mean", " file");
  Tensor t = read_npy_tensor(path);
  PM_CHECK(t.numel() == kFeatures, path, ": expected ", kFeatures, " values, got shape ", t.shape());
  t = t.reshape(Shape{kFeatures});
  const float* v = t.data();
  for (int64_t f = 0; f < kFeatures; ++f) {
    PM_CHECK(std::isfinite(v[f]), path, ": value ", f, " is not finite (", v[f], ")");
    PM_CHECK(!is_std || v[f] > 0.0f, path, ": expected every Std entry > 0, got ", v[f], " at feature ", f,
             " (a constant feature cannot be normalised)");
  }
  return t;
}

void normalize_frames(Tensor& frames, const Tensor& mean, const Tensor& std) {
  const int64_t F = mean.numel();
  PM_CHECK(frames.ndim() == 2 && frames.size(1) == F && std.numel() == F, "normalize_frames: expected (T, ", F,
           ") frames and (", F, ") mean/std, got ", frames.shape(), ", ", mean.shape(), ", ", std.shape());
  float* x = frames.data();
  const float* m = mean.data();
  const float* s = std.data();
  for (int64_t t = 0; t < frames.size(0); ++t)
    for (int64_t f = 0; f < F; ++f) x[t * F + f] = (x[t * F + f] - m[f]) / s[f];
}

std::vector<std::string> pad_tokens(const std::vector<std::string>& tokens, int64_t max_len, int64_t* sent_len) {
  std::vector<std::string> out = {"sos/OTHER"};
  const int64_t n = std::min<int64_t>(static_cast<int64_t>(tokens.size()), max_len);
  out.insert(out.end(), tokens.begin(), tokens.begin() + n);
  out.push_back("eos/OTHER");
  if (sent_len) *sent_len = static_cast<int64_t>(out.size());
  while (static_cast<int64_t>(out.size()) < max_len + 2) out.push_back("unk/OTHER");
  return out;
}

// ---------------------------------------------------------------------------------------------
// The dataset.

namespace {

// Python's slice motion[a:b] on T frames: negative indices count from the end, all clamp to [0, T].
std::pair<int64_t, int64_t> python_slice(int64_t T, int64_t a, int64_t b) {
  auto fix = [T](int64_t i) { return std::clamp<int64_t>(i < 0 ? i + T : i, 0, T); };
  const int64_t lo = fix(a), hi = fix(b);
  return {lo, std::max(lo, hi)};
}

// int(seconds · fps) as Python computes it (double product, truncation); nullopt when Python's
// int() would raise (inf), which made the original skip the sub-clip.
std::optional<int64_t> frame_index(double seconds, int64_t fps) {
  const double v = seconds * static_cast<double>(fps);
  if (!std::isfinite(v)) return std::nullopt;
  // Beyond ±2^62 the slice clamps anyway; bounding first keeps the cast defined.
  constexpr double kBound = 4.6e18;
  return static_cast<int64_t>(std::trunc(std::clamp(v, -kBound, kBound)));
}

}  // namespace

HumanMLDataset::HumanMLDataset(const std::string& root, const std::string& split_name, const HumanMLOptions& opt)
    : opt_(opt) {
  PM_CHECK(opt.min_len >= 1 && opt.max_len > opt.min_len, "HumanMLDataset: expected 1 <= min_len < max_len, got ",
           opt.min_len, " and ", opt.max_len);
  PM_CHECK(opt.unit_length >= 1 && opt.fps >= 1 && opt.max_text_len >= 0,
           "HumanMLDataset: expected unit_length >= 1, fps >= 1, max_text_len >= 0, got ", opt.unit_length, ", ",
           opt.fps, ", ", opt.max_text_len);
  const int64_t longest_crop = (opt.max_len - 1) / opt.unit_length * opt.unit_length;
  PM_CHECK(longest_crop <= opt.max_motion_length, "HumanMLDataset: clips up to ", opt.max_len - 1,
           " frames crop to ", longest_crop, ", expected at most max_motion_length = ", opt.max_motion_length,
           " (lower max_len or raise max_motion_length)");

  const fs::path base(root);
  const std::string split_path = (base / (split_name + ".txt")).string();
  PM_CHECK(fs::is_regular_file(split_path), split_path, ": missing split file (expected one id per line for split '",
           split_name, "')");
  mean_ = read_stat(opt.mean_path.empty() ? (base / "Mean.npy").string() : opt.mean_path, false);
  std_ = read_stat(opt.std_path.empty() ? (base / "Std.npy").string() : opt.std_path, true);

  std::vector<std::string> ids;
  const std::string split_text = read_text_file(split_path);
  for (std::string_view line : split(split_text, '\n'))
    if (!strip(line).empty()) ids.emplace_back(strip(line));
  PM_CHECK(!ids.empty(), split_path, ": empty split file (expected one id per line)");

  static constexpr std::string_view kLetters = "ABCDEFGHIJKLMNOPQRSTUVW";
  Generator letters(opt.seed);
  for (const std::string& id : ids) {
    const std::string motion_path = (base / "new_joint_vecs" / (id + ".npy")).string();
    PM_CHECK(fs::is_regular_file(motion_path), motion_path, ": missing feature file for id '", id, "' of ", split_path);
    Tensor motion = read_npy_tensor(motion_path);
    PM_CHECK(motion.ndim() == 2 && motion.size(1) == kFeatures, motion_path, ": expected features of shape (T, ",
             kFeatures, "), got ", motion.shape());
    const int64_t T = motion.size(0);
    if (T < opt.min_len || T >= opt.max_len) continue;

    const std::string text_path = (base / "texts" / (id + ".txt")).string();
    PM_CHECK(fs::is_regular_file(text_path), text_path, ": missing caption file for id '", id, "'");
    const std::vector<TextLine> lines = parse_text_file(read_text_file(text_path), text_path);

    normalize_frames(motion, mean_, std_);
    const auto clip = static_cast<int64_t>(clips_.size());
    bool used = false;
    Record whole{clip, 0, T, id, {}};
    std::set<std::string> taken;  // sub-clip names of this id (other ids cannot collide)
    for (const TextLine& line : lines) {
      if (line.whole_clip()) {
        whole.texts.push_back(line);
        continue;
      }
      const std::optional<int64_t> a = frame_index(line.start, opt.fps), b = frame_index(line.end, opt.fps);
      if (!a || !b) continue;
      const auto [lo, hi] = python_slice(T, *a, *b);
      if (hi - lo < opt.min_len || hi - lo >= opt.max_len) continue;
      // The original redraws a letter until the name is unused, i.e. a uniform unused letter.
      std::vector<char> free;
      for (char c : kLetters)
        if (!taken.count(std::string(1, c) + "_" + id)) free.push_back(c);
      std::string name = free.empty()
                             ? std::string(1, kLetters[uniform_below(letters, kLetters.size())]) +
                                   std::to_string(taken.size()) + "_" + id  // more than 23 sub-clips
                             : std::string(1, free[uniform_below(letters, free.size())]) + "_" + id;
      taken.insert(name);
      items_.push_back(Record{clip, lo, hi - lo, std::move(name), {line}});
      used = true;
    }
    if (!whole.texts.empty()) {
      items_.push_back(std::move(whole));
      used = true;
    }
    if (used) clips_.push_back(std::move(motion));
  }
  PM_CHECK(!items_.empty(), split_path, ": no clip or sub-clip with a length in [", opt.min_len, ", ", opt.max_len,
           ") frames among ", ids.size(), " ids");
  std::stable_sort(items_.begin(), items_.end(), [](const Record& x, const Record& y) { return x.length < y.length; });
}

const HumanMLDataset::Record& HumanMLDataset::record(int64_t index) const {
  PM_CHECK(index >= 0 && index < size(), "HumanMLDataset: expected an index in [0, ", size(), "), got ", index);
  return items_[static_cast<size_t>(index)];
}

const std::string& HumanMLDataset::name(int64_t index) const { return record(index).name; }
int64_t HumanMLDataset::length(int64_t index) const { return record(index).length; }
const std::vector<TextLine>& HumanMLDataset::texts(int64_t index) const { return record(index).texts; }

HumanMLDataset::Item HumanMLDataset::get(int64_t index, Generator& rng) const {
  const Record& r = record(index);
  const TextLine& text = r.texts[uniform_below(rng, r.texts.size())];
  const int64_t u = opt_.unit_length;
  // np.random.choice(['single', 'single', 'double']), only for unit lengths below 10.
  const bool shorter = u < 10 && uniform_below(rng, 3) == 2;
  int64_t m = (r.length / u - (shorter ? 1 : 0)) * u;
  if (m <= 0) m = r.length / u * u;  // a clip shorter than two units (only with a tiny min_len)
  if (m <= 0) m = r.length;
  const auto offset = static_cast<int64_t>(uniform_below(rng, static_cast<uint64_t>(r.length - m + 1)));

  Item item;
  item.motion = Tensor::zeros(Shape{opt_.max_motion_length, kFeatures});
  const Tensor& clip = clips_[static_cast<size_t>(r.clip)];
  std::memcpy(item.motion.data(), clip.data() + (r.begin + offset) * kFeatures,
              static_cast<size_t>(m * kFeatures) * sizeof(float));
  item.length = m;
  item.transition = Tensor::zeros(Shape{opt_.max_motion_length});
  for (const auto& [lo, hi] : text.transition)
    for (int64_t f = std::max(lo, r.begin + offset); f < std::min(hi, r.begin + offset + m); ++f)
      item.transition.data()[f - r.begin - offset] = 1.0f;
  item.caption = text.caption;
  item.tokens = pad_tokens(text.tokens, opt_.max_text_len, &item.sent_len);
  item.name = r.name;
  return item;
}

HumanMLDataset::Batch HumanMLDataset::sample_batch(std::span<const int64_t> indices, Generator& rng) const {
  std::vector<Item> items;
  items.reserve(indices.size());
  for (int64_t i : indices) items.push_back(get(i, rng));
  return collate(items);
}

HumanMLDataset::Batch collate(const std::vector<HumanMLDataset::Item>& items) {
  PM_CHECK(!items.empty(), "collate: expected at least one item, got none");
  const int64_t B = static_cast<int64_t>(items.size());
  const Shape frame_shape = items[0].motion.shape();
  PM_CHECK(frame_shape.ndim() == 2, "collate: expected items of shape (T, F), got ", frame_shape);
  const int64_t T = frame_shape[0], F = frame_shape[1];
  HumanMLDataset::Batch batch;
  batch.motion = Tensor::empty(Shape{B, T, F});  // (B, T, F)
  batch.mask = Tensor::zeros(Shape{B, T});       // (B, T)
  batch.transition = Tensor::zeros(Shape{B, T});  // (B, T)
  for (int64_t b = 0; b < B; ++b) {
    const HumanMLDataset::Item& it = items[static_cast<size_t>(b)];
    PM_CHECK(it.motion.shape() == frame_shape, "collate: expected every item of shape ", frame_shape, ", got ",
             it.motion.shape(), " for item ", b, " (", it.name, ")");
    PM_CHECK(it.length >= 0 && it.length <= T, "collate: expected a length in [0, ", T, "], got ", it.length,
             " for item ", b);
    std::memcpy(batch.motion.data() + b * T * F, it.motion.data(), static_cast<size_t>(T * F) * sizeof(float));
    std::fill(batch.mask.data() + b * T, batch.mask.data() + b * T + it.length, 1.0f);
    if (it.transition.defined()) {
      PM_CHECK(it.transition.numel() == T, "collate: expected ", T, " transition flags, got ", it.transition.numel(),
               " for item ", b, " (", it.name, ")");
      std::copy_n(it.transition.data(), T, batch.transition.data() + b * T);
    }
    batch.lengths.push_back(it.length);
    batch.texts.push_back(it.caption);
    std::string joined;
    for (size_t k = 0; k < it.tokens.size(); ++k) joined += (k ? "_" : "") + it.tokens[k];
    batch.tokens.push_back(std::move(joined));
    batch.names.push_back(it.name);
  }
  return batch;
}

}  // namespace pm::data
