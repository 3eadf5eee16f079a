// The one SIMD vocabulary of priormdm: xsimd's batch of floats for the compile target
// (AVX-512 with PRIORMDM_NATIVE on this machine), plus the few helpers kernels share.
// Kernels are written once against `fvec`; the scalar references (*_ref) sit beside them.
#pragma once

#include <cstdint>
#include <cstring>

#include <xsimd/xsimd.hpp>

namespace pm::simd {

using fvec = xsimd::batch<float>;
constexpr int64_t kWidth = static_cast<int64_t>(fvec::size);

inline fvec load(const float* p) { return fvec::load_unaligned(p); }
inline void store(float* p, const fvec& v) { v.store_unaligned(p); }
inline float reduce_add(const fvec& v) { return xsimd::hadd(v); }
inline float reduce_max(const fvec& v) {
  alignas(64) float tmp[kWidth];
  v.store_aligned(tmp);
  float m = tmp[0];
  for (int64_t i = 1; i < kWidth; ++i) m = tmp[i] > m ? tmp[i] : m;
  return m;
}

// a·b + c with one rounding wherever the target has FMA. xsimd 8.1 has no AVX-512 fma: its generic
// `x*y + z` becomes one instruction only if the compiler contracts it, which it does at -O3 but not
// under the sanitizers, so kernel bits (and their scalar shadows' match) would depend on flags.
template <class V>
inline V fma(const V& a, const V& b, const V& c) {
#if defined(__AVX512F__)
  if constexpr (V::size == 16) return _mm512_fmadd_ps(a, b, c);
#endif
#if defined(__FMA__)
  if constexpr (V::size == 8) return _mm256_fmadd_ps(a, b, c);
  if constexpr (V::size == 4) return _mm_fmadd_ps(a, b, c);
#endif
  return xsimd::fma(a, b, c);
}

// A partial vector for the tail of a row: n < kWidth values, the rest filled with `fill`.
inline fvec load_partial(const float* p, int64_t n, float fill = 0.0f) {
  alignas(64) float tmp[kWidth];
  for (int64_t i = 0; i < kWidth; ++i) tmp[i] = i < n ? p[i] : fill;
  return fvec::load_aligned(tmp);
}
inline void store_partial(float* p, const fvec& v, int64_t n) {
  alignas(64) float tmp[kWidth];
  v.store_aligned(tmp);
  std::memcpy(p, tmp, static_cast<size_t>(n) * sizeof(float));
}

// Applies a vector functor over [0, n): the full vectors, then the tail as one padded vector, so
// every element goes through the same vector code (and so gets the same bits wherever it sits).
template <class F>
inline void map1(const float* x, float* y, int64_t n, F&& f) {
  int64_t i = 0;
  for (; i + kWidth <= n; i += kWidth) store(y + i, f(load(x + i)));
  if (i < n) store_partial(y + i, f(load_partial(x + i, n - i)), n - i);
}
template <class F>
inline void map2(const float* a, const float* b, float* y, int64_t n, F&& f) {
  int64_t i = 0;
  for (; i + kWidth <= n; i += kWidth) store(y + i, f(load(a + i), load(b + i)));
  if (i < n) store_partial(y + i, f(load_partial(a + i, n - i), load_partial(b + i, n - i)), n - i);
}

}  // namespace pm::simd
