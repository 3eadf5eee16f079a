// Layers with PyTorch semantics (see layers.h). Dimension letters: B, S, D, H, E.
#include "nn/layers.h"

#include <cmath>

namespace pm::nn {

namespace {
// U(-bound, bound) of the given shape.
Tensor uniform(const Shape& s, float bound, Generator& gen) {
  Tensor t = Tensor::rand(s, gen);
  for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = (2.0f * t.data()[i] - 1.0f) * bound;
  return t;
}
}  // namespace

Linear::Linear(int64_t in, int64_t out, Generator& init, bool has_bias) {
  // PyTorch: kaiming_uniform(a=sqrt(5)) for the weight and U(±1/sqrt(fan_in)) for the bias, both
  // of which come to U(±1/sqrt(in)).
  const float bound = 1.0f / std::sqrt(static_cast<float>(in));
  weight = register_parameter("weight", uniform(Shape{out, in}, bound, init));
  if (has_bias) bias = register_parameter("bias", uniform(Shape{out}, bound, init));
}

Tensor Linear::forward(const Tensor& x) const { return linear(x, weight, bias); }

LayerNorm::LayerNorm(int64_t d, float eps) : eps(eps) {
  weight = register_parameter("weight", Tensor::ones(Shape{d}));
  bias = register_parameter("bias", Tensor::zeros(Shape{d}));
}

Tensor LayerNorm::forward(const Tensor& x) const {
  PM_CHECK(x.ndim() >= 1 && x.size(-1) == weight.numel(), "LayerNorm: expected input with last dim ",
           weight.numel(), ", got shape ", x.shape());
  return layer_norm(x, weight, bias, eps);
}

Tensor Dropout::forward(const Tensor& x) const {
  if (!training() || p == 0.0f) return x;
  return dropout(x, p, true, generator());
}

Embedding::Embedding(int64_t n, int64_t d, Generator& init) {
  weight = register_parameter("weight", Tensor::randn(Shape{n, d}, init));
}

Tensor Embedding::forward(const IndexTensor& index) const { return embedding(weight, index); }

Activation parse_activation(const std::string& name) {
  if (name == "gelu") return Activation::gelu;
  if (name == "quick_gelu") return Activation::quick_gelu;
  if (name == "relu") return Activation::relu;
  throw Error("unknown activation '" + name + "' (expected gelu, quick_gelu or relu)");
}

Tensor activate(Activation a, const Tensor& x) {
  switch (a) {
    case Activation::gelu: return gelu(x);
    case Activation::quick_gelu: return quick_gelu(x);
    case Activation::relu: return relu(x);
  }
  return x;
}

Tensor linear_activate(const Linear& l, Activation a, const Tensor& x) {
  switch (a) {
    case Activation::gelu: return linear(x, l.weight, l.bias, LinearActivation::gelu);
    case Activation::quick_gelu: return linear(x, l.weight, l.bias, LinearActivation::quick_gelu);
    case Activation::relu: return linear(x, l.weight, l.bias, LinearActivation::relu);
  }
  throw Error("linear_activate: unknown activation");
}

MultiheadAttention::MultiheadAttention(int64_t d, int64_t heads, float dropout, Generator& init)
    : d(d), heads(heads), dropout(dropout) {
  PM_CHECK(heads > 0 && d % heads == 0, "MultiheadAttention: width ", d, " is not divisible by ", heads, " heads");
  // PyTorch: xavier_uniform on the packed (3D, D) weight, zero biases.
  const float bound = std::sqrt(6.0f / static_cast<float>(d + 3 * d));
  in_proj_weight = register_parameter("in_proj_weight", uniform(Shape{3 * d, d}, bound, init));
  in_proj_bias = register_parameter("in_proj_bias", Tensor::zeros(Shape{3 * d}));
  out_proj = &register_module("out_proj", std::make_unique<Linear>(d, d, init));
  {
    NoGradGuard no_grad;
    out_proj->bias.fill_(0.0f);
  }
}

Tensor MultiheadAttention::forward(const Tensor& x, const Tensor& attn_mask, const Tensor& key_padding_mask,
                                   bool causal) const {
  PM_CHECK(x.ndim() == 3 && x.size(2) == d, "MultiheadAttention: expected input (B, S, ", d, "), got ", x.shape());
  const int64_t B = x.size(0), S = x.size(1), E = d / heads;
  Tensor qkv = linear(x, in_proj_weight, in_proj_bias);                           // (B, S, 3D)
  Tensor heads_first = permute(qkv.reshape(Shape{B, S, 3, heads, E}), {2, 0, 3, 1, 4});  // (3, B, H, S, E)
  Tensor q = heads_first.narrow(0, 0, 1).reshape(Shape{B, heads, S, E});
  Tensor k = heads_first.narrow(0, 1, 1).reshape(Shape{B, heads, S, E});
  Tensor v = heads_first.narrow(0, 2, 1).reshape(Shape{B, heads, S, E});
  AttentionOptions opts;
  opts.attn_mask = attn_mask;
  opts.key_padding_mask = key_padding_mask;
  opts.causal = causal;
  if (training() && dropout > 0.0f) {
    opts.dropout_p = dropout;
    opts.gen = &generator();
  }
  Tensor o = scaled_dot_product_attention(q, k, v, opts);             // (B, H, S, E)
  Tensor merged = permute(o, {0, 2, 1, 3}).reshape(Shape{B, S, d});  // (B, S, D)
  return out_proj->forward(merged);
}

TransformerEncoderLayer::TransformerEncoderLayer(const EncoderLayerOptions& o, Generator& init) : opt(o) {
  self_attn = &register_module("self_attn", std::make_unique<MultiheadAttention>(o.d, o.heads, o.dropout, init));
  linear1 = &register_module("linear1", std::make_unique<Linear>(o.d, o.ff, init));
  dropout = &register_module("dropout", std::make_unique<Dropout>(o.dropout));
  linear2 = &register_module("linear2", std::make_unique<Linear>(o.ff, o.d, init));
  norm1 = &register_module("norm1", std::make_unique<LayerNorm>(o.d, o.eps));
  norm2 = &register_module("norm2", std::make_unique<LayerNorm>(o.d, o.eps));
  dropout1 = &register_module("dropout1", std::make_unique<Dropout>(o.dropout));
  dropout2 = &register_module("dropout2", std::make_unique<Dropout>(o.dropout));
}

Tensor TransformerEncoderLayer::forward(const Tensor& x, const Tensor& attn_mask, const Tensor& key_padding_mask,
                                        bool causal) const {
  auto sa = [&](const Tensor& h) { return dropout1->forward(self_attn->forward(h, attn_mask, key_padding_mask, causal)); };
  auto ff = [&](const Tensor& h) {
    return dropout2->forward(linear2->forward(dropout->forward(linear_activate(*linear1, opt.activation, h))));
  };
  if (opt.norm_first) {
    Tensor h = add(x, sa(norm1->forward(x)));
    return add(h, ff(norm2->forward(h)));
  }
  Tensor h = norm1->forward(add(x, sa(x)));
  return norm2->forward(add(h, ff(h)));
}

TransformerEncoder::TransformerEncoder(const EncoderLayerOptions& o, int n, Generator& init) {
  auto& list = register_module("layers", std::make_unique<ModuleList>());
  for (int i = 0; i < n; ++i) layers.push_back(&list.add(std::make_unique<TransformerEncoderLayer>(o, init)));
}

Tensor TransformerEncoder::forward(const Tensor& x, const Tensor& attn_mask, const Tensor& key_padding_mask,
                                   bool causal) const {
  Tensor h = x;
  for (const auto* layer : layers) h = layer->forward(h, attn_mask, key_padding_mask, causal);
  return h;
}

Tensor TransformerEncoder::forward_range(const Tensor& x, int begin, int end, const Tensor& attn_mask,
                                         const Tensor& key_padding_mask) const {
  PM_CHECK(begin >= 0 && begin <= end && end <= static_cast<int>(layers.size()), "TransformerEncoder: layer range [",
           begin, ", ", end, ") is outside the ", layers.size(), " layers");
  Tensor h = x;
  for (int i = begin; i < end; ++i) h = layers[i]->forward(h, attn_mask, key_padding_mask);
  return h;
}

Tensor PositionalEncoding::make_table(int64_t max_len, int64_t d) {
  // PyTorch's recipe in float32: div_term = exp(arange(0, d, 2) * (-ln(10000) / d)), then
  // pe[:, 0::2] = sin(position * div_term), pe[:, 1::2] = cos(position * div_term).
  Tensor pe = Tensor::zeros(Shape{max_len, 1, d});
  const float scale = -std::log(10000.0f) / static_cast<float>(d);
  for (int64_t i = 0; 2 * i < d; ++i) {
    const float div_term = std::exp(static_cast<float>(2 * i) * scale);
    for (int64_t pos = 0; pos < max_len; ++pos) {
      const float arg = static_cast<float>(pos) * div_term;
      pe.data()[pos * d + 2 * i] = std::sin(arg);
      if (2 * i + 1 < d) pe.data()[pos * d + 2 * i + 1] = std::cos(arg);
    }
  }
  return pe;
}

PositionalEncoding::PositionalEncoding(int64_t d, float dropout_p, int64_t max_len) : dropout(dropout_p) {
  register_module("dropout", std::make_unique<Dropout>(dropout_p));
  pe = register_buffer("pe", make_table(max_len, d));
}

Tensor PositionalEncoding::forward(const Tensor& x) const {
  const int64_t S = x.size(1), D = x.size(2);
  PM_CHECK(x.ndim() == 3 && D == pe.size(2) && S <= pe.size(0), "PositionalEncoding: expected (B, S <= ",
           pe.size(0), ", ", pe.size(2), "), got ", x.shape());
  Tensor table = pe.narrow(0, 0, S).reshape(Shape{1, S, D});
  Tensor y = add(x, table);
  if (!training() || dropout == 0.0f) return y;
  return pm::dropout(y, dropout, true, generator());
}

TimestepEmbedder::TimestepEmbedder(int64_t d, PositionalEncoding& pos, Generator& init) : pos(pos) {
  register_shared_module("sequence_pos_encoder", pos);
  auto& seq = register_module("time_embed", std::make_unique<ModuleList>());
  lin0 = &seq.add_named("0", std::make_unique<Linear>(d, d, init));
  lin2 = &seq.add_named("2", std::make_unique<Linear>(d, d, init));
}

Tensor TimestepEmbedder::forward(const IndexTensor& t) const {
  const int64_t D = pos.pe.size(2);
  for (int64_t v : t.values)
    PM_CHECK(v >= 0 && v < pos.pe.size(0), "TimestepEmbedder: timestep ", v, " is outside [0, ", pos.pe.size(0), ")");
  Tensor rows = embedding(pos.pe.reshape(Shape{pos.pe.size(0), D}), t);  // (B, D)
  return lin2->forward(silu(lin0->forward(rows)));
}

}  // namespace pm::nn
