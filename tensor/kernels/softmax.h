// Softmax and log-softmax kernels along one axis, forward and backward, plus the single-row forms
// that attention calls from inside its own parallel loop. Not here: the tape (tensor/ops/softmax.cpp).
//
// A tensor is viewed as (O, N, I): O outer rows, N the softmax axis, I inner columns (I == 1 is the
// last-dim fast path; I > 1 is vectorised across the inner columns). Max subtraction keeps exp finite.
// A line whose N inputs are all -inf (a fully masked attention row) gives softmax 0 (not NaN) and
// log_softmax -inf, and its gradient is 0.
#pragma once

#include <cstdint>

namespace pm::kernels {

// x (O, N, I) -> y (O, N, I): probabilities, or log-probabilities when `log`. May run in place.
void softmax_forward(const float* x, float* y, int64_t O, int64_t N, int64_t I, bool log);
void softmax_forward_ref(const float* x, float* y, int64_t O, int64_t N, int64_t I, bool log);

// y (O, N, I): the forward's output; d_y (O, N, I) -> d_x (O, N, I).
//   softmax:     d_x = y ⊙ (d_y − Σ_N d_y ⊙ y)
//   log_softmax: d_x = d_y − exp(y) ⊙ Σ_N d_y
void softmax_backward(const float* y, const float* d_y, float* d_x, int64_t O, int64_t N, int64_t I, bool log);
void softmax_backward_ref(const float* y, const float* d_y, float* d_x, int64_t O, int64_t N, int64_t I,
                          bool log);

// One contiguous row x (N) -> p (N), serial. May run in place.
void softmax_row(const float* x, float* p, int64_t N);
// Attention's row, in place: s (N) := softmax(s + a + b) over its first n_valid entries, and 0 at
// j >= n_valid (causal masking). a, b (N) are additive masks and may be null. Serial.
void masked_softmax_row(float* s, const float* a, const float* b, int64_t n_valid, int64_t N);
void masked_softmax_row_ref(float* s, const float* a, const float* b, int64_t n_valid, int64_t N);
// One contiguous row: d_x = p ⊙ (d_p − Σ d_p ⊙ p), serial. d_x may alias d_p.
void softmax_backward_row(const float* p, const float* d_p, float* d_x, int64_t N);

}  // namespace pm::kernels
