// Google Benchmark for the tensor kernels, on the shapes the models run. Each benchmark checks its
// result before it times anything and reports a throughput counter; bench/compare_kernels.sh puts
// the numbers beside PyTorch's (bench/torch_kernels.py) under the same names.
// Not here: whole-model timings.
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "bench/common.h"
#include "tensor/check.h"
#include "tensor/kernels/gemm.h"
#include "tensor/kernels/gemm_bf16.h"
#include "tensor/random.h"

namespace {

// =============================================================================================
// GEMM. C (M, N) = A (M, K) · op(B), the linear-layer layout: B is the weight (N, K), so trans_b.
// BM_sgemm: trans_b (x · Wᵀ, PyTorch's F.linear); BM_sgemm_nn: B stored (K, N);
// BM_sgemm_batched: attention scores Q·Kᵀ per (batch·head), Q and K (T, Dh).

std::vector<float> gemm_randn(int64_t n, uint64_t seed) {
  std::vector<float> v(static_cast<size_t>(n));
  pm::Generator g(seed);
  g.normal(v.data(), n);
  return v;
}

std::string gemm_label(const char* what, int64_t M, int64_t K, int64_t N) {
  return std::string(what) + " M=" + std::to_string(M) + " K=" + std::to_string(K) + " N=" + std::to_string(N);
}

// Checks `samples` entries of C (all of them when samples ≥ M·N) against a double dot product,
// relative to Σ|a||b| (the scale float rounding acts on; see tests/tensor/test_gemm.cpp).
void gemm_check(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, const float* A, const float* B, const float* C,
                int64_t samples, const std::string& what) {
  const bool all = samples >= M * N;
  pm::Generator g(99);
  double worst = 0.0;
  for (int64_t s = 0; s < (all ? M * N : samples); ++s) {
    const int64_t idx = all ? s : static_cast<int64_t>(g.next_u64() % static_cast<uint64_t>(M * N));
    const int64_t i = idx / N, j = idx % N;
    double dot = 0.0, scale = 1e-30;
    for (int64_t k = 0; k < K; ++k) {
      const double p = static_cast<double>(trans_a ? A[k * M + i] : A[i * K + k]) * (trans_b ? B[j * K + k] : B[k * N + j]);
      dot += p;
      scale += std::abs(p);
    }
    worst = std::max(worst, std::abs(C[i * N + j] - dot) / scale);
  }
  // Float32 over K terms: ~sqrt(K)·eps relative to Σ|a||b| ≈ 1e-6 for K = 512; a bug is O(1/sqrt(K)).
  PM_CHECK(worst <= 1e-5, what, ": result check failed before timing: relative error ", worst);
}

void run_sgemm_bench(benchmark::State& state, bool trans_a, bool trans_b) {
  const int64_t M = state.range(0), K = state.range(1), N = state.range(2);
  const std::vector<float> a = gemm_randn(M * K, 1), b = gemm_randn(K * N, 2);
  std::vector<float> c(static_cast<size_t>(M * N));
  const int64_t lda = trans_a ? M : K, ldb = trans_b ? K : N;
  try {
    pm::kernels::sgemm(trans_a, trans_b, M, N, K, 1.0f, a.data(), lda, b.data(), ldb, 0.0f, c.data(), N);
    // The full check for the layer shapes; a sample of 2000 entries for the 12608-row ones.
    gemm_check(trans_a, trans_b, M, N, K, a.data(), b.data(), c.data(), M * N * K <= 1'100'000'000 ? M * N : 2000,
               gemm_label("sgemm", M, K, N));
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  for (auto _ : state) {
    pm::kernels::sgemm(trans_a, trans_b, M, N, K, 1.0f, a.data(), lda, b.data(), ldb, 0.0f, c.data(), N);
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  // Counter value in units of 1e9 flop, divided by seconds per iteration: GFLOP/s as printed.
  state.counters["GFLOP/s"] = benchmark::Counter(2e-9 * static_cast<double>(M) * N * K,
                                                 benchmark::Counter::kIsIterationInvariantRate);
}

void BM_sgemm(benchmark::State& state) { run_sgemm_bench(state, false, true); }
void BM_sgemm_nn(benchmark::State& state) { run_sgemm_bench(state, false, false); }
// A linear layer's weight gradient in training, dW (out, in) = dYᵀ (out, rows) · X (rows, in):
// the reduction runs over the batch's 12,608 rows, and op(A) is read transposed.
void BM_sgemm_tn(benchmark::State& state) { run_sgemm_bench(state, true, false); }

void gemm_shapes(benchmark::internal::Benchmark* b) {
  b->ArgNames({"M", "K", "N"});
  b->Args({394, 512, 1024});    // MDM linear, 2 × 197 tokens, width 512 → 1024
  b->Args({394, 512, 1536});    // fused QKV projection
  b->Args({12608, 512, 1024});  // 64 × 197 tokens: a training batch
  b->UseRealTime()->Unit(benchmark::kMicrosecond);
}
BENCHMARK(BM_sgemm)->Apply(gemm_shapes);
BENCHMARK(BM_sgemm_nn)->Apply(gemm_shapes);
BENCHMARK(BM_sgemm_tn)
    ->ArgNames({"M", "K", "N"})
    ->Args({1024, 12608, 512})  // the first feed-forward layer's weight gradient at batch 64
    ->Args({512, 12608, 1024})  // the second's
    ->UseRealTime()
    ->Unit(benchmark::kMicrosecond);

// The bf16 inference GEMM (AVX512-BF16; weight packed once, outside the timing), x · Wᵀ. Checked
// against the fp32 product: bf16 operands put it about 0.3 % off normwise; a bug is O(1).
void BM_gemm_bf16(benchmark::State& state) {
  const int64_t M = state.range(0), K = state.range(1), N = state.range(2);
  if (!pm::kernels::bf16_supported()) {
    state.SkipWithError("no AVX512-BF16 on this CPU");
    return;
  }
  const std::vector<float> a = gemm_randn(M * K, 1), w = gemm_randn(K * N, 2);
  std::vector<float> c(static_cast<size_t>(M * N)), ref(c.size());
  const pm::kernels::PackedBf16 packed(w.data(), N, K, K);
  try {
    pm::kernels::gemm_bf16(M, a.data(), K, packed, 0.0f, c.data(), N);
    pm::kernels::sgemm(false, true, M, N, K, 1.0f, a.data(), K, w.data(), K, 0.0f, ref.data(), N);
    double err = 0, norm = 0;
    for (size_t i = 0; i < c.size(); ++i) err += (c[i] - ref[i]) * (c[i] - ref[i]), norm += ref[i] * ref[i];
    PM_CHECK(std::sqrt(err / norm) < 1e-2, gemm_label("gemm_bf16", M, K, N),
             ": result check failed before timing: normwise error ", std::sqrt(err / norm));
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  for (auto _ : state) {
    pm::kernels::gemm_bf16(M, a.data(), K, packed, 0.0f, c.data(), N);
    benchmark::DoNotOptimize(c.data());
    benchmark::ClobberMemory();
  }
  state.counters["GFLOP/s"] = benchmark::Counter(2e-9 * static_cast<double>(M) * N * K,
                                                 benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_gemm_bf16)->Apply(gemm_shapes);

void BM_sgemm_batched(benchmark::State& state) {
  const int64_t batch = state.range(0), M = state.range(1), K = state.range(2), N = state.range(3);
  const std::vector<float> q = gemm_randn(batch * M * K, 3), k = gemm_randn(batch * N * K, 4);
  std::vector<float> s(static_cast<size_t>(batch * M * N));
  auto run = [&] {
    pm::kernels::sgemm_batched(batch, false, true, M, N, K, 1.0f, q.data(), K, M * K, k.data(), K, N * K, 0.0f,
                               s.data(), N, M * N);
  };
  try {
    run();
    for (int64_t i = 0; i < batch; ++i)
      gemm_check(false, true, M, N, K, q.data() + i * M * K, k.data() + i * N * K, s.data() + i * M * N, M * N,
                 gemm_label("sgemm_batched", M, K, N));
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  for (auto _ : state) {
    run();
    benchmark::DoNotOptimize(s.data());
    benchmark::ClobberMemory();
  }
  state.counters["GFLOP/s"] = benchmark::Counter(2e-9 * static_cast<double>(batch) * M * N * K,
                                                 benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_sgemm_batched)
    ->ArgNames({"B", "M", "K", "N"})
    ->Args({8, 197, 128, 197})  // QKᵀ: 8 (batch·heads) × (197 × 128) · (128 × 197)
    ->UseRealTime()
    ->Unit(benchmark::kMicrosecond);

// ============================================================================================= end GEMM

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  pm::bench::add_context();
  benchmark::RunSpecifiedBenchmarks();
}
