// Dropout kernels: a keep-mask that is never stored. Value i of a dropout is kept when word i % 4
// of Philox counter first + i / 4 says so (philox_unit(word) < keep_prob, the comparison of
// Generator::bernoulli on the same counters), so the forward and the backward each recompute it
// in registers instead of writing and reading a mask as large as the activation. Not here: the
// tape (tensor/ops/random_ops.cpp, tensor/ops/attention.cpp).
#pragma once

#include <cstdint>

namespace pm::kernels {

struct DropoutMask {
  uint64_t key = 0;    // the generator's seed
  uint64_t first = 0;  // its first counter (Generator::reserve)
  float keep_prob = 1.0f;
  float scale = 1.0f;  // 1 / keep_prob, or 0 when nothing is kept
};

// y = x ⊙ mask with mask_i = kept_i ? scale : 0 (a dropped value is x·0, so ±0, or NaN for a
// non-finite x). The forward with x, the backward with d_y. y may be x.
void apply_dropout(const DropoutMask& m, const float* x, float* y, int64_t n);
// Scalar reference: philox4x32 per counter, the same product per value.
void apply_dropout_ref(const DropoutMask& m, const float* x, float* y, int64_t n);

}  // namespace pm::kernels
