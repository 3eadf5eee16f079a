// Scaled dot-product attention over heads (attention.cpp), fused forward and backward.
#pragma once

#include "tensor/tensor.h"

namespace pm {

class Generator;

struct AttentionOptions {
  // Additive mask added to the scores: (Tq, Tk), or (B, H, Tq, Tk). -inf removes a key.
  Tensor attn_mask;
  // (B, Tk): nonzero marks a padded key that no query may attend to (PyTorch: True = ignore).
  Tensor key_padding_mask;
  bool causal = false;          // query i sees keys j <= i
  float scale = 0.0f;           // 0 means 1 / sqrt(head_dim)
  float dropout_p = 0.0f;       // on the attention probabilities; needs gen when > 0
  Generator* gen = nullptr;
};

// q (B, H, Tq, E), k (B, H, Tk, E), v (B, H, Tk, Ev) -> (B, H, Tq, Ev).
// softmax(q kᵀ · scale + mask) v, with dropout on the probabilities when dropout_p > 0.
// A row whose keys are all masked produces zeros (not NaN).
Tensor scaled_dot_product_attention(const Tensor& q, const Tensor& k, const Tensor& v,
                                    const AttentionOptions& opts = {});

}  // namespace pm
