// scaled_dot_product_attention: shape checks, the fused forward, and its hand-written backward
// directly beneath. With autograd (or dropout) it materialises the full score matrix (B·H, Tq, Tk)
// and saves the probabilities P for the backward (the dropout mask is recomputed, never stored); inference keeps
// one (batch, head) item's scores at a time per thread, with the same bits.
// Not here: the head split/merge and projections (nn/ MultiheadAttention), or the GEMM itself.
//
// Dimension letters: B batch, H heads, Tq queries, Tk keys, E query/key width, Ev value width.
//   S = q kᵀ · scale + attn_mask + key padding (-inf) + causal (-inf)      (B·H, Tq, Tk)
//   P = softmax(S) (a fully masked row is all 0), P_drop = P ⊙ mask / (1 − p), O = P_drop v
// The masks are constants: attn_mask never gets a gradient.
#include "tensor/ops/attention.h"

#include <cmath>
#include <limits>
#include <vector>

#include "tensor/autograd.h"
#include "tensor/kernels/dropout.h"
#include "tensor/kernels/gemm.h"
#include "tensor/kernels/softmax.h"
#include "tensor/parallel.h"
#include "tensor/random.h"

namespace pm {

namespace {

constexpr const char* kOp = "scaled_dot_product_attention";

// Rows per chunk so a thread gets ~16k scores: the per-row work is a few passes over Tk values.
int64_t row_grain(int64_t Tk) { return std::max<int64_t>(1, 16384 / std::max<int64_t>(Tk, 1)); }

}  // namespace

Tensor scaled_dot_product_attention(const Tensor& q, const Tensor& k, const Tensor& v,
                                    const AttentionOptions& opts) {
  PM_CHECK(q.ndim() == 4, kOp, ": expected q of shape [B, H, Tq, E], got ", q.shape());
  const int64_t B = q.size(0), H = q.size(1), Tq = q.size(2), E = q.size(3);
  PM_CHECK(k.ndim() == 4 && k.size(0) == B && k.size(1) == H && k.size(3) == E, kOp,
           ": expected k of shape [B, H, Tk, E] = [", B, ", ", H, ", Tk, ", E, "] to match q ", q.shape(), ", got ",
           k.shape());
  const int64_t Tk = k.size(2);
  PM_CHECK(v.ndim() == 4 && v.size(0) == B && v.size(1) == H && v.size(2) == Tk, kOp,
           ": expected v of shape [B, H, Tk, Ev] = [", B, ", ", H, ", ", Tk, ", Ev] to match k ", k.shape(), ", got ",
           v.shape());
  const int64_t Ev = v.size(3);
  PM_CHECK(B > 0 && H > 0 && Tq > 0 && Tk > 0 && E > 0 && Ev > 0, kOp,
           ": expected non-empty q, k, v, got q ", q.shape(), ", k ", k.shape(), ", v ", v.shape());
  const Tensor& am = opts.attn_mask;
  const bool am_shared = am.defined() && am.ndim() == 2;
  if (am.defined())
    PM_CHECK(am.shape() == Shape({Tq, Tk}) || am.shape() == Shape({B, H, Tq, Tk}), kOp,
             ": expected attn_mask of shape ", Shape({Tq, Tk}), " [Tq, Tk] or ", Shape({B, H, Tq, Tk}),
             " [B, H, Tq, Tk], got ", am.shape());
  const Tensor& kpm = opts.key_padding_mask;
  if (kpm.defined())
    PM_CHECK(kpm.shape() == Shape({B, Tk}), kOp, ": expected key_padding_mask of shape ", Shape({B, Tk}),
             " [B, Tk], got ", kpm.shape());
  const float p = opts.dropout_p;
  PM_CHECK(p >= 0.0f && p <= 1.0f, kOp, ": expected dropout_p in [0, 1], got ", p);
  PM_CHECK(p == 0.0f || opts.gen != nullptr, kOp, ": dropout_p = ", p, " needs a Generator (opts.gen), got none");
  const float scale = opts.scale != 0.0f ? opts.scale : 1.0f / std::sqrt(static_cast<float>(E));
  const int64_t BH = B * H;

  // The key padding as an additive row per batch: 0, or -inf for a padded key.
  std::vector<float> pad_add;  // (B, Tk)
  if (kpm.defined()) {
    pad_add.resize(B * Tk);
    for (int64_t i = 0; i < B * Tk; ++i)
      pad_add[i] = kpm.data()[i] != 0.0f ? -std::numeric_limits<float>::infinity() : 0.0f;
  }
  const float* am_data = am.defined() ? am.data() : nullptr;
  // Row i of item bh (= b·H + h) of S: its mask, padding and causal limit, then the softmax.
  auto softmax_row = [&](float* s, int64_t bh, int64_t i) {
    const int64_t b = bh / H;
    const float* a = am_data ? am_data + (am_shared ? i : bh * Tq + i) * Tk : nullptr;
    const float* kp = pad_add.empty() ? nullptr : pad_add.data() + b * Tk;
    kernels::masked_softmax_row(s, a, kp, opts.causal ? std::min(i + 1, Tk) : Tk, Tk);
  };

  const bool record_it = needs_record({&q, &k, &v});
  if (!record_it && p == 0.0f) {
    // Inference: one (batch, head) item at a time per thread, its scores (Tq × Tk, 155 KB at
    // T 197) in the thread's scratch while they are still in L2, never the whole (B, H, Tq, Tk).
    // The same GEMMs item by item and the same row softmax as the path below, so the same bits.
    Tensor O = Tensor::empty(Shape{B, H, Tq, Ev});
    parallel_for(BH, 1, [&](int64_t lo, int64_t hi) {
      std::vector<float> scores(static_cast<size_t>(Tq * Tk));
      for (int64_t bh = lo; bh < hi; ++bh) {
        float* s = scores.data();
        kernels::sgemm(false, true, Tq, Tk, E, scale, q.data() + bh * Tq * E, E, k.data() + bh * Tk * E, E, 0.0f, s, Tk);
        for (int64_t i = 0; i < Tq; ++i) softmax_row(s + i * Tk, bh, i);
        kernels::sgemm(false, false, Tq, Ev, Tk, 1.0f, s, Tk, v.data() + bh * Tk * Ev, Ev, 0.0f,
                       O.data() + bh * Tq * Ev, Ev);
      }
    });
    return O;
  }

  // S = scale · q kᵀ, overwritten in place by P.
  Tensor P = Tensor::empty(Shape{B, H, Tq, Tk});  // (B, H, Tq, Tk)
  kernels::sgemm_batched(BH, false, true, Tq, Tk, E, scale, q.data(), E, Tq * E, k.data(), E, Tk * E, 0.0f,
                         P.data(), Tk, Tq * Tk);

  {
    float* s = P.data();
    // Rows of S are independent: each thread masks and normalises its own rows in place.
    parallel_for(BH * Tq, row_grain(Tk), [&](int64_t lo, int64_t hi) {
      for (int64_t r = lo; r < hi; ++r) softmax_row(s + r * Tk, r / Tq, r % Tq);
    });
  }

  // Dropout on P: P_drop = P ⊙ mask · 1/(1-p); p == 1 drops everything (scale 0, not 1/0). The
  // mask (B, H, Tq, Tk) is never stored: the forward and the backward recompute it from its counters.
  const bool dropping = p > 0.0f;
  const kernels::DropoutMask mask = dropping ? kernels::DropoutMask{opts.gen->seed(), opts.gen->reserve(P.numel()),
                                                                    1.0f - p, p < 1.0f ? 1.0f / (1.0f - p) : 0.0f}
                                             : kernels::DropoutMask{};
  Tensor P_drop = P;
  if (dropping) {
    if (record_it) P_drop = Tensor::empty(P.shape());  // the backward still needs P itself
    kernels::apply_dropout(mask, P.data(), P_drop.data(), P.numel());
  }

  Tensor O = Tensor::empty(Shape{B, H, Tq, Ev});  // (B, H, Tq, Ev)
  kernels::sgemm_batched(BH, false, false, Tq, Ev, Tk, 1.0f, P_drop.data(), Tk, Tq * Tk, v.data(), Ev, Tk * Ev,
                         0.0f, O.data(), Ev, Tq * Ev);
  if (!record_it) return O;
  P_drop = Tensor();  // recomputed in the backward from P and the mask, if d_v needs it

  // Backward. Inputs: 0 q, 1 k, 2 v. Save only what the needed gradients read:
  //   d_v = P_dropᵀ d_O                  (P, mask)
  //   d_P = (d_O vᵀ) ⊙ mask; d_S = P ⊙ (d_P − rowsum(d_P ⊙ P))   (v, P, mask)
  //   d_q = d_S k · scale (k);  d_k = d_Sᵀ q · scale (q)
  const bool need_q = q.requires_grad(), need_k = k.requires_grad();
  Tensor q_s = need_k ? q.detach() : Tensor();
  Tensor k_s = need_q ? k.detach() : Tensor();
  Tensor v_s = (need_q || need_k) ? v.detach() : Tensor();
  Tensor P_s = P.detach();
  const Shape q_shape = q.shape(), k_shape = k.shape(), v_shape = v.shape();
  record(O, {&q, &k, &v}, kOp,
         [=](const Tensor& d_O, Grads& g) {
           if (g.needs(2)) {
             Tensor p_drop = P_s;
             if (dropping) {
               p_drop = Tensor::empty(P_s.shape());
               kernels::apply_dropout(mask, P_s.data(), p_drop.data(), P_s.numel());
             }
             Tensor d_v = Tensor::empty(v_shape);  // (B, H, Tk, Ev)
             kernels::sgemm_batched(BH, true, false, Tk, Ev, Tq, 1.0f, p_drop.data(), Tk, Tq * Tk, d_O.data(), Ev,
                                    Tq * Ev, 0.0f, d_v.data(), Ev, Tk * Ev);
             g.set(2, d_v);
           }
           if (!g.needs(0) && !g.needs(1)) return;
           Tensor d_S = Tensor::empty(P_s.shape());  // (B, H, Tq, Tk): d_P_drop, then d_P, then d_S
           kernels::sgemm_batched(BH, false, true, Tq, Tk, Ev, 1.0f, d_O.data(), Ev, Tq * Ev, v_s.data(), Ev, Tk * Ev,
                                  0.0f, d_S.data(), Tk, Tq * Tk);
           if (dropping) kernels::apply_dropout(mask, d_S.data(), d_S.data(), d_S.numel());
           {
             const float* pp = P_s.data();
             float* ds = d_S.data();
             // Rows are independent: each thread writes its own rows of d_S in place.
             parallel_for(BH * Tq, row_grain(Tk), [&](int64_t lo, int64_t hi) {
               for (int64_t r = lo; r < hi; ++r) kernels::softmax_backward_row(pp + r * Tk, ds + r * Tk, ds + r * Tk, Tk);
             });
           }
           if (g.needs(0)) {
             Tensor d_q = Tensor::empty(q_shape);  // (B, H, Tq, E)
             kernels::sgemm_batched(BH, false, false, Tq, E, Tk, scale, d_S.data(), Tk, Tq * Tk, k_s.data(), E,
                                    Tk * E, 0.0f, d_q.data(), E, Tq * E);
             g.set(0, d_q);
           }
           if (g.needs(1)) {
             Tensor d_k = Tensor::empty(k_shape);  // (B, H, Tk, E)
             kernels::sgemm_batched(BH, true, false, Tk, E, Tq, scale, d_S.data(), Tk, Tq * Tk, q_s.data(), E,
                                    Tq * E, 0.0f, d_k.data(), E, Tk * E);
             g.set(1, d_k);
           }
         });
  return O;
}

}  // namespace pm
