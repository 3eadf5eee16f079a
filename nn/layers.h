// The layers MDM and CLIP are built from, with PyTorch's parameter names, layouts and semantics.
// Activations are batch-first: (B, S, D). PyTorch's nn.Transformer modules are sequence-first,
// which changes the memory order but not the math or the parameters.
// Dimension letters: B batch, S sequence (tokens), D width, H heads, E head width (D / H).
#pragma once

#include <memory>
#include <string>

#include "nn/module.h"
#include "tensor/ops.h"

namespace pm::nn {

// y = x Wᵀ + b. weight (out, in), bias (out). Init as PyTorch: U(-1/sqrt(in), 1/sqrt(in)).
class Linear : public Module {
 public:
  Linear(int64_t in, int64_t out, Generator& init, bool bias = true);
  Tensor forward(const Tensor& x) const;  // (..., in) -> (..., out)
  Tensor weight, bias;                    // (out, in), (out) or undefined
};

class LayerNorm : public Module {
 public:
  explicit LayerNorm(int64_t d, float eps = 1e-5f);
  Tensor forward(const Tensor& x) const;  // over the last dim
  Tensor weight, bias;                    // (D), (D)
  float eps;
};

class Dropout : public Module {
 public:
  explicit Dropout(float p) : p(p) {}
  Tensor forward(const Tensor& x) const;  // identity in eval mode
  float p;
};

class Embedding : public Module {
 public:
  Embedding(int64_t n, int64_t d, Generator& init);
  Tensor forward(const IndexTensor& index) const;  // index.shape -> index.shape + (D)
  Tensor weight;                                   // (N, D)
};

enum class Activation { gelu, quick_gelu, relu };
Activation parse_activation(const std::string& name);  // "gelu", "quick_gelu", "relu"
Tensor activate(Activation a, const Tensor& x);
// activate(a, linear.forward(x)), fused into the GEMM's epilogue where it can be (ops/matmul.h).
Tensor linear_activate(const Linear& linear, Activation a, const Tensor& x);

// Self-attention with PyTorch's packed layout: in_proj_weight (3D, D) rows q, k, v; in_proj_bias
// (3D); out_proj (D, D). Attention dropout on the probabilities in training mode.
class MultiheadAttention : public Module {
 public:
  MultiheadAttention(int64_t d, int64_t heads, float dropout, Generator& init);
  // x (B, S, D). attn_mask: additive (S, S); key_padding_mask: (B, S), nonzero = ignore.
  Tensor forward(const Tensor& x, const Tensor& attn_mask = Tensor(), const Tensor& key_padding_mask = Tensor(),
                 bool causal = false) const;
  Tensor in_proj_weight, in_proj_bias;
  Linear* out_proj;
  int64_t d, heads;
  float dropout;
};

struct EncoderLayerOptions {
  int64_t d = 512, heads = 4, ff = 1024;
  float dropout = 0.1f;
  Activation activation = Activation::gelu;
  bool norm_first = false;  // PyTorch's default: post-norm
  float eps = 1e-5f;
};

// torch.nn.TransformerEncoderLayer: names self_attn, linear1, linear2, norm1, norm2.
class TransformerEncoderLayer : public Module {
 public:
  TransformerEncoderLayer(const EncoderLayerOptions& o, Generator& init);
  Tensor forward(const Tensor& x, const Tensor& attn_mask = Tensor(), const Tensor& key_padding_mask = Tensor(),
                 bool causal = false) const;
  MultiheadAttention* self_attn;
  Linear *linear1, *linear2;
  LayerNorm *norm1, *norm2;
  Dropout *dropout, *dropout1, *dropout2;
  EncoderLayerOptions opt;
};

// torch.nn.TransformerEncoder: layers.0 ... layers.L-1, no final norm.
class TransformerEncoder : public Module {
 public:
  TransformerEncoder(const EncoderLayerOptions& o, int layers, Generator& init);
  Tensor forward(const Tensor& x, const Tensor& attn_mask = Tensor(), const Tensor& key_padding_mask = Tensor(),
                 bool causal = false) const;
  // Runs layers [begin, end) only (ComMDM splits the encoder).
  Tensor forward_range(const Tensor& x, int begin, int end, const Tensor& attn_mask = Tensor(),
                       const Tensor& key_padding_mask = Tensor()) const;
  std::vector<TransformerEncoderLayer*> layers;
};

// MDM's sinusoidal table, buffer `pe` (max_len, 1, D), built with PyTorch's float32 recipe, and
// dropout after the addition.
class PositionalEncoding : public Module {
 public:
  PositionalEncoding(int64_t d, float dropout, int64_t max_len = 5000);
  Tensor forward(const Tensor& x) const;  // (B, S, D) + pe[:S]
  Tensor pe;                              // (max_len, 1, D)
  float dropout;
  // The table the formula gives, for checking a stored one.
  static Tensor make_table(int64_t max_len, int64_t d);
};

// MDM's TimestepEmbedder: pe[t] -> Linear -> SiLU -> Linear, names time_embed.0 / time_embed.2;
// it reads the sequence encoder's table (a shared child named sequence_pos_encoder).
class TimestepEmbedder : public Module {
 public:
  TimestepEmbedder(int64_t d, PositionalEncoding& pos, Generator& init);
  Tensor forward(const IndexTensor& t) const;  // (B) -> (B, D)
  PositionalEncoding& pos;
  Linear *lin0, *lin2;
};

}  // namespace pm::nn
