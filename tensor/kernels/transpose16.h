// A 16×16 transpose of 32-bit values in AVX-512 registers, shared by the GEMMs' packing
// (gemm.cpp, gemm_bf16.cpp). Internal to tensor/kernels.
#pragma once

#include <cstdint>

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

namespace pm::kernels {

// Transposes a 16×16 block: dst[t*ldd + r] = src[r*lds + t] for r < rows (rows ≥ rows are read as
// zero), t < 16, storing the first `lanes` values of each dst row. The two transposing packs
// (op(A) = A, op(B) = Bᵀ) and the bf16 GEMM's transposed A (32-bit pairs, moved as floats) use it. Scalar reference:
//   for t < 16: for r < lanes: dst[t*ldd + r] = r < rows ? src[r*lds + t] : 0
// Only with AVX-512 (kFastTranspose); elsewhere the callers run their scalar loops alone.
#if defined(__AVX512F__)
// GCC 12 flags the _mm512_undefined_* inside its own unpack/shuffle intrinsics as uninitialized.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
constexpr bool kFastTranspose = true;
inline void transpose16(const float* src, int64_t lds, int rows, float* dst, int64_t ldd, int lanes) {
  __m512 r[16];
  for (int i = 0; i < 16; ++i) r[i] = i < rows ? _mm512_loadu_ps(src + i * lds) : _mm512_setzero_ps();
  // Interleave pairs of rows, then pairs of pairs (within 128-bit lanes): u[4g + c] holds, for the
  // rows 4g..4g+3, columns c, c+4, c+8, c+12 in its four lanes.
  __m512 t[16], u[16];
  for (int i = 0; i < 8; ++i) {
    t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  for (int g = 0; g < 4; ++g) {
    const __m512d lo0 = _mm512_castps_pd(t[4 * g]), lo1 = _mm512_castps_pd(t[4 * g + 2]);
    const __m512d hi0 = _mm512_castps_pd(t[4 * g + 1]), hi1 = _mm512_castps_pd(t[4 * g + 3]);
    u[4 * g] = _mm512_castpd_ps(_mm512_unpacklo_pd(lo0, lo1));
    u[4 * g + 1] = _mm512_castpd_ps(_mm512_unpackhi_pd(lo0, lo1));
    u[4 * g + 2] = _mm512_castpd_ps(_mm512_unpacklo_pd(hi0, hi1));
    u[4 * g + 3] = _mm512_castpd_ps(_mm512_unpackhi_pd(hi0, hi1));
  }
  // Gather lane l of the four groups into one register per column c + 4l.
  const __mmask16 mask = static_cast<__mmask16>((1u << lanes) - 1);
  for (int c = 0; c < 4; ++c) {
    const __m512 s0 = _mm512_shuffle_f32x4(u[c], u[4 + c], 0x88), s1 = _mm512_shuffle_f32x4(u[c], u[4 + c], 0xdd);
    const __m512 s2 = _mm512_shuffle_f32x4(u[8 + c], u[12 + c], 0x88);
    const __m512 s3 = _mm512_shuffle_f32x4(u[8 + c], u[12 + c], 0xdd);
    _mm512_mask_storeu_ps(dst + c * ldd, mask, _mm512_shuffle_f32x4(s0, s2, 0x88));
    _mm512_mask_storeu_ps(dst + (c + 8) * ldd, mask, _mm512_shuffle_f32x4(s0, s2, 0xdd));
    _mm512_mask_storeu_ps(dst + (c + 4) * ldd, mask, _mm512_shuffle_f32x4(s1, s3, 0x88));
    _mm512_mask_storeu_ps(dst + (c + 12) * ldd, mask, _mm512_shuffle_f32x4(s1, s3, 0xdd));
  }
}
#pragma GCC diagnostic pop
#else
constexpr bool kFastTranspose = false;
inline void transpose16(const float*, int64_t, int, float*, int64_t, int) {}
#endif

}  // namespace pm::kernels
