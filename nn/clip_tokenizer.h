// CLIP's tokenizer (OpenAI's simple_tokenizer.py, as clip.tokenize uses it): text clean-up, the
// word-splitting regex, byte-level BPE over a merges list, SOT/EOT and truncation. Unicode is
// ICU's (letters, numbers, case mapping, normalisation); no Unicode tables are written here.
// Not here: the text tower (clip.h), or reading files (clip.h's load_clip brings the merges).
//
// Clean-up, in the original's order:
//   1. ftfy.fix_text. ftfy is Python-only; we apply the fixes it makes to well-formed UTF-8 text
//      with its default settings, in its order and repeated until nothing changes: complete HTML
//      entities (&name; &#n;) unescaped until a line containing '<' (unescape_html="auto"), ANSI
//      terminal escapes removed, C1 controls U+0080..U+009F read as Windows-1252 (the table comes
//      with the converter's HTML tables), Latin ligatures and full-width forms replaced by their
//      compatibility forms (NFKC of those characters only), curly quotes straightened, the control
//      characters ftfy removes removed, then NFC. Not done: ftfy's mojibake repair (text that was
//      decoded with the wrong codec) and its upper-case entity names (&EACUTE;); such text
//      tokenizes as it is.
//   2. html.unescape twice (Python's algorithm: numeric references with the HTML5 replacements
//      for invalid ones, named references by the longest matching name). The entity tables come
//      from Python's html module through the converter (HtmlEntities); without them only the
//      numeric references and &amp; &lt; &gt; &quot; &apos; are known.
//   3. strip; whitespace runs collapsed to one space (Python's str.isspace set); lower case (full
//      Unicode case mapping, as str.lower).
// Then each regex match <|startoftext|> | <|endoftext|> | 's|'t|'re|'ve|'m|'ll|'d | \p{L}+ |
// \p{N} | [^\s\p{L}\p{N}]+ (case-insensitive) is mapped byte by byte through bytes_to_unicode
// and split into BPE tokens; the two special strings become SOT and EOT themselves.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <unordered_map>
#include <vector>

namespace pm::nn {

// Python's html module tables (html.entities.html5, html._invalid_charrefs,
// html._invalid_codepoints). Strings are UTF-8.
struct HtmlEntities {
  std::map<std::string, std::string> named;        // "amp;" -> "&", "amp" -> "&", ... (html5)
  std::map<uint32_t, std::string> invalid_charrefs;  // 0x80 -> "€", ...
  std::vector<uint32_t> invalid_codepoints;          // sorted
  // The five XML entities and nothing else (for tokenizers made without the converter's tables).
  static HtmlEntities basic();
};

// Python's html.unescape over UTF-8 text.
std::string html_unescape(const std::string& text, const HtmlEntities& entities);

// Steps 1 to 3 above. Throws a pm::Error naming the byte offset when `text` is not valid UTF-8.
std::string clip_clean_text(const std::string& text, const HtmlEntities& entities);

class ClipTokenizer {
 public:
  // `merges`: the BPE merges in rank order, each "first second" (the lines of
  // bpe_simple_vocab_16e6.txt after its header line; CLIP uses the first 48,894). The vocabulary
  // is CLIP's: the 256 byte symbols, the same with "</w>", one entry per merge, then
  // <|startoftext|> and <|endoftext|> (49,408 entries for CLIP). Throws naming the merge for one
  // that is not two symbols separated by one space.
  explicit ClipTokenizer(const std::vector<std::string>& merges, HtmlEntities entities = HtmlEntities::basic());

  // The BPE token ids of `text` after clean-up (no SOT/EOT).
  std::vector<int64_t> encode(const std::string& text) const;
  // clip.tokenize(text, context_length, truncate=True): [SOT, tokens..., EOT] cut to
  // context_length with EOT last, zero-padded to max(pad_to, context_length).
  std::vector<int64_t> tokenize(const std::string& text, int64_t context_length = 77, int64_t pad_to = 0) const;
  // The vocabulary entry of an id (byte symbols as bytes_to_unicode shows them; "</w>" kept).
  const std::string& token(int64_t id) const;
  // The text of ids, as simple_tokenizer's decode ("</w>" read as a space), with SOT left out and
  // reading stopped at the first EOT (what follows is padding).
  std::string decode(const std::vector<int64_t>& ids) const;

  int64_t vocab_size() const { return static_cast<int64_t>(vocab_.size()); }
  int64_t sot() const { return vocab_size() - 2; }
  int64_t eot() const { return vocab_size() - 1; }
  const HtmlEntities& entities() const { return entities_; }

 private:
  std::vector<int64_t> bpe(const std::string& word_bytes) const;

  std::vector<std::string> vocab_;                  // id -> entry (UTF-8)
  std::unordered_map<std::string, int64_t> ids_;     // entry -> id (the last one, as a Python dict)
  std::unordered_map<uint64_t, int64_t> ranks_;      // (first id << 32 | second id) -> merge rank
  std::vector<int64_t> merged_;                      // rank -> id of the merged entry
  int64_t byte_id_[256], byte_end_id_[256];          // a byte's symbol, and the same with "</w>"
  HtmlEntities entities_;
};

}  // namespace pm::nn
