// CLIP's tokenizer on a small merges list, with token sequences worked out by hand below (the ids
// follow from bytes_to_unicode's order, so each expected id is derived in a comment), the clean-up
// steps (ftfy's fixes, html.unescape, whitespace, lower case) and clip.tokenize's truncation.
#include <gtest/gtest.h>

#include "nn/clip_tokenizer.h"
#include "tensor/check.h"

namespace pm {
namespace {

// Byte symbol ids: the printable bytes come first in byte order ('!'..'~' are 0..93, 0xA1..0xAC
// are 94..105, 0xAE..0xFF are 106..187), then the other bytes in byte order (0..32 are
// 188..220, 127..160 are 221..254, 0xAD is 255); +256 for the same symbol with "</w>".
constexpr int64_t ascii(char c) { return c - '!'; }
constexpr int64_t end(char c) { return 256 + ascii(c); }

// Ranks: 0 "h e", 1 "l l", 2 "l o</w>", 3 "he ll", 4 "hell o</w>", 5 "w o", 6 "r l", 7 "d</w> x"
// (its first part ends a word, so it can never apply), 8 "Ã ©</w>" (é as UTF-8 is C3 A9, whose
// symbols are Ã and ©). Entry ids 512 + rank; SOT 521, EOT 522.
nn::ClipTokenizer small() {
  return nn::ClipTokenizer({"h e", "l l", "l o</w>", "he ll", "hell o</w>", "w o", "r l", "d</w> x", "\u00c3 \u00a9</w>"});
}
constexpr int64_t kHello = 516, kWo = 517, kRl = 518, kEAcute = 520, kSot = 521, kEot = 522;

TEST(ClipTokenizer, VocabularyLayout) {
  const auto t = small();
  EXPECT_EQ(t.vocab_size(), 523);
  EXPECT_EQ(t.sot(), kSot);
  EXPECT_EQ(t.eot(), kEot);
  EXPECT_EQ(t.token(0), "!");
  EXPECT_EQ(t.token(ascii('a')), "a");
  EXPECT_EQ(t.token(220), "\u0120");  // the space byte (0x20) is the 33rd non-printable: 256 + 32
  EXPECT_EQ(t.token(end('o')), "o</w>");
  EXPECT_EQ(t.token(kHello), "hello</w>");
  EXPECT_EQ(t.token(kSot), "<|startoftext|>");
  EXPECT_THROW(t.token(523), Error);
  EXPECT_THROW(nn::ClipTokenizer({"h e", "hel"}), Error);  // not two symbols
  EXPECT_THROW(nn::ClipTokenizer({"h  e"}), Error);
}

TEST(ClipTokenizer, MergesByRankNotPosition) {
  const auto t = small();
  // hello: h e l l o</w> -> (h,e) rank 0 -> (l,l) 1 -> (he,ll) 3 -> (hell,o</w>) 4. "l o</w>" (2)
  // never applies: once ll is formed there is no l before o</w>.
  EXPECT_EQ(t.encode("hello"), (std::vector<int64_t>{kHello}));
  // world: (w,o) 5, then (r,l) 6; d</w> stays.
  EXPECT_EQ(t.encode("world"), (std::vector<int64_t>{kWo, kRl, end('d')}));
  EXPECT_EQ(t.encode("lo"), (std::vector<int64_t>{514}));
  // llo: (l,l) 1 beats (l,o</w>) 2, then nothing merges ll with o</w>.
  EXPECT_EQ(t.encode("llo"), (std::vector<int64_t>{513, end('o')}));
  // lll: every non-overlapping (l,l) from the left in one pass.
  EXPECT_EQ(t.encode("lll"), (std::vector<int64_t>{513, end('l')}));
  EXPECT_EQ(t.encode("a"), (std::vector<int64_t>{end('a')}));  // one symbol: it ends its word
}

TEST(ClipTokenizer, HandCheckedSentences) {
  const auto t = small();
  // Cleaned to "hello, world!"; the regex gives hello | , | world | ! (punctuation runs are words).
  EXPECT_EQ(t.encode("  Hello,   WORLD!  "),
            (std::vector<int64_t>{kHello, end(','), kWo, kRl, end('d'), end('!')}));
  // Contractions split off: it | 's.
  EXPECT_EQ(t.encode("it's"), (std::vector<int64_t>{ascii('i'), end('t'), ascii('\''), end('s')}));
  // ftfy straightens the curly apostrophe first.
  EXPECT_EQ(t.encode("it\u2019s"), t.encode("it's"));
  // Numbers are single digits.
  EXPECT_EQ(t.encode("42"), (std::vector<int64_t>{end('4'), end('2')}));
  // "?!" is one punctuation run: ? then !</w>.
  EXPECT_EQ(t.encode("?!"), (std::vector<int64_t>{ascii('?'), end('!')}));
  // The special strings are their tokens.
  EXPECT_EQ(t.encode("hello <|endoftext|>"), (std::vector<int64_t>{kHello, kEot}));
}

TEST(ClipTokenizer, NonAsciiText) {
  const auto t = small();
  // café: c a f, then é = C3 A9 -> Ã ©</w>, merged by rank 8. É lower-cases to é (ICU).
  const std::vector<int64_t> cafe{ascii('c'), ascii('a'), ascii('f'), kEAcute};
  EXPECT_EQ(t.encode("café"), cafe);
  EXPECT_EQ(t.encode("CAFÉ"), cafe);
  // NFC: e + U+0301 (combining acute) composes to é.
  EXPECT_EQ(t.encode("cafe\u0301"), cafe);
  // 日本 is one \p{L}+ word, six bytes E6 97 A5 E6 9C AC: E6 is printable (106 + 0x38 = 162),
  // 0x97 is not (221 + 0x97 - 127 = 245), A5 is 94 + 4 = 98, 9C is 221 + 29 = 250, AC ends the word
  // (94 + 11 + 256 = 361).
  EXPECT_EQ(t.encode("日本"), (std::vector<int64_t>{162, 245, 98, 162, 250, 361}));
  // No-break space is whitespace (str.isspace): it separates words like a space.
  EXPECT_EQ(t.encode("hello\u00a0world"), t.encode("hello world"));
  // Full-width letters and the fi ligature become ASCII (ftfy's width and ligature fixes).
  EXPECT_EQ(t.encode("\uff28\uff25\uff2c\uff2c\uff2f"), (std::vector<int64_t>{kHello}));
  EXPECT_EQ(nn::clip_clean_text("\ufb01ne", nn::HtmlEntities::basic()), "fine");
  EXPECT_THROW(t.encode("bad \xff byte"), Error);
  try {
    t.encode("ok\xc3");
    FAIL() << "truncated UTF-8 accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("byte 2"), std::string::npos) << e.what();
  }
}

TEST(ClipTokenizer, CleanUpMatchesPython) {
  const auto e = nn::HtmlEntities::basic();
  // str.lower's full case mapping: final sigma, and İ -> i + combining dot (U+0307).
  EXPECT_EQ(nn::clip_clean_text("ΟΔΟΣ", e), "οδος");
  EXPECT_EQ(nn::clip_clean_text("İ", e), "i\u0307");
  EXPECT_EQ(nn::clip_clean_text("\tA\n\n b\u3000c ", e), "a b c");  // U+3000 -> ' ' (width), then collapsed
  EXPECT_EQ(nn::clip_clean_text("rock &amp; roll", e), "rock & roll");
  // Python unescapes twice (and ftfy once more on a line without '<'): &amp;amp;amp; -> &.
  EXPECT_EQ(nn::clip_clean_text("&amp;amp;amp;", e), "&");
  // With a '<' on the line ftfy leaves entities alone, so two unescapes remain.
  EXPECT_EQ(nn::clip_clean_text("<&amp;amp;amp;", e), "<&amp;");
  EXPECT_EQ(nn::clip_clean_text("\x1b[31mred\x1b[0m", e), "red");  // terminal escapes removed
  // ftfy repeats until nothing changes: ŉ -> ʼn (ligature) -> 'n (quote); &amp;#x2019; -> &#x2019; -> ’ -> '.
  EXPECT_EQ(nn::clip_clean_text("\u0149", e), "'n");
  EXPECT_EQ(nn::clip_clean_text("&amp;#x2019;", e), "'");
  EXPECT_EQ(nn::clip_clean_text("a\u200b\ufeffb\x07", e), "a\u200bb");  // BOM and BEL removed; ZWSP is not ftfy's
  EXPECT_EQ(nn::clip_clean_text("\U0001F3F4\U000E0067\U000E007F", e), "\U0001F3F4\U000E0067\U000E007F");  // flag tags kept
  nn::HtmlEntities cp1252 = e;  // C1 controls read as Windows-1252 with the converter's table
  cp1252.invalid_charrefs[0x85] = "\u2026";
  cp1252.invalid_charrefs[0x81] = "\u0081";
  EXPECT_EQ(nn::clip_clean_text("wait\u0085", cp1252), "wait\u2026");
  EXPECT_EQ(nn::clip_clean_text("x\u0081", cp1252), "x\u0081");  // undefined in Windows-1252: kept
}

TEST(ClipTokenizer, HtmlUnescapeIsPythons) {
  nn::HtmlEntities e = nn::HtmlEntities::basic();
  e.invalid_charrefs[0x80] = "\u20ac";
  e.invalid_codepoints = {0x1, 0xb};
  EXPECT_EQ(nn::html_unescape("&#39;&#x41;&#X42;&#67", e), "'ABC");
  EXPECT_EQ(nn::html_unescape("&#128;", e), "\u20ac");          // invalid charref: cp1252's euro
  EXPECT_EQ(nn::html_unescape("&#xD800;&#1114112;", e), "\ufffd\ufffd");  // surrogate, beyond U+10FFFF
  EXPECT_EQ(nn::html_unescape("a&#11;b", e), "ab");               // an invalid code point is dropped
  EXPECT_EQ(nn::html_unescape("&ampx &zzz; & b &#; &", e), "&x &zzz; & b &#; &");  // longest name prefix
  EXPECT_EQ(nn::html_unescape("&lt;&gt;&quot;&apos;", e), "<>\"'");
}

TEST(ClipTokenizer, TokenizeTruncatesWithEotLast) {
  const auto t = small();
  const std::vector<int64_t> body{kSot, kHello, kWo, kRl, end('d'), kEot};
  auto ids = t.tokenize("hello world", 22, 77);
  ASSERT_EQ(ids.size(), 77u);
  EXPECT_EQ(std::vector<int64_t>(ids.begin(), ids.begin() + 6), body);
  for (size_t i = 6; i < ids.size(); ++i) ASSERT_EQ(ids[i], 0) << i;
  EXPECT_EQ(t.tokenize("hello world", 4), (std::vector<int64_t>{kSot, kHello, kWo, kEot}));
  EXPECT_EQ(t.tokenize("hello world", 6), body);  // fits exactly: nothing replaced
  EXPECT_EQ(t.tokenize("", 3), (std::vector<int64_t>{kSot, kEot, 0}));
  EXPECT_THROW(t.tokenize("x", 1), Error);
  EXPECT_EQ(t.decode(ids), "hello world");
  EXPECT_EQ(t.decode(t.tokenize("Café, 日本!", 77)), "café , 日本 !");  // "</w>" reads as a space, as CLIP's decode
}

}  // namespace
}  // namespace pm
