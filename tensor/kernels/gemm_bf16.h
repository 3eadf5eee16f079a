// bf16 GEMM for inference and training: C = A · Wᵀ (+ beta·C) with the weight W (N×K, the linear-layer layout)
// packed once into bf16 column panels and the activations A (M×K fp32) rounded to bf16 as they
// are packed; products accumulate in fp32. On AVX512-BF16 (vdpbf16ps: 32 multiply-adds per
// instruction, twice fp32 FMA's) where the CPU has it; there is no AMX path yet. Callers check
// bf16_supported() and keep the fp32 sgemm otherwise.
//
// Rounding: fp32 -> bf16 is round-to-nearest-even (as _mm512_cvtne2ps_pbh and PyTorch's autocast);
// each vdpbf16ps adds a pair of exact bf16 products to the fp32 accumulator. Every element of C is
// one thread's whole-K sum in a fixed order, so the bits do not depend on the thread count.
#pragma once

#include <cstdint>
#include <memory>

#include "tensor/kernels/gemm.h"

namespace pm::kernels {

// The CPU can run the bf16 kernel (AVX512F + AVX512BW + AVX512-BF16, asked of cpuid at run time).
bool bf16_supported();

// How the source of a pack is stored: kNK, a weight W (N×K, row stride ld ≥ K): C = A·Wᵀ, the
// forward of a linear layer; kKN, the transpose (K×N, row stride ld ≥ N): C = A·S, as in a
// linear layer's input gradient d_x = d_y·W, whose B operand is the weight itself.
enum class Bf16Source { kNK, kKN };

// The source rounded to bf16 (round to nearest even, as to_bf16, denormals kept) and packed:
// 64-column panels, k in pairs, each pair of one column adjacent (vdpbf16ps's operand); K padded
// to even and N to 64 with zeros. Vectorised and parallel over panels, so that training can pack
// its changing weights every step (tests/tensor/test_gemm_bf16.cpp checks both layouts' bytes).
class PackedBf16 {
 public:
  PackedBf16(const float* W, int64_t N, int64_t K, int64_t ld, Bf16Source layout = Bf16Source::kNK);
  int64_t N() const { return n_; }
  int64_t K() const { return k_; }
  const uint16_t* data() const { return data_.get(); }
  int64_t bytes() const;

 private:
  int64_t n_, k_;
  std::unique_ptr<uint16_t[], void (*)(void*)> data_;
};

// C (M×N, ldc ≥ N) = A (M×K, lda ≥ K) · Wᵀ + beta·C (beta == 0: C is not read), then the
// epilogue if given (gemm.h: + bias after the sum, then the activation, per tile with the bits of
// the separate passes). Requires bf16_supported(); throws otherwise.
void gemm_bf16(int64_t M, const float* A, int64_t lda, const PackedBf16& W, float beta, float* C, int64_t ldc,
               const GemmEpilogue* ep = nullptr);

// C (M×N) = Aᵀ · Wᵀ + beta·C with A stored K×M (lda ≥ M): a linear layer's weight gradient
// d_w = d_yᵀ·x, with x packed as a kKN source. A's transpose is rounded to bf16 pairs as it is
// packed (16×16 blocks); a long K runs in blocks whose sums reach C in order, as in gemm_bf16.
void gemm_bf16_tn(int64_t M, const float* A, int64_t lda, const PackedBf16& W, float beta, float* C, int64_t ldc);

// Scalar reference: A and W rounded to bf16 the same way, products summed in double. For tests.
void gemm_bf16_ref(int64_t M, int64_t N, int64_t K, const float* A, int64_t lda, const float* W, int64_t ldw,
                   float beta, float* C, int64_t ldc, const float* bias = nullptr);

// fp32 -> bf16 bits, round to nearest even (NaN stays NaN).
uint16_t to_bf16(float x);
float from_bf16(uint16_t b);

}  // namespace pm::kernels
