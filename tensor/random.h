// Counter-based random numbers (Philox-4x32-10). A draw of n values from (seed, offset) computes
// value i from counter (offset + i / 4) alone, so the numbers never depend on the thread count or
// on how the work is split. Each draw advances the offset past the counters it used.
#pragma once

#include <array>
#include <cstdint>

namespace pm {

// One Philox-4x32-10 block: four 32-bit random words from a 128-bit counter and a 64-bit key.
std::array<uint32_t, 4> philox4x32(uint64_t counter_lo, uint64_t counter_hi, uint64_t key);
// 16 consecutive blocks at once: w[j][i] = philox4x32(first + i, 0, key)[j] (AVX-512 where the
// target has it, the scalar block otherwise).
void philox4x32_16(uint64_t first, uint64_t key, uint32_t (&w)[4][16]);
// A uniform float in [0, 1) from a word: its top 24 bits · 2⁻²⁴ (what uniform and bernoulli use).
inline float philox_unit(uint32_t w) { return static_cast<float>(w >> 8) * (1.0f / 16777216.0f); }
// Bernoulli(keep_prob) on the 64 values of 16 consecutive counters from first: bit i of keep[j]
// is set when value 4i + j is kept, i.e. philox_unit(word j of counter first + i) < keep_prob.
// What Generator::bernoulli writes as 1/0 and dropout's unstored mask applies (AVX-512 compares).
void philox_keep16(uint64_t first, uint64_t key, float keep_prob, uint16_t (&keep)[4]);

class Generator {
 public:
  explicit Generator(uint64_t seed = 0) : seed_(seed) {}
  uint64_t seed() const { return seed_; }
  uint64_t offset() const { return offset_; }
  void set_state(uint64_t seed, uint64_t offset) { seed_ = seed, offset_ = offset; }

  // Fill out[0..n) with N(0, 1), U[0, 1), or Bernoulli(keep_prob) as 1/0.
  void normal(float* out, int64_t n);
  void uniform(float* out, int64_t n);
  void bernoulli(float* out, int64_t n, float keep_prob);
  // One uniform 64-bit value, for seeding and shuffling.
  uint64_t next_u64();
  // Reserves the counters of a draw of n values, as normal/uniform/bernoulli would, and returns
  // the first: value i of that draw comes from word i % 4 of counter first + i / 4 (key seed()).
  // For consumers that recompute the words instead of storing them (dropout's mask).
  uint64_t reserve(int64_t n) { return take(n); }

 private:
  // Reserves the counters for n values (4 per counter) and returns the first.
  uint64_t take(int64_t n);
  uint64_t seed_;
  uint64_t offset_ = 0;
};

}  // namespace pm
