// linear and matmul on the GEMM kernel (kernels/gemm.h), each with its hand-written backward, and
// the two small kernels around linear's GEMMs (bias add, bias gradient) beside their references.
// Not here: the GEMM itself and its epilogue (kernels/gemm.h), attention (ops/attention.cpp).
//
// Dims: N rows (every leading dim of linear's input flattened), I in features, O out features;
// for matmul, op(a) is (M, K), op(b) is (K, N), batch is the product of the leading dims.
// Each backward computes only the gradients its inputs need and saves only what those read:
// a frozen weight costs no GEMM and keeps nothing alive.
#include "tensor/ops/matmul.h"

#include <algorithm>
#include <unordered_map>

#include "tensor/autograd.h"
#include "tensor/check.h"
#include "tensor/kernels/gemm.h"
#include "tensor/kernels/gemm_bf16.h"
#include "tensor/ops/elementwise.h"
#include "tensor/parallel.h"
#include "tensor/simd.h"

namespace pm {

namespace kernels {

void add_bias_ref(float* y, const float* bias, int64_t rows, int64_t cols) {
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t c = 0; c < cols; ++c) y[r * cols + c] += bias[c];
}

void add_bias(float* y, const float* bias, int64_t rows, int64_t cols) {
  // Parallel over rows: each thread writes its own rows of y.
  parallel_for(rows, std::max<int64_t>(1, 4096 / std::max<int64_t>(cols, 1)), [&](int64_t r0, int64_t r1) {
    for (int64_t r = r0; r < r1; ++r)
      simd::map2(y + r * cols, bias, y + r * cols, cols, [](simd::fvec a, simd::fvec b) { return a + b; });
  });
}

void column_sums_ref(const float* x, int64_t rows, int64_t cols, float* out) {
  for (int64_t c = 0; c < cols; ++c) {
    float acc = 0.0f;
    for (int64_t r = 0; r < rows; ++r) acc += x[r * cols + c];
    out[c] = acc;
  }
}

void column_sums(const float* x, int64_t rows, int64_t cols, float* out) {
  using simd::fvec;
  constexpr int64_t W = simd::kWidth;
  const int64_t vecs = (cols + W - 1) / W;  // column vectors, the last one possibly partial
  // Parallel over column vectors, never over rows: every column is summed by one thread in row
  // order, so the bits match column_sums_ref for any thread count.
  parallel_for(vecs, std::max<int64_t>(1, 16384 / std::max<int64_t>(rows * W, 1)), [&](int64_t v0, int64_t v1) {
    for (int64_t v = v0; v < v1; ++v) {
      const int64_t c = v * W, n = std::min(W, cols - c);
      fvec acc(0.0f);
      if (n == W) {
        for (int64_t r = 0; r < rows; ++r) acc += simd::load(x + r * cols + c);
        simd::store(out + c, acc);
      } else {
        for (int64_t r = 0; r < rows; ++r) acc += simd::load_partial(x + r * cols + c, n);
        simd::store_partial(out + c, acc, n);
      }
    }
  });
}

}  // namespace kernels

namespace {

// sgemm with alpha 1, for the sizes the kernel does not promise to handle: an empty C is a no-op
// and K == 0 gives C = beta · C (beta is 0 or 1 here).
void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, const float* A, int64_t lda, const float* B,
          int64_t ldb, float beta, float* C, int64_t ldc) {
  if (M == 0 || N == 0) return;
  if (K == 0) {
    if (beta == 0.0f)
      for (int64_t i = 0; i < M; ++i) std::fill_n(C + i * ldc, N, 0.0f);
    return;
  }
  kernels::sgemm(trans_a, trans_b, M, N, K, 1.0f, A, lda, B, ldb, beta, C, ldc);
}

