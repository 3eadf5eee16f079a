// Philox-4x32-10 (Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC'11) and the
// draws built on it. Normals use Box-Muller on pairs of words; each counter gives four values.
#include "tensor/random.h"

#include <cmath>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include "tensor/parallel.h"

namespace pm {

std::array<uint32_t, 4> philox4x32(uint64_t counter_lo, uint64_t counter_hi, uint64_t key) {
  constexpr uint32_t kM0 = 0xD2511F53u, kM1 = 0xCD9E8D57u, kW0 = 0x9E3779B9u, kW1 = 0xBB67AE85u;
  uint32_t c0 = static_cast<uint32_t>(counter_lo), c1 = static_cast<uint32_t>(counter_lo >> 32);
  uint32_t c2 = static_cast<uint32_t>(counter_hi), c3 = static_cast<uint32_t>(counter_hi >> 32);
  uint32_t k0 = static_cast<uint32_t>(key), k1 = static_cast<uint32_t>(key >> 32);
  for (int round = 0; round < 10; ++round) {
    const uint64_t p0 = static_cast<uint64_t>(kM0) * c0, p1 = static_cast<uint64_t>(kM1) * c2;
    const uint32_t n0 = static_cast<uint32_t>(p1 >> 32) ^ c1 ^ k0;
    const uint32_t n2 = static_cast<uint32_t>(p0 >> 32) ^ c3 ^ k1;
    c1 = static_cast<uint32_t>(p1);
    c3 = static_cast<uint32_t>(p0);
    c0 = n0;
    c2 = n2;
    k0 += kW0;
    k1 += kW1;
  }
  return {c0, c1, c2, c3};
}

namespace {
// A uniform float in (0, 1] from 24 random bits (never 0, so log() is safe).
inline float to_unit_open0(uint32_t w) { return (static_cast<float>(w >> 8) + 1.0f) * (1.0f / 16777216.0f); }
// A uniform float in [0, 1).
inline float to_unit(uint32_t w) { return philox_unit(w); }

#if defined(__AVX512F__)
constexpr int64_t kLanes = 16;
// Philox-4x32-10 on 16 consecutive counters (first .. first+15, counter_hi 0) at once: the same
// words as philox4x32, bit for bit (tests/tensor/test_random.cpp). w[j][i] is word j of counter i.
void philox16(uint64_t first, uint64_t key, uint32_t (&w)[4][kLanes]) {
  const __m512i lanes = _mm512_set_epi64(7, 6, 5, 4, 3, 2, 1, 0);
  // The 64-bit counters of lanes 0..7 and 8..15, split into their low and high words.
  const __m512i lo64 = _mm512_add_epi64(_mm512_set1_epi64(static_cast<long long>(first)), lanes);
  const __m512i hi64 = _mm512_add_epi64(lo64, _mm512_set1_epi64(8));
  const __m512i idx_lo = _mm512_set_epi32(30, 28, 26, 24, 22, 20, 18, 16, 14, 12, 10, 8, 6, 4, 2, 0);
  const __m512i idx_hi = _mm512_set_epi32(31, 29, 27, 25, 23, 21, 19, 17, 15, 13, 11, 9, 7, 5, 3, 1);
  __m512i c0 = _mm512_permutex2var_epi32(lo64, idx_lo, hi64), c1 = _mm512_permutex2var_epi32(lo64, idx_hi, hi64);
  __m512i c2 = _mm512_setzero_si512(), c3 = _mm512_setzero_si512();
  uint32_t k0 = static_cast<uint32_t>(key), k1 = static_cast<uint32_t>(key >> 32);
  const __m512i m0 = _mm512_set1_epi32(static_cast<int>(0xD2511F53u)), m1 = _mm512_set1_epi32(static_cast<int>(0xCD9E8D57u));
  // The high 32 bits of a·m per lane: even lanes from one 32×32→64 multiply, odd from another.
  auto mulhi = [](__m512i a, __m512i m) {
    const __m512i even = _mm512_srli_epi64(_mm512_mul_epu32(a, m), 32);
    const __m512i odd = _mm512_mul_epu32(_mm512_srli_epi64(a, 32), m);
    return _mm512_mask_blend_epi32(0xAAAA, even, odd);
  };
  for (int round = 0; round < 10; ++round) {
    const __m512i h0 = mulhi(c0, m0), h1 = mulhi(c2, m1);
    const __m512i n0 = _mm512_xor_si512(_mm512_xor_si512(h1, c1), _mm512_set1_epi32(static_cast<int>(k0)));
    const __m512i n2 = _mm512_xor_si512(_mm512_xor_si512(h0, c3), _mm512_set1_epi32(static_cast<int>(k1)));
    c1 = _mm512_mullo_epi32(c2, m1);
    c3 = _mm512_mullo_epi32(c0, m0);
    c0 = n0;
    c2 = n2;
    k0 += 0x9E3779B9u;
    k1 += 0xBB67AE85u;
  }
  _mm512_storeu_si512(w[0], c0);
  _mm512_storeu_si512(w[1], c1);
  _mm512_storeu_si512(w[2], c2);
  _mm512_storeu_si512(w[3], c3);
}
#endif

}  // namespace

void philox4x32_16(uint64_t first, uint64_t key, uint32_t (&w)[4][16]) {
#if defined(__AVX512F__)
  philox16(first, key, w);
#else
  for (int64_t i = 0; i < 16; ++i) {
    const auto b = philox4x32(first + static_cast<uint64_t>(i), 0, key);
    for (int j = 0; j < 4; ++j) w[j][i] = b[j];
  }
#endif
}

void philox_keep16(uint64_t first, uint64_t key, float keep_prob, uint16_t (&keep)[4]) {
  uint32_t w[4][16];
  philox4x32_16(first, key, w);
#if defined(__AVX512F__)
  // w >> 8 converts to float exactly, so these are philox_unit's comparisons.
  const __m512 p = _mm512_set1_ps(keep_prob), unit = _mm512_set1_ps(1.0f / 16777216.0f);
  for (int j = 0; j < 4; ++j) {
    const __m512 u = _mm512_mul_ps(_mm512_cvtepi32_ps(_mm512_srli_epi32(_mm512_loadu_si512(w[j]), 8)), unit);
    keep[j] = _mm512_cmp_ps_mask(u, p, _CMP_LT_OQ);
  }
#else
  for (int j = 0; j < 4; ++j) {
    keep[j] = 0;
    for (int i = 0; i < 16; ++i) keep[j] |= static_cast<uint16_t>(philox_unit(w[j][i]) < keep_prob) << i;
  }
#endif
}

namespace {
// Calls f(counter_index, words) for each counter covering n values; value i uses word i % 4 of
// counter i / 4. Parallel over counters: each counter's words depend only on its index. With
// AVX-512, 16 counters at a time (the scalar block was 5 % of a training step, for its dropout).
template <class F>
void for_counters(uint64_t first, uint64_t key, int64_t n, F&& f) {
  const int64_t counters = (n + 3) / 4;
  parallel_for(counters, 4096, [&](int64_t lo, int64_t hi) {
    int64_t c = lo;
    uint32_t w[4][16];
    for (; c + 16 <= hi; c += 16) {
      philox4x32_16(first + static_cast<uint64_t>(c), key, w);
      for (int64_t i = 0; i < 16; ++i) f(c + i, std::array<uint32_t, 4>{w[0][i], w[1][i], w[2][i], w[3][i]});
    }
    for (; c < hi; ++c) f(c, philox4x32(first + static_cast<uint64_t>(c), 0, key));
  });
}
}  // namespace

uint64_t Generator::take(int64_t n) {
  const uint64_t first = offset_;
  offset_ += static_cast<uint64_t>((n + 3) / 4);
  return first;
}

void Generator::normal(float* out, int64_t n) {
  for_counters(take(n), seed_, n, [&](int64_t c, std::array<uint32_t, 4> w) {
    float v[4];
    for (int pair = 0; pair < 2; ++pair) {
      const float r = std::sqrt(-2.0f * std::log(to_unit_open0(w[2 * pair])));
      const float theta = 6.28318530717958647692f * to_unit(w[2 * pair + 1]);
      v[2 * pair] = r * std::cos(theta);
      v[2 * pair + 1] = r * std::sin(theta);
    }
    for (int j = 0; j < 4 && 4 * c + j < n; ++j) out[4 * c + j] = v[j];
  });
}

void Generator::uniform(float* out, int64_t n) {
  for_counters(take(n), seed_, n, [&](int64_t c, std::array<uint32_t, 4> w) {
    for (int j = 0; j < 4 && 4 * c + j < n; ++j) out[4 * c + j] = to_unit(w[j]);
  });
}

void Generator::bernoulli(float* out, int64_t n, float keep_prob) {
  const uint64_t first = take(n), key = seed_;
  const int64_t blocks = n / 64;
  // 16 counters (64 values) at a time where whole, 256 blocks (16k values) a chunk at least;
  // each thread writes its own values.
  parallel_for(blocks, 256, [&](int64_t lo, int64_t hi) {
    for (int64_t blk = lo; blk < hi; ++blk) {
      uint16_t keep[4];
      philox_keep16(first + static_cast<uint64_t>(16 * blk), key, keep_prob, keep);
      float* o = out + 64 * blk;
      for (int i = 0; i < 16; ++i)
        for (int j = 0; j < 4; ++j) o[4 * i + j] = (keep[j] >> i) & 1 ? 1.0f : 0.0f;
    }
  });
  for (int64_t c = 16 * blocks; 4 * c < n; ++c) {
    const auto w = philox4x32(first + static_cast<uint64_t>(c), 0, key);
    for (int j = 0; j < 4 && 4 * c + j < n; ++j) out[4 * c + j] = to_unit(w[j]) < keep_prob ? 1.0f : 0.0f;
  }
}

uint64_t Generator::next_u64() {
  const auto w = philox4x32(take(4), 0, seed_);
  return (static_cast<uint64_t>(w[0]) << 32) | w[1];
}

}  // namespace pm
