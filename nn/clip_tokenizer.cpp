// CLIP's tokenizer (see clip_tokenizer.h). Text is handled as UTF-32 code points between the ICU calls.
#include "nn/clip_tokenizer.h"

#include <unicode/locid.h>
#include <unicode/normalizer2.h>
#include <unicode/regex.h>
#include <unicode/uchar.h>
#include <unicode/unistr.h>
#include <unicode/utf8.h>

#include <algorithm>
#include <memory>
#include <mutex>

#include "tensor/check.h"

namespace pm::nn {
namespace {

using Text = std::u32string;

// Valid UTF-8 -> code points; a pm::Error names the first ill-formed byte.
Text decode_utf8(const std::string& s) {
  Text out;
  out.reserve(s.size());
  const auto* p = reinterpret_cast<const uint8_t*>(s.data());
  const int32_t n = static_cast<int32_t>(s.size());
  PM_CHECK(s.size() < static_cast<size_t>(INT32_MAX), "CLIP tokenizer: text too long (", s.size(), " bytes)");
  for (int32_t i = 0; i < n;) {
    const int32_t at = i;
    UChar32 c;
    U8_NEXT(p, i, n, c);
    PM_CHECK(c >= 0, "CLIP tokenizer: the text is not valid UTF-8 (byte ", at, " of ", n, ": 0x", std::hex,
             static_cast<int>(p[at]), ")");
    out.push_back(static_cast<char32_t>(c));
  }
  return out;
}

void append_utf8(std::string& out, char32_t c) {
  uint8_t buf[4];
  int32_t len = 0;
  U8_APPEND_UNSAFE(buf, len, static_cast<UChar32>(c));
  out.append(reinterpret_cast<const char*>(buf), static_cast<size_t>(len));
}

std::string encode_utf8(const Text& t) {
  std::string out;
  out.reserve(t.size());
  for (char32_t c : t) append_utf8(out, c);
  return out;
}

icu::UnicodeString to_icu(const Text& t) {
  return icu::UnicodeString::fromUTF32(reinterpret_cast<const UChar32*>(t.data()), static_cast<int32_t>(t.size()));
}

Text from_icu(const icu::UnicodeString& u) {
  UErrorCode err = U_ZERO_ERROR;
  Text out(static_cast<size_t>(u.countChar32()), U'\0');
  u.toUTF32(reinterpret_cast<UChar32*>(out.data()), static_cast<int32_t>(out.size()), err);
  PM_CHECK(U_SUCCESS(err), "CLIP tokenizer: ICU could not convert text (", u_errorName(err), ")");
  return out;
}

// Python's str.isspace: bidirectional class WS, B or S, or general category Zs.
bool py_isspace(char32_t c) {
  const UCharDirection d = u_charDirection(static_cast<UChar32>(c));
  return d == U_WHITE_SPACE_NEUTRAL || d == U_BLOCK_SEPARATOR || d == U_SEGMENT_SEPARATOR ||
         u_charType(static_cast<UChar32>(c)) == U_SPACE_SEPARATOR;
}

const icu::Normalizer2& normalizer(bool nfkc) {
  UErrorCode err = U_ZERO_ERROR;
  const icu::Normalizer2* n = nfkc ? icu::Normalizer2::getNFKCInstance(err) : icu::Normalizer2::getNFCInstance(err);
  PM_CHECK(U_SUCCESS(err) && n, "CLIP tokenizer: ICU's normaliser is unavailable (", u_errorName(err), ")");
  return *n;
}

Text normalize(const Text& t, bool nfkc) {
  UErrorCode err = U_ZERO_ERROR;
  icu::UnicodeString out = normalizer(nfkc).normalize(to_icu(t), err);
  PM_CHECK(U_SUCCESS(err), "CLIP tokenizer: normalisation failed (", u_errorName(err), ")");
  return from_icu(out);
}

bool is_ascii_alnum(char32_t c) { return (c >= U'0' && c <= U'9') || (c >= U'a' && c <= U'z') || (c >= U'A' && c <= U'Z'); }

// Python's html.unescape on code points (html/__init__.py: _charref and _replace_charref).
Text unescape(const Text& s, const HtmlEntities& e) {
  if (s.find(U'&') == Text::npos) return s;
  Text out;
  size_t i = 0;
  while (i < s.size()) {
    if (s[i] != U'&') {
      out.push_back(s[i++]);
      continue;
    }
    size_t j = i + 1;
    if (j < s.size() && s[j] == U'#') {
      // '#' [0-9]+ ';'?  or  '#' [xX] [0-9a-fA-F]+ ';'?
      size_t k = j + 1;
      const bool hex = k < s.size() && (s[k] == U'x' || s[k] == U'X');
      if (hex) ++k;
      const size_t digits_at = k;
      uint64_t num = 0;
      while (k < s.size()) {
        const char32_t c = s[k];
        int v = -1;
        if (c >= U'0' && c <= U'9') v = static_cast<int>(c - U'0');
        else if (hex && c >= U'a' && c <= U'f') v = static_cast<int>(c - U'a') + 10;
        else if (hex && c >= U'A' && c <= U'F') v = static_cast<int>(c - U'A') + 10;
        if (v < 0) break;
        num = std::min<uint64_t>(num * (hex ? 16 : 10) + static_cast<uint64_t>(v), 0x7fffffffULL);  // saturates
        ++k;
      }
      if (k == digits_at) {  // no digits: not a reference; '&' stays and scanning goes on after it
        out.push_back(s[i++]);
        continue;
      }
      if (k < s.size() && s[k] == U';') ++k;
      const uint32_t cp = static_cast<uint32_t>(num);
      if (auto it = e.invalid_charrefs.find(cp); it != e.invalid_charrefs.end()) {
        const Text r = decode_utf8(it->second);
        out += r;
      } else if ((cp >= 0xD800 && cp <= 0xDFFF) || cp > 0x10FFFF) {
        out.push_back(U'\uFFFD');
      } else if (!std::binary_search(e.invalid_codepoints.begin(), e.invalid_codepoints.end(), cp)) {
        out.push_back(static_cast<char32_t>(cp));
      }
      i = k;
      continue;
    }
    // Named: [^\t\n\f <&#;]{1,32} ';'?
    size_t k = j;
    while (k < s.size() && k - j < 32) {
      const char32_t c = s[k];
      if (c == U'\t' || c == U'\n' || c == U'\f' || c == U' ' || c == U'<' || c == U'&' || c == U'#' || c == U';') break;
      ++k;
    }
    if (k == j) {
      out.push_back(s[i++]);
      continue;
    }
    if (k < s.size() && s[k] == U';') ++k;
    const Text name(s.begin() + static_cast<std::ptrdiff_t>(j), s.begin() + static_cast<std::ptrdiff_t>(k));
    const std::string name8 = encode_utf8(name);
    if (auto it = e.named.find(name8); it != e.named.end()) {
      out += decode_utf8(it->second);
    } else {
      bool found = false;  // the longest prefix (of at least 2 characters) that is a name
      for (size_t x = name.size() - 1; x > 1; --x) {
        if (auto p = e.named.find(encode_utf8(name.substr(0, x))); p != e.named.end()) {
          out += decode_utf8(p->second);
          out += name.substr(x);
          found = true;
          break;
        }
      }
      if (!found) out.push_back(U'&'), out += name;
    }
    i = k;
  }
  return out;
}

// One pass of ftfy.fix_text's default fixes that apply to well-formed text, in ftfy's order (see the header).
Text ftfy_pass(const Text& in, const HtmlEntities& e) {
  // unescape_html="auto": entities of the complete form &[#0-9A-Za-z]{1,24}; are unescaped, per line,
  // until a line containing '<' is met (ftfy then stops for the rest of the text).
  Text t;
  bool html = true;
  for (size_t pos = 0; pos < in.size();) {
    size_t end = in.find(U'\n', pos);
    end = end == Text::npos ? in.size() : end + 1;
    const Text line = in.substr(pos, end - pos);
    pos = end;
    if (html && line.find(U'<') != Text::npos) html = false;
    if (!html) {
      t += line;
      continue;
    }
    for (size_t i = 0; i < line.size();) {
      size_t k = i + 1;
      if (line[i] == U'&') {
        while (k < line.size() && k - i - 1 < 24 && (line[k] == U'#' || is_ascii_alnum(line[k]))) ++k;
        if (k > i + 1 && k < line.size() && line[k] == U';') {
          const Text ref = line.substr(i, k + 1 - i);
          const Text r = unescape(ref, e);
          if (r != ref && r.find(U';') == Text::npos) {
            t += r;
            i = k + 1;
            continue;
          }
        }
        k = i + 1;
      }
      t.push_back(line[i]);
      i = k;
    }
  }
  Text out;
  out.reserve(t.size());
  for (size_t i = 0; i < t.size(); ++i) {  // remove_terminal_escapes: ESC [ [0-9;]* [A-Za-z]
    if (t[i] == 0x1B && i + 1 < t.size() && t[i + 1] == U'[') {
      size_t k = i + 2;
      while (k < t.size() && ((t[k] >= U'0' && t[k] <= U'9') || t[k] == U';')) ++k;
      if (k < t.size() && ((t[k] >= U'a' && t[k] <= U'z') || (t[k] >= U'A' && t[k] <= U'Z'))) {
        i = k;
        continue;
      }
    }
    out.push_back(t[i]);
  }
  t.swap(out);
  out.clear();
  for (char32_t c : t) {
    if (c >= 0x80 && c <= 0x9F) {  // fix_c1_controls: Windows-1252's characters (Python's html table)
      auto it = e.invalid_charrefs.find(static_cast<uint32_t>(c));
      if (it != e.invalid_charrefs.end()) {
        out += decode_utf8(it->second);
        continue;
      }
    }
    if (c == 0xFB05) out += U"\u017Ft";  // fix_latin_ligatures (ftfy keeps the long s of ﬅ)
    else if (c == 0x0132 || c == 0x0133 || c == 0x0149 || (c >= 0x01C4 && c <= 0x01CC) || (c >= 0x01F1 && c <= 0x01F3) ||
             (c >= 0xFB00 && c <= 0xFB06) || c == 0x3000 || (c >= 0xFF01 && c <= 0xFFEF))
      out += normalize(Text(1, c), true);  // ... and fix_character_width: their compatibility forms
    else out.push_back(c);
  }
  t.swap(out);
  out.clear();
  for (char32_t c : t) {
    if (c == 0x02BC || (c >= 0x2018 && c <= 0x201B)) out.push_back(U'\'');  // uncurl_quotes
    else if (c >= 0x201C && c <= 0x201F) out.push_back(U'"');
    else if ((c <= 0x08) || c == 0x0B || (c >= 0x0E && c <= 0x1F) || c == 0x7F || (c >= 0x206A && c <= 0x206F) ||
             c == 0xFEFF || (c >= 0xFFF9 && c <= 0xFFFC))
      continue;  // remove_control_chars
    else out.push_back(c);
  }
  return normalize(out, false);
}

// ftfy repeats its fixes until the text stops changing.
Text ftfy_like(const Text& in, const HtmlEntities& e) {
  Text t = in;
  for (int pass = 0; pass < 16; ++pass) {
    Text next = ftfy_pass(t, e);
    if (next == t) break;
    t.swap(next);
  }
  return t;
}

Text strip(const Text& t) {
  size_t b = 0, e = t.size();
  while (b < e && py_isspace(t[b])) ++b;
  while (e > b && py_isspace(t[e - 1])) --e;
  return t.substr(b, e - b);
}

// bytes_to_unicode: the printable bytes map to themselves, the rest to 256, 257, ... in byte order.
// Returns the bytes in vocabulary order (the order of the original's dict) and each byte's code point.
void byte_symbols(std::vector<uint8_t>& order, char32_t (&cp)[256]) {
  order.clear();
  bool printable[256] = {};
  for (int b = '!'; b <= '~'; ++b) printable[b] = true;
  for (int b = 0xA1; b <= 0xAC; ++b) printable[b] = true;
  for (int b = 0xAE; b <= 0xFF; ++b) printable[b] = true;
  for (int b = 0; b < 256; ++b)
    if (printable[b]) order.push_back(static_cast<uint8_t>(b)), cp[b] = static_cast<char32_t>(b);
  int n = 0;
  for (int b = 0; b < 256; ++b)
    if (!printable[b]) order.push_back(static_cast<uint8_t>(b)), cp[b] = static_cast<char32_t>(256 + n++);
}

const char* const kWordEnd = "</w>";
const char* const kSot = "<|startoftext|>";
const char* const kEot = "<|endoftext|>";

}  // namespace

HtmlEntities HtmlEntities::basic() {
  HtmlEntities e;
  for (const auto& [k, v] : std::vector<std::pair<std::string, std::string>>{
           {"amp", "&"}, {"lt", "<"}, {"gt", ">"}, {"quot", "\""}, {"apos", "'"}}) {
    e.named[k + ";"] = v;
    if (k != "apos") e.named[k] = v;  // the legacy forms without ';' (html5 has none for apos)
  }
  return e;
}

std::string html_unescape(const std::string& text, const HtmlEntities& entities) {
  return encode_utf8(unescape(decode_utf8(text), entities));
}

std::string clip_clean_text(const std::string& text, const HtmlEntities& e) {
  Text t = ftfy_like(decode_utf8(text), e);
  t = strip(unescape(unescape(t, e), e));
  Text w;  // whitespace_clean: runs of whitespace -> ' ', then strip
  for (char32_t c : t) {
    if (py_isspace(c)) {
      if (w.empty() || w.back() != U' ') w.push_back(U' ');
    } else {
      w.push_back(c);
    }
  }
  w = strip(w);
  icu::UnicodeString u = to_icu(w);
  u.toLower(icu::Locale::getRoot());
  return encode_utf8(from_icu(u));
}

ClipTokenizer::ClipTokenizer(const std::vector<std::string>& merges, HtmlEntities entities)
    : entities_(std::move(entities)) {
  std::vector<uint8_t> order;
  char32_t cp[256];
  byte_symbols(order, cp);
  for (size_t i = 0; i < order.size(); ++i) {
    std::string s;
    append_utf8(s, cp[order[i]]);
    vocab_.push_back(s);
    byte_id_[order[i]] = static_cast<int64_t>(i);
    byte_end_id_[order[i]] = static_cast<int64_t>(256 + i);
  }
  for (size_t i = 0; i < order.size(); ++i) vocab_.push_back(vocab_[i] + kWordEnd);
  std::vector<std::pair<std::string, std::string>> parts;
  parts.reserve(merges.size());
  for (size_t r = 0; r < merges.size(); ++r) {
    const std::string& m = merges[r];
    const size_t sp = m.find(' ');
    PM_CHECK(sp != std::string::npos && sp > 0 && sp + 1 < m.size() && m.find(' ', sp + 1) == std::string::npos,
             "CLIP tokenizer: merge ", r + 1, " should be two symbols separated by one space, got '", m, "'");
    parts.emplace_back(m.substr(0, sp), m.substr(sp + 1));
    vocab_.push_back(parts.back().first + parts.back().second);
  }
  vocab_.push_back(kSot);
  vocab_.push_back(kEot);
  for (size_t i = 0; i < vocab_.size(); ++i) ids_[vocab_[i]] = static_cast<int64_t>(i);  // later entries win
  // Ranks over the symbols' ids. A merge whose parts are not vocabulary entries can never apply
  // (every symbol of a word is one), so it gets no rank.
  merged_.assign(merges.size(), -1);
  for (size_t r = 0; r < parts.size(); ++r) {
    auto a = ids_.find(parts[r].first), b = ids_.find(parts[r].second);
    if (a == ids_.end() || b == ids_.end()) continue;
    ranks_[static_cast<uint64_t>(a->second) << 32 | static_cast<uint64_t>(b->second)] = static_cast<int64_t>(r);
    merged_[r] = ids_.at(parts[r].first + parts[r].second);
  }
}

std::vector<int64_t> ClipTokenizer::bpe(const std::string& w) const {
  std::vector<int64_t> word(w.size());
  for (size_t i = 0; i < w.size(); ++i) {
    const auto b = static_cast<uint8_t>(w[i]);
    word[i] = i + 1 == w.size() ? byte_end_id_[b] : byte_id_[b];
  }
  std::vector<int64_t> next;
  while (word.size() > 1) {
    int64_t best = -1;
    uint64_t best_key = 0;
    for (size_t i = 0; i + 1 < word.size(); ++i) {
      const uint64_t key = static_cast<uint64_t>(word[i]) << 32 | static_cast<uint64_t>(word[i + 1]);
      auto it = ranks_.find(key);
      if (it != ranks_.end() && (best < 0 || it->second < best)) best = it->second, best_key = key;
    }
    if (best < 0) break;
    const auto first = static_cast<int64_t>(best_key >> 32), second = static_cast<int64_t>(best_key & 0xffffffffULL);
    next.clear();
    for (size_t i = 0; i < word.size();) {
      if (word[i] == first && i + 1 < word.size() && word[i + 1] == second) {
        next.push_back(merged_[best]);
        i += 2;
      } else {
        next.push_back(word[i++]);
      }
    }
    word.swap(next);
  }
  return word;
}

std::vector<int64_t> ClipTokenizer::encode(const std::string& text) const {
  const std::string clean = clip_clean_text(text, entities_);
  static std::once_flag once;
  static std::unique_ptr<icu::RegexPattern> pattern;
  static std::string pattern_error;
  std::call_once(once, [] {
    UErrorCode err = U_ZERO_ERROR;
    UParseError pe;
    pattern.reset(icu::RegexPattern::compile(
        icu::UnicodeString::fromUTF8(
            R"(<\|startoftext\|>|<\|endoftext\|>|'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+)"),
        UREGEX_CASE_INSENSITIVE, pe, err));
    if (U_FAILURE(err)) pattern_error = u_errorName(err), pattern.reset();
  });
  PM_CHECK(pattern != nullptr, "CLIP tokenizer: ICU could not compile the token pattern (", pattern_error, ")");
  const icu::UnicodeString u = icu::UnicodeString::fromUTF8(clean);
  UErrorCode err = U_ZERO_ERROR;
  std::unique_ptr<icu::RegexMatcher> m(pattern->matcher(u, err));
  PM_CHECK(U_SUCCESS(err), "CLIP tokenizer: ICU matcher failed (", u_errorName(err), ")");
  std::vector<int64_t> ids;
  while (m->find(err) && U_SUCCESS(err)) {
    std::string piece;
    m->group(err).toUTF8String(piece);
    if (piece == kSot) ids.push_back(sot());
    else if (piece == kEot) ids.push_back(eot());
    else for (int64_t id : bpe(piece)) ids.push_back(id);
  }
  PM_CHECK(U_SUCCESS(err), "CLIP tokenizer: ICU matching failed (", u_errorName(err), ")");
  return ids;
}

std::vector<int64_t> ClipTokenizer::tokenize(const std::string& text, int64_t context_length, int64_t pad_to) const {
  PM_CHECK(context_length >= 2, "CLIP tokenizer: context_length must be at least 2 (SOT and EOT), got ", context_length);
  std::vector<int64_t> t{sot()};
  for (int64_t id : encode(text)) t.push_back(id);
  t.push_back(eot());
  if (static_cast<int64_t>(t.size()) > context_length) {  // truncate=True: cut, and EOT last
    t.resize(static_cast<size_t>(context_length));
    t.back() = eot();
  }
  t.resize(static_cast<size_t>(std::max(context_length, pad_to)), 0);
  return t;
}

const std::string& ClipTokenizer::token(int64_t id) const {
  PM_CHECK(id >= 0 && id < vocab_size(), "CLIP tokenizer: token id ", id, " outside [0, ", vocab_size(), ")");
  return vocab_[static_cast<size_t>(id)];
}

std::string ClipTokenizer::decode(const std::vector<int64_t>& ids) const {
  std::vector<uint8_t> order;
  char32_t cp[256];
  byte_symbols(order, cp);
  std::string bytes;
  for (int64_t id : ids) {
    if (id == eot()) break;
    if (id == sot()) continue;
    for (char32_t c : decode_utf8(token(id))) {
      const auto* b = std::find(cp, cp + 256, c);
      bytes.push_back(static_cast<char>(b - cp));
    }
  }
  std::string out;  // "</w>" ends a word
  for (size_t i = 0; i < bytes.size();) {
    if (bytes.compare(i, 4, kWordEnd) == 0) out.push_back(' '), i += 4;
    else out.push_back(bytes[i++]);
  }
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

}  // namespace pm::nn
