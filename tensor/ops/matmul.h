// Matrix products on the GEMM kernel (matmul.cpp), with hand-written backwards.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "tensor/tensor.h"

namespace pm {

// Inference precision of linear(). kFp32 is the exact path. kBf16 runs the linear layers of a
// forward that records no autograd graph on the bf16 kernel (tensor/kernels/gemm_bf16.h): the
// weights rounded to bf16 and packed once, the activations rounded as they are read, fp32
// accumulation; everything else (attention products, norms, softmax, GELU, the residual stream)
// stays fp32. It takes effect inside a PrecisionScope, which the samplers open (infer/sampler.h);
// training and the parity harness never open one.
enum class Precision { kFp32, kBf16 };
// "fp32" / "bf16", or throws listing both.
Precision parse_precision(const std::string& name);
const char* precision_name(Precision p);
// The process-wide choice the samplers read (kFp32 unless set). Setting kBf16 on a CPU without
// AVX512-BF16 throws, saying so.
void set_inference_precision(Precision p);
Precision inference_precision();

// While alive on this thread, linear() without autograd packs each weight on first use and reuses
// the pack until the scope ends: in fp32, sgemm's own micro-panels (the same bits as packing per
// call, less work per step); in bf16 (the inference precision when the scope opened), bf16 ones.
// The scope holds the weights, so their storage cannot be freed and reused under it. Nested
// scopes share the outer one's packs. Weights must not change while a scope is open.
class PrecisionScope {
 public:
  PrecisionScope();
  // With this precision rather than the inference precision (training's frozen prior; throws for
  // bf16 without AVX512-BF16).
  explicit PrecisionScope(Precision p);
  ~PrecisionScope();
  PrecisionScope(const PrecisionScope&) = delete;
  PrecisionScope& operator=(const PrecisionScope&) = delete;
  struct Cache;

 private:
  std::unique_ptr<Cache> cache_;  // null when fp32 or nested
};

// Training precision of linear() where it records a graph (kFp32 unless a scope says otherwise).
// With kBf16, a linear layer whose weight is at least 16×16 runs its three products on the bf16
// kernel: the forward, the input gradient d_x = d_y·w and the weight gradient d_w = d_yᵀ·x (a
// reduction over every row of the batch, in K blocks). The weight (it changes every step) and x
// are rounded and packed at each call, the other operand as it is read; products accumulate in
// fp32. d_b, the master weights, AdamW's state and every op that is not a linear layer stay fp32.
// While alive on this thread (nested scopes restore the outer one's choice on exit); throws for
// bf16 without AVX512-BF16.
class TrainPrecisionScope {
 public:
  explicit TrainPrecisionScope(Precision p);
  ~TrainPrecisionScope();
  TrainPrecisionScope(const TrainPrecisionScope&) = delete;
  TrainPrecisionScope& operator=(const TrainPrecisionScope&) = delete;

 private:
  Precision previous_;
};
Precision train_precision();

// x (..., in) · wᵀ + b with PyTorch's weight layout w (out, in), b (out) or undefined.
Tensor linear(const Tensor& x, const Tensor& w, const Tensor& b = Tensor());
// activation(linear(x, w, b)). Without autograd on pre-packed weights (inside a PrecisionScope)
// the bias and the activation run in the GEMM's epilogue, per tile while it is in L1, with the
// bits of the two ops; otherwise it is the two ops.
enum class LinearActivation { gelu, quick_gelu, relu };
Tensor linear(const Tensor& x, const Tensor& w, const Tensor& b, LinearActivation act);
// Batched op(a) · op(b): a (..., M, K) (or (..., K, M) with trans_a), b (..., K, N) (or (..., N, K)
// with trans_b). Batch dims must be equal, or b may be 2-D and is then shared by every batch.
Tensor matmul(const Tensor& a, const Tensor& b, bool trans_a = false, bool trans_b = false);

// The two small kernels around linear's GEMMs, defined in matmul.cpp beside their scalar
// references and declared here for their tests. Both are bit-identical to their references.
namespace kernels {
// y (rows, cols) += bias (cols) on every row.
void add_bias(float* y, const float* bias, int64_t rows, int64_t cols);
void add_bias_ref(float* y, const float* bias, int64_t rows, int64_t cols);
// out (cols) = the sum of the rows of x (rows, cols), each column summed in row order.
void column_sums(const float* x, int64_t rows, int64_t cols, float* out);
void column_sums_ref(const float* x, int64_t rows, int64_t cols, float* out);
}  // namespace kernels

}  // namespace pm
