// Benchmarks of the fused ops: layer_norm, softmax and scaled_dot_product_attention, forward (eval,
// no tape) and forward + backward, on the shapes of the MDM encoder (T = 197 frames, D = 512) at
// inference (small batch) and training (large batch) sizes. bench/torch_ops.py times the same
// shapes in PyTorch under the same names. Each benchmark checks its result against the scalar
// reference (or a naive double implementation) before it times anything.
#include <benchmark/benchmark.h>

#include <cmath>
#include <vector>

#include "bench/common.h"
#include "tensor/autograd.h"
#include "tensor/kernels/norm.h"
#include "tensor/kernels/softmax.h"
#include "tensor/ops/attention.h"
#include "tensor/ops/norm.h"
#include "tensor/ops/softmax.h"
#include "tensor/random.h"

namespace pm {
namespace {

Tensor randn(const Shape& s, uint64_t seed, bool trainable = false) {
  Generator gen(seed);
  Tensor t = Tensor::randn(s, gen);
  t.set_requires_grad(trainable);
  return t;
}

benchmark::Counter rate(double per_iteration) {
  return benchmark::Counter(per_iteration, benchmark::Counter::kIsIterationInvariantRate);
}

// ---- layer_norm over (R, D) ----------------------------------------------------------------

void BM_layer_norm_fwd(benchmark::State& state) {
  const int64_t R = state.range(0), D = state.range(1);
  Tensor x = randn(Shape{R, D}, 1), w = randn(Shape{D}, 2), b = randn(Shape{D}, 3);
  {
    Tensor y = layer_norm(x, w, b);
    std::vector<float> want(R * D), mu(R), rs(R);
    kernels::layer_norm_forward_ref(x.data(), w.data(), b.data(), want.data(), mu.data(), rs.data(), R, D, 1e-5f);
    bench::check_close(y.data(), want.data(), R * D, 1e-5, "layer_norm forward");
  }
  NoGradGuard no_grad;
  for (auto _ : state) benchmark::DoNotOptimize(layer_norm(x, w, b).data());
  // Reads x, writes y (the row statistics and parameters are negligible).
  state.counters["GB/s"] = rate(2.0 * R * D * sizeof(float) * 1e-9);
}

void BM_layer_norm_fwd_bwd(benchmark::State& state) {
  const int64_t R = state.range(0), D = state.range(1);
  Tensor x = randn(Shape{R, D}, 1, true), w = randn(Shape{D}, 2, true), b = randn(Shape{D}, 3, true);
  Tensor seed = randn(Shape{R, D}, 4);
  {
    layer_norm(x, w, b).backward(seed);
    std::vector<float> y(R * D), mu(R), rs(R), dx(R * D), dw(D), db(D);
    kernels::layer_norm_forward_ref(x.data(), w.data(), b.data(), y.data(), mu.data(), rs.data(), R, D, 1e-5f);
    kernels::layer_norm_backward_ref(seed.data(), x.data(), mu.data(), rs.data(), w.data(), dx.data(), dw.data(),
                                     db.data(), R, D);
    bench::check_close(x.grad().data(), dx.data(), R * D, 1e-4, "layer_norm d_x");
    bench::check_close(w.grad().data(), dw.data(), D, 1e-4, "layer_norm d_weight");
    bench::check_close(b.grad().data(), db.data(), D, 1e-4, "layer_norm d_bias");
  }
  for (auto _ : state) {
    x.zero_grad(), w.zero_grad(), b.zero_grad();
    layer_norm(x, w, b).backward(seed);
  }
  // Forward: read x, write y. Backward: read d_y and x, write d_x (accumulated into x.grad: +1 r/w).
  state.counters["GB/s"] = rate(6.0 * R * D * sizeof(float) * 1e-9);
}

// ---- softmax over the last dim of (BH, T, T) -------------------------------------------------

void BM_softmax_fwd(benchmark::State& state) {
  const int64_t BH = state.range(0), T = state.range(1), n = BH * T * T;
  Tensor x = randn(Shape{BH, T, T}, 5);
  {
    Tensor y = softmax(x);
    std::vector<float> want(n);
    kernels::softmax_forward_ref(x.data(), want.data(), BH * T, T, 1, false);
    bench::check_close(y.data(), want.data(), n, 1e-5, "softmax forward");
  }
  NoGradGuard no_grad;
  for (auto _ : state) benchmark::DoNotOptimize(softmax(x).data());
  state.counters["GB/s"] = rate(2.0 * n * sizeof(float) * 1e-9);  // read x, write y
}

void BM_softmax_fwd_bwd(benchmark::State& state) {
  const int64_t BH = state.range(0), T = state.range(1), n = BH * T * T;
  Tensor x = randn(Shape{BH, T, T}, 5, true);
  Tensor seed = randn(Shape{BH, T, T}, 6);
  {
    Tensor y = softmax(x);
    std::vector<float> p(y.data(), y.data() + n), dx(n);
    y.backward(seed);
    kernels::softmax_backward_ref(p.data(), seed.data(), dx.data(), BH * T, T, 1, false);
    bench::check_close(x.grad().data(), dx.data(), n, 1e-5, "softmax d_x");
  }
  for (auto _ : state) {
    x.zero_grad();
    softmax(x).backward(seed);
  }
  // Forward: read x, write p. Backward: read p and d_y, write d_x (accumulated into x.grad).
  state.counters["GB/s"] = rate(6.0 * n * sizeof(float) * 1e-9);
}

// ---- attention, B × H heads of T × E ---------------------------------------------------------

// One head (index bh) of softmax(q kᵀ / sqrt(E)) v in double; also d_v = Pᵀ d_o when d_o is given.
void naive_head(const Tensor& q, const Tensor& k, const Tensor& v, int64_t bh, const float* d_o,
                std::vector<float>& out, std::vector<float>& d_v) {
  const int64_t T = q.size(2), E = q.size(3);
  const float* qh = q.data() + bh * T * E;
  const float* kh = k.data() + bh * T * E;
  const float* vh = v.data() + bh * T * E;
  std::vector<double> o(T * E, 0.0), dv(T * E, 0.0), s(T);
  for (int64_t i = 0; i < T; ++i) {
    double m = -INFINITY, z = 0.0;
    for (int64_t j = 0; j < T; ++j) {
      double acc = 0.0;
      for (int64_t e = 0; e < E; ++e) acc += static_cast<double>(qh[i * E + e]) * kh[j * E + e];
      s[j] = acc / std::sqrt(static_cast<double>(E));
      m = std::max(m, s[j]);
    }
    for (int64_t j = 0; j < T; ++j) z += std::exp(s[j] - m);
    for (int64_t j = 0; j < T; ++j) {
      const double p = std::exp(s[j] - m) / z;
      for (int64_t e = 0; e < E; ++e) {
        o[i * E + e] += p * vh[j * E + e];
        if (d_o) dv[j * E + e] += p * d_o[(bh * T + i) * E + e];
      }
    }
  }
  out.assign(o.begin(), o.end());
  d_v.assign(dv.begin(), dv.end());
}

// Checks the first and the last head against the naive reference (all heads would take seconds).
void check_attention(const Tensor& q, const Tensor& k, const Tensor& v, const Tensor& out, const Tensor& d_o) {
  const int64_t BH = q.size(0) * q.size(1), T = q.size(2), E = q.size(3);
  for (int64_t bh : {int64_t{0}, BH - 1}) {
    std::vector<float> want, want_dv;
    naive_head(q, k, v, bh, d_o.defined() ? d_o.data() : nullptr, want, want_dv);
    bench::check_close(out.data() + bh * T * E, want.data(), T * E, 1e-5, "attention forward");
    if (d_o.defined()) bench::check_close(v.grad().data() + bh * T * E, want_dv.data(), T * E, 1e-5, "attention d_v");
  }
}

void BM_attention_fwd(benchmark::State& state) {
  const int64_t B = state.range(0), H = state.range(1), T = state.range(2), E = state.range(3);
  Tensor q = randn(Shape{B, H, T, E}, 7), k = randn(Shape{B, H, T, E}, 8), v = randn(Shape{B, H, T, E}, 9);
  check_attention(q, k, v, scaled_dot_product_attention(q, k, v), Tensor());
  NoGradGuard no_grad;
  for (auto _ : state) benchmark::DoNotOptimize(scaled_dot_product_attention(q, k, v).data());
  state.counters["GFLOP/s"] = rate(4.0 * B * H * T * T * E * 1e-9);  // q kᵀ and P v
}

void BM_attention_fwd_bwd(benchmark::State& state) {
  const int64_t B = state.range(0), H = state.range(1), T = state.range(2), E = state.range(3);
  Tensor q = randn(Shape{B, H, T, E}, 7, true), k = randn(Shape{B, H, T, E}, 8, true);
  Tensor v = randn(Shape{B, H, T, E}, 9, true);
  Tensor seed = randn(Shape{B, H, T, E}, 10);
  {
    Tensor out = scaled_dot_product_attention(q, k, v);
    out.backward(seed);
    check_attention(q, k, v, out, seed);
  }
  for (auto _ : state) {
    q.zero_grad(), k.zero_grad(), v.zero_grad();
    scaled_dot_product_attention(q, k, v).backward(seed);
  }
  // Forward 2 GEMMs, backward 4 (d_v, d_P, d_q, d_k), each 2·B·H·T²·E.
  state.counters["GFLOP/s"] = rate(12.0 * B * H * T * T * E * 1e-9);
}

BENCHMARK(BM_layer_norm_fwd)->ArgNames({"R", "D"})->Args({394, 512})->Args({12608, 512})->UseRealTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_layer_norm_fwd_bwd)->ArgNames({"R", "D"})->Args({394, 512})->Args({12608, 512})->UseRealTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_softmax_fwd)->ArgNames({"BH", "T"})->Args({8, 197})->Args({256, 197})->UseRealTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_softmax_fwd_bwd)->ArgNames({"BH", "T"})->Args({8, 197})->Args({256, 197})->UseRealTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_attention_fwd)->ArgNames({"B", "H", "T", "E"})->Args({2, 4, 197, 128})->Args({64, 4, 197, 128})->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_attention_fwd_bwd)->ArgNames({"B", "H", "T", "E"})->Args({2, 4, 197, 128})->Args({64, 4, 197, 128})->UseRealTime()->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace pm

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  pm::bench::add_context();
  benchmark::RunSpecifiedBenchmarks();
}