void gemm_batched(int64_t batch, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, const float* A,
                  int64_t lda, int64_t stride_a, const float* B, int64_t ldb, int64_t stride_b, float* C, int64_t ldc,
                  int64_t stride_c) {
  if (batch == 0 || M == 0 || N == 0) return;
  if (K == 0) {
    std::fill_n(C, batch * stride_c, 0.0f);
    return;
  }
  kernels::sgemm_batched(batch, trans_a, trans_b, M, N, K, 1.0f, A, lda, stride_a, B, ldb, stride_b, 0.0f, C, ldc,
                         stride_c);
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Inference precision (see matmul.h).

namespace {
Precision g_precision = Precision::kFp32;
}  // namespace

struct PrecisionScope::Cache {
  Precision precision;
  struct Entry {
    Tensor weight;  // held, so its storage outlives the pack
    std::unique_ptr<kernels::PackedWeight> fp32;
    std::unique_ptr<kernels::PackedBf16> bf16;
  };
  std::unordered_map<const float*, Entry> packs;
};

namespace {
thread_local PrecisionScope::Cache* t_cache = nullptr;

// The pack of w (packed on first use) when a scope is open on this thread, else null: fp32
// micro-panels (the same bits as packing per call) or bf16 ones, by the scope's precision.
const PrecisionScope::Cache::Entry* packed_weight(const Tensor& w) {
  if (t_cache == nullptr || w.numel() == 0) return nullptr;
  auto it = t_cache->packs.find(w.data());
  if (it != t_cache->packs.end() && it->second.weight.shape() == w.shape()) return &it->second;
  PrecisionScope::Cache::Entry e{w, nullptr, nullptr};
  // Small weights (the 4-wide canon head, tiny test models) stay fp32 under bf16: it would not pay.
  if (t_cache->precision == Precision::kBf16 && w.size(0) >= 16 && w.size(1) >= 16)
    e.bf16 = std::make_unique<kernels::PackedBf16>(w.data(), w.size(0), w.size(1), w.size(1));
  else
    e.fp32 = std::make_unique<kernels::PackedWeight>(w.data(), w.size(0), w.size(1), w.size(1));
  return &(t_cache->packs[w.data()] = std::move(e));
}
}  // namespace

Precision parse_precision(const std::string& name) {
  if (name == "fp32") return Precision::kFp32;
  if (name == "bf16") return Precision::kBf16;
  throw Error("unknown precision '" + name + "': expected fp32 or bf16");
}

const char* precision_name(Precision p) { return p == Precision::kBf16 ? "bf16" : "fp32"; }

void set_inference_precision(Precision p) {
  PM_CHECK(p == Precision::kFp32 || kernels::bf16_supported(),
           "bf16 inference needs AVX512-BF16, which this CPU does not have (cpuid); use fp32");
  g_precision = p;
}

Precision inference_precision() { return g_precision; }

PrecisionScope::PrecisionScope() {
  if (t_cache == nullptr) {
    cache_ = std::make_unique<Cache>();
    cache_->precision = g_precision;
    t_cache = cache_.get();
  }
}

PrecisionScope::PrecisionScope(Precision p) {
  PM_CHECK(p == Precision::kFp32 || kernels::bf16_supported(),
           "bf16 needs AVX512-BF16, which this CPU does not have (cpuid); use fp32");
  if (t_cache == nullptr) {
    cache_ = std::make_unique<Cache>();
    cache_->precision = p;
    t_cache = cache_.get();
  }
}

PrecisionScope::~PrecisionScope() {
  if (cache_) t_cache = nullptr;
}

namespace {
thread_local Precision t_train_precision = Precision::kFp32;
}  // namespace

TrainPrecisionScope::TrainPrecisionScope(Precision p) : previous_(t_train_precision) {
  PM_CHECK(p == Precision::kFp32 || kernels::bf16_supported(),
           "bf16 training needs AVX512-BF16, which this CPU does not have (cpuid); use fp32");
  t_train_precision = p;
}

TrainPrecisionScope::~TrainPrecisionScope() { t_train_precision = previous_; }

Precision train_precision() { return t_train_precision; }

// ---------------------------------------------------------------------------------------------
// linear: y (N, O) = x (N, I) · wᵀ + b, with w (O, I).

namespace {
// linear; with act, also the activation where it can run in the epilogue (pre-packed weights, no
// autograd), saying so in *fused.
Tensor linear_impl(const Tensor& x, const Tensor& w, const Tensor& b, const kernels::Unary* act, bool* fused) {
  PM_CHECK(w.ndim() == 2, "linear: expected a weight of shape (out, in), got shape ", w.shape());
  const int64_t O = w.size(0), I = w.size(1);
  PM_CHECK(x.ndim() >= 1 && x.size(-1) == I, "linear: expected an input of shape (..., ", I, ") for weight ",
           w.shape(), ", got ", x.shape());
  if (b.defined())
    PM_CHECK(b.ndim() == 1 && b.size(0) == O, "linear: expected a bias of shape [", O, "] for weight ", w.shape(),
             ", got ", b.shape());
  const Shape x_shape = x.shape();
  const int64_t N = x_shape.prod(0, x_shape.ndim() - 1);
  Shape y_shape = x_shape;
  y_shape[y_shape.ndim() - 1] = O;
  Tensor y = Tensor::empty(y_shape);  // (N, O)
  const bool rec = needs_record({&x, &w, &b});
  const PrecisionScope::Cache::Entry* packed = rec || N == 0 ? nullptr : packed_weight(w);
  // Training in bf16 (TrainPrecisionScope): the recorded forward and d_x on the bf16 kernel.
  const bool bf16 = rec && N > 0 && t_train_precision == Precision::kBf16 && O >= 16 && I >= 16;
  if (fused) *fused = act && packed;
  kernels::GemmEpilogue ep{b.defined() ? b.data() : nullptr, act && packed, act ? *act : kernels::Unary::gelu};
  if (bf16) {
    const kernels::PackedBf16 pw(w.data(), O, I, I);
    kernels::gemm_bf16(N, x.data(), I, pw, 0.0f, y.data(), O, &ep);
  } else if (packed && packed->bf16) {
    kernels::gemm_bf16(N, x.data(), I, *packed->bf16, 0.0f, y.data(), O, &ep);
  } else if (packed) {
    kernels::sgemm_packed(N, x.data(), I, *packed->fp32, 0.0f, y.data(), O, &ep);
  } else {
    gemm(false, true, N, O, I, x.data(), I, w.data(), I, 0.0f, y.data(), O);
    if (b.defined()) kernels::add_bias(y.data(), b.data(), N, O);
  }

  // d_x reads w and d_w reads x: keep each only if the other side is trainable.
  const Tensor w_saved = rec && x.requires_grad() ? w.detach() : Tensor();
  const Tensor x_saved = rec && w.requires_grad() ? x.detach() : Tensor();
  record(y, {&x, &w, &b}, "linear", [x_saved, w_saved, x_shape, N, I, O, bf16](const Tensor& d_y, Grads& g) {
    if (g.needs(0)) {  // d_x (N, I) = d_y (N, O) · w (O, I)
      Tensor d_x = Tensor::empty(x_shape);
      if (bf16) {  // w (O, I) is the product's K×N operand as it stands
        const kernels::PackedBf16 pw(w_saved.data(), I, O, I, kernels::Bf16Source::kKN);
        kernels::gemm_bf16(N, d_y.data(), O, pw, 0.0f, d_x.data(), I);
      } else {
        gemm(false, false, N, I, O, d_y.data(), O, w_saved.data(), I, 0.0f, d_x.data(), I);
      }
      g.set(0, d_x);
    }
    if (g.needs(1)) {  // d_w (O, I) = d_yᵀ (O, N) · x (N, I)
      Tensor d_w = Tensor::empty(Shape{O, I});
      if (bf16) {  // x (N, I) is the product's K×N operand as it stands
        const kernels::PackedBf16 px(x_saved.data(), I, N, I, kernels::Bf16Source::kKN);
        kernels::gemm_bf16_tn(O, d_y.data(), O, px, 0.0f, d_w.data(), I);
      } else {
        gemm(true, false, O, I, N, d_y.data(), O, x_saved.data(), I, 0.0f, d_w.data(), I);
      }
      g.set(1, d_w);
    }
    if (g.needs(2)) {  // d_b (O) = column sums of d_y
      Tensor d_b = Tensor::empty(Shape{O});
      kernels::column_sums(d_y.data(), N, O, d_b.data());
      g.set(2, d_b);
    }
  });
  return y;
}
}  // namespace

Tensor linear(const Tensor& x, const Tensor& w, const Tensor& b) { return linear_impl(x, w, b, nullptr, nullptr); }

Tensor linear(const Tensor& x, const Tensor& w, const Tensor& b, LinearActivation act) {
  kernels::Unary op = kernels::Unary::gelu;
  Tensor (*separate)(const Tensor&) = gelu;
  switch (act) {
    case LinearActivation::gelu: break;
    case LinearActivation::quick_gelu: op = kernels::Unary::quick_gelu, separate = quick_gelu; break;
    case LinearActivation::relu: op = kernels::Unary::relu, separate = relu; break;
  }
  bool fused = false;
  const Tensor y = linear_impl(x, w, b, &op, &fused);
  return fused ? y : separate(y);
}

// ---------------------------------------------------------------------------------------------
// matmul: C (batch, M, N) = op(A) · op(B). A is stored (M, K), or (K, M) with trans_a; B is stored
// (K, N), or (N, K) with trans_b. With a shared (2-D) B and an untransposed A, the batch folds into
// M: one GEMM over (batch·M) rows, forward and backward.

Tensor matmul(const Tensor& a, const Tensor& b, bool trans_a, bool trans_b) {
  PM_CHECK(a.ndim() >= 2, "matmul: expected a with at least 2 dims (..., ", trans_a ? "K, M" : "M, K", "), got shape ",
           a.shape());
  PM_CHECK(b.ndim() >= 2, "matmul: expected b with at least 2 dims (..., ", trans_b ? "N, K" : "K, N", "), got shape ",
           b.shape());
  const Shape a_shape = a.shape(), b_shape = b.shape();
  const int na = a.ndim(), nb = b.ndim();
  const int64_t M = trans_a ? a_shape[na - 1] : a_shape[na - 2], K = trans_a ? a_shape[na - 2] : a_shape[na - 1];
  const int64_t Kb = trans_b ? b_shape[nb - 1] : b_shape[nb - 2], N = trans_b ? b_shape[nb - 2] : b_shape[nb - 1];
  PM_CHECK(K == Kb, "matmul: expected b ", trans_b ? "(..., N, K)" : "(..., K, N)", " with K = ", K, " to match a ",
           a_shape, trans_a ? " (transposed)" : "", ", got b ", b_shape, trans_b ? " (transposed)" : "", " with K = ", Kb);
  const bool shared = nb == 2 && na > 2;
  if (!shared) {
    bool same = na == nb;
    for (int d = 0; same && d < na - 2; ++d) same = a_shape[d] == b_shape[d];
    PM_CHECK(same, "matmul: expected b with the batch dims of a ", a_shape, " (or a 2-d b shared by the batch), got ",
             b_shape);
  }
  const int64_t batch = a_shape.prod(0, na - 2);
  const int64_t lda = trans_a ? M : K, ldb = trans_b ? K : N;
  const int64_t stride_b = shared ? 0 : K * N;
  const bool fold = shared && !trans_a;  // batch folds into the rows of A and C
  Shape c_shape = a_shape;
  c_shape[na - 2] = M;
  c_shape[na - 1] = N;
  Tensor c = Tensor::empty(c_shape);
  if (fold)
    gemm(false, trans_b, batch * M, N, K, a.data(), K, b.data(), ldb, 0.0f, c.data(), N);
  else
    gemm_batched(batch, trans_a, trans_b, M, N, K, a.data(), lda, M * K, b.data(), ldb, stride_b, c.data(), N, M * N);

  const bool rec = needs_record(a, b);
  const Tensor b_saved = rec && a.requires_grad() ? b.detach() : Tensor();
  const Tensor a_saved = rec && b.requires_grad() ? a.detach() : Tensor();
  record(c, {&a, &b}, "matmul",
         [a_saved, b_saved, a_shape, b_shape, trans_a, trans_b, batch, M, N, K, lda, ldb, stride_b, fold, shared](
             const Tensor& d_c, Grads& g) {
           const float* dc = d_c.data();  // (batch, M, N)
           if (g.needs(0)) {
             Tensor d_a = Tensor::empty(a_shape);
             const float* bs = b_saved.data();
             if (!trans_a) {  // d_a (M, K) = d_c (M, N) · op(b)ᵀ
               if (fold)
                 gemm(false, !trans_b, batch * M, K, N, dc, N, bs, ldb, 0.0f, d_a.data(), K);
               else
                 gemm_batched(batch, false, !trans_b, M, K, N, dc, N, M * N, bs, ldb, stride_b, d_a.data(), K, M * K);
             } else {  // d_a (K, M) = op(b) (K, N) · d_cᵀ
               gemm_batched(batch, trans_b, true, K, M, N, bs, ldb, stride_b, dc, N, M * N, d_a.data(), M, K * M);
             }
             g.set(0, d_a);
           }
           if (g.needs(1)) {
             Tensor d_b = Tensor::empty(b_shape);
             const float* as = a_saved.data();
             // d_op(b) (K, N) = op(a)ᵀ · d_c; stored as its transpose d_cᵀ · op(a) when trans_b.
             auto one = [&](int64_t rows_m, const float* ai, const float* dci, float beta) {
               if (!trans_b)
                 gemm(!trans_a, false, K, N, rows_m, ai, lda, dci, N, beta, d_b.data(), N);
               else
                 gemm(true, trans_a, N, K, rows_m, dci, N, ai, lda, beta, d_b.data(), K);
             };
             if (fold) {
               one(batch * M, as, dc, 0.0f);  // the batch sum is the reduction over batch·M rows
             } else if (shared) {
               // Transposed A cannot fold: accumulate the batch in order (beta = 1 after the first).
               if (batch == 0) d_b.fill_(0.0f);
               for (int64_t i = 0; i < batch; ++i) one(M, as + i * M * K, dc + i * M * N, i == 0 ? 0.0f : 1.0f);
             } else if (!trans_b) {
               gemm_batched(batch, !trans_a, false, K, N, M, as, lda, M * K, dc, N, M * N, d_b.data(), N, K * N);
             } else {
               gemm_batched(batch, true, trans_a, N, K, M, dc, N, M * N, as, lda, M * K, d_b.data(), K, N * K);
             }
             g.set(1, d_b);
           }
         });
  return c;
}

}  // namespace pm
