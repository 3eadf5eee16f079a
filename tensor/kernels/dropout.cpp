// Dropout kernels (see dropout.h): the recomputed mask applied on 64 values (16 counters) at a
// time with AVX-512, the scalar reference beside it.
#include "tensor/kernels/dropout.h"

#include <array>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include "tensor/parallel.h"
#include "tensor/random.h"

namespace pm::kernels {

namespace {
// Values per chunk, a multiple of 64 (16 counters): a memory-bound product needs ~32k to pay for a thread.
constexpr int64_t kGrain = 32768;

// Values [lo, hi) of the counter block starting at value 4·c (the tail, or where there is no AVX-512).
void apply_scalar(const DropoutMask& m, int64_t c, const float* x, float* y, int64_t lo, int64_t hi) {
  const std::array<uint32_t, 4> w = philox4x32(m.first + static_cast<uint64_t>(c), 0, m.key);
  for (int64_t i = lo; i < hi; ++i) y[i] = x[i] * (philox_unit(w[i - 4 * c]) < m.keep_prob ? m.scale : 0.0f);
}
}  // namespace

void apply_dropout(const DropoutMask& m, const float* x, float* y, int64_t n) {
  const int64_t blocks = n / 64;
  // Blocks of 16 counters are independent: each thread writes its own values of y.
  parallel_for(blocks, kGrain / 64, [&](int64_t lo, int64_t hi) {
    for (int64_t blk = lo; blk < hi; ++blk) {
      const int64_t c0 = 16 * blk, v0 = 64 * blk;
#if defined(__AVX512F__) && defined(__BMI2__)
      uint16_t keep[4];
      philox_keep16(m.first + static_cast<uint64_t>(c0), m.key, m.keep_prob, keep);
      // keep bit 4i + j for word j of counter i: the four words' masks, interleaved.
      uint64_t bits = 0;
      for (int j = 0; j < 4; ++j) bits |= _pdep_u64(keep[j], 0x1111111111111111ull << j);
      const __m512 scale = _mm512_set1_ps(m.scale), zero = _mm512_setzero_ps();
      for (int v = 0; v < 4; ++v) {
        const __m512 xv = _mm512_loadu_ps(x + v0 + 16 * v);
        const __mmask16 k = static_cast<__mmask16>(bits >> (16 * v));
        _mm512_storeu_ps(y + v0 + 16 * v, _mm512_mask_blend_ps(k, _mm512_mul_ps(xv, zero), _mm512_mul_ps(xv, scale)));
      }
#else
      for (int64_t c = c0; c < c0 + 16; ++c) apply_scalar(m, c, x, y, 4 * c, 4 * c + 4);
#endif
    }
  });
  for (int64_t c = 16 * blocks; 4 * c < n; ++c) apply_scalar(m, c, x, y, 4 * c, std::min(n, 4 * c + 4));
}

void apply_dropout_ref(const DropoutMask& m, const float* x, float* y, int64_t n) {
  for (int64_t i = 0; i < n; ++i) {
    const uint32_t w = philox4x32(m.first + static_cast<uint64_t>(i / 4), 0, m.key)[i % 4];
    y[i] = x[i] * (philox_unit(w) < m.keep_prob ? m.scale : 0.0f);
  }
}

}  // namespace pm::kernels
