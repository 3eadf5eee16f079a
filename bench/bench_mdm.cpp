// Google Benchmark for the full-size MDM denoiser (D 512, 8 layers, 4 heads, ff 1024, F 263,
// T 196): one eval-mode forward at batch 2 (one CFG pair), 20 and 64, and one training step
// (forward, backward, AdamW) at batch 64; and one ComMDM training step at batch 64 (both persons
// through the frozen prior, the communication block forward and backward for person 0, AdamW on the
// block); and CLIP ViT-B/32's text tower encoding a batch of prompts (once per prompt per run, so
// not on the sampling path, but what a user waits for before step one). bench/compare runs the PyTorch and ONNX Runtime peers beside it and prints the ratios.
// Each benchmark reports the process's peak resident memory (peak_RSS_MB): run one per process
// (bench/compare does) for a per-benchmark figure.
// Before timing, each benchmark checks its forward: finite, identical on a second run, and row 0
// equal (to 1e-5) to row 0 of a batch-1 forward of the same input (batches must not mix).
#include <benchmark/benchmark.h>

#include <sys/resource.h>

#include <chrono>
#include <cmath>

#include "bench/common.h"
#include "nn/clip.h"
#include "nn/commdm.h"
#include "nn/mdm.h"
#include "nn/optim.h"
#include "tensor/kernels/gemm_bf16.h"
#include "tensor/ops.h"

namespace {

constexpr int64_t kT = 196, kF = 263;

struct Setup {
  explicit Setup(int64_t B) : init(1), model(pm::nn::MdmConfig{}, init) {
    pm::Generator g(2);
    x = pm::Tensor::randn(pm::Shape{B, kT, kF}, g);
    text = pm::Tensor::randn(pm::Shape{B, 512}, g);
    std::vector<int64_t> ts(B);
    for (int64_t b = 0; b < B; ++b) ts[b] = (b * 37) % 1000;
    t = pm::IndexTensor(pm::Shape{B}, ts);
    uncond.assign(B, 0);
    for (int64_t b = 1; b < B; b += 2) uncond[b] = 1;  // CFG pairs: cond and uncond rows
  }
  pm::Generator init;
  pm::nn::Mdm model;
  pm::Tensor x, text;
  pm::IndexTensor t;
  std::vector<uint8_t> uncond;
};

// Multiply-adds of one forward, times 2: linear layers plus the two attention products.
double forward_flops(int64_t B) {
  const double S = kT + 1, D = 512, FF = 1024, L = 8;
  const double per_layer = 2 * S * D * 3 * D + 2 * S * D * D + 2 * 2 * S * D * FF + 2 * 2 * S * S * D;
  return B * (L * per_layer + 2 * kT * kF * D * 2 + 2 * 2 * D * D + 2 * 512 * D);
}

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

// Times each iteration of f and reports the fastest as best_ms: ONNX Runtime's peer reports the
// best of its runs, so bench/compare sets this beside it (and the mean beside PyTorch's mean).
template <class F>
void timed_loop(benchmark::State& state, F&& f) {
  double best = INFINITY;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    f();
    best = std::min(best, std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  state.counters["best_ms"] = best;
}

void check_forward(Setup& s) {
  pm::NoGradGuard no_grad;
  pm::Tensor a = s.model.forward(s.x, s.t, s.text, s.uncond), b = s.model.forward(s.x, s.t, s.text, s.uncond);
  for (int64_t i = 0; i < a.numel(); ++i) {
    PM_CHECK(std::isfinite(a.data()[i]), "MDM forward: non-finite output at ", i);
    PM_CHECK(a.data()[i] == b.data()[i], "MDM forward: two runs differ at ", i);
  }
  pm::Tensor one = s.model.forward(s.x.narrow(0, 0, 1), pm::IndexTensor(pm::Shape{1}, {s.t.values[0]}),
                                   s.text.narrow(0, 0, 1), {s.uncond[0]});
  pm::bench::check_close(one.data(), a.data(), static_cast<long>(one.numel()), 1e-5, "MDM forward row 0");
}

void BM_mdm_forward(benchmark::State& state) {
  Setup s(state.range(0));
  s.model.eval();
  try {
    check_forward(s);
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  pm::NoGradGuard no_grad;
  // As a sampler runs it: inside a PrecisionScope (fp32 here), each weight packed on the first
  // forward (untimed) and reused; the bits are those of the unpacked forward, checked.
  const pm::Tensor plain = s.model.forward(s.x, s.t, s.text, s.uncond);
  const pm::PrecisionScope scope;
  if (s.model.forward(s.x, s.t, s.text, s.uncond).to_vector() != plain.to_vector()) {
    state.SkipWithError("MDM forward: packed weights changed the bits");
    return;
  }
  timed_loop(state, [&] { benchmark::DoNotOptimize(s.model.forward(s.x, s.t, s.text, s.uncond).data()); });
  state.counters["GFLOP/s"] =
      benchmark::Counter(1e-9 * forward_flops(state.range(0)), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["peak_RSS_MB"] = peak_rss_mb();
}
BENCHMARK(BM_mdm_forward)->ArgName("B")->Arg(2)->Arg(20)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();

// The same forward on the bf16 inference path (--precision bf16): the weights are packed on the
// first forward inside the scope (untimed), as a sampler packs them once for all its steps.
// Checked first: within 1e-2 (normwise, relative to max |x0|) of the fp32 forward.
void BM_mdm_forward_bf16(benchmark::State& state) {
  if (!pm::kernels::bf16_supported()) {
    state.SkipWithError("no AVX512-BF16 on this CPU");
    return;
  }
  Setup s(state.range(0));
  s.model.eval();
  pm::NoGradGuard no_grad;
  const pm::Tensor fp32 = s.model.forward(s.x, s.t, s.text, s.uncond);
  pm::set_inference_precision(pm::Precision::kBf16);
  {
    const pm::PrecisionScope scope;
    try {
      const pm::Tensor y = s.model.forward(s.x, s.t, s.text, s.uncond);
      pm::bench::check_close(y.data(), fp32.data(), static_cast<long>(y.numel()), 1e-2, "MDM bf16 forward vs fp32");
      timed_loop(state, [&] { benchmark::DoNotOptimize(s.model.forward(s.x, s.t, s.text, s.uncond).data()); });
    } catch (const std::exception& e) {
      state.SkipWithError(e.what());
    }
  }
  pm::set_inference_precision(pm::Precision::kFp32);
  state.counters["GFLOP/s"] =
      benchmark::Counter(1e-9 * forward_flops(state.range(0)), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["peak_RSS_MB"] = peak_rss_mb();
}
BENCHMARK(BM_mdm_forward_bf16)->ArgName("B")->Arg(2)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();

// precision: the linear layers' three products (TrainPrecisionScope, train prior --precision);
// master weights, AdamW and everything else stay fp32.
void mdm_train_step(benchmark::State& state, pm::Precision precision) {
  if (precision == pm::Precision::kBf16 && !pm::kernels::bf16_supported()) {
    state.SkipWithError("no AVX512-BF16 on this CPU");
    return;
  }
  const pm::TrainPrecisionScope scope(precision);
  Setup s(state.range(0));
  pm::Generator drop(3);
  s.model.set_generator(&drop);
  pm::nn::FlatParameters flat = pm::nn::flatten_parameters(s.model);
  pm::nn::AdamW opt(flat, {});
  pm::Generator g(4);
  pm::Tensor target = pm::Tensor::randn(s.x.shape(), g);
  try {
    s.model.eval();
    check_forward(s);
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  s.model.train();
  auto step = [&] {
    flat.zero_grad();
    pm::Tensor loss = pm::mse_loss(s.model.forward(s.x, s.t, s.text), target);
    loss.backward();
    opt.step();
    benchmark::DoNotOptimize(flat.values.data());
  };
  step();  // warm-up: the first step faults in every activation buffer (PyTorch's peer warms up twice)
  for (auto _ : state) step();
  // Forward plus a backward of about twice its work.
  state.counters["GFLOP/s"] =
      benchmark::Counter(3e-9 * forward_flops(state.range(0)), benchmark::Counter::kIsIterationInvariantRate);
  state.counters["peak_RSS_MB"] = peak_rss_mb();
}
void BM_mdm_train_step(benchmark::State& state) { mdm_train_step(state, pm::Precision::kFp32); }
void BM_mdm_train_step_bf16(benchmark::State& state) { mdm_train_step(state, pm::Precision::kBf16); }
BENCHMARK(BM_mdm_train_step)->ArgName("B")->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);
BENCHMARK(BM_mdm_train_step_bf16)->ArgName("B")->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);

// ComMDM (split 8, in_both_out_cur, 2 block layers) on the full-size prior: train_commdm's step,
// in `prior` precision for the frozen prior's linear layers and the block's (train commdm
// --prior-precision and --precision: bf16 is both, as PyTorch's autocast runs everything in bf16).
void commdm_train_step(benchmark::State& state, pm::Precision prior) {
  const int64_t B = state.range(0);
  if (prior == pm::Precision::kBf16 && !pm::kernels::bf16_supported()) {
    state.SkipWithError("no AVX512-BF16 on this CPU");
    return;
  }
  const pm::PrecisionScope scope(prior);
  const pm::TrainPrecisionScope train_scope(prior);
  pm::Generator init(1), g(2), drop(3);
  pm::nn::ComMdmConfig c;
  pm::nn::ComMdm model(c, init);
  model.set_generator(&drop);
  model.train();
  pm::nn::FlatParameters flat = pm::nn::flatten_parameters(*model.multi_person);
  pm::nn::AdamW opt(flat, {});
  const pm::Tensor x = pm::Tensor::randn(pm::Shape{B, kT + 1, kF}, g), other = pm::Tensor::randn(x.shape(), g),
                   target = pm::Tensor::randn(x.shape(), g), text = pm::Tensor::randn(pm::Shape{B, 512}, g);
  std::vector<int64_t> ts(B);
  for (int64_t b = 0; b < B; ++b) ts[b] = (b * 37) % 1000;
  const pm::IndexTensor t(pm::Shape{B}, ts);
  auto step = [&] {
    flat.zero_grad();
    pm::Tensor loss = pm::mse_loss(model.forward_persons({x, other}, t, text, {}, {0})[0], target);
    loss.backward();
    opt.step();
    return loss.item();
  };
  try {
    // Before timing: only the block learns (the frozen prior's weights stay), and the loss is finite.
    auto prior_weight = [&] {
      for (const auto& [key, v] : model.state_dict())
        if (key == "seqTransEncoder_start.layers.0.linear1.weight") return v.to_vector();
      throw pm::Error("ComMDM step: no seqTransEncoder_start.layers.0.linear1.weight");
    };
    const std::vector<float> frozen = prior_weight();
    PM_CHECK(std::isfinite(step()), "ComMDM step: non-finite loss");
    PM_CHECK(prior_weight() == frozen, "ComMDM step: the frozen prior changed");
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  for (auto _ : state) benchmark::DoNotOptimize(step());
  // Two persons' prior forwards (no backward), the block (2 layers of T+2 tokens, and the
  // 2D -> D aggregation) forward and backward, and person 0's output_process forward and backward.
  const double S = kT + 2, D = 512, FF = 1024;
  const double block = B * (2 * (2 * S * D * 3 * D + 2 * S * D * D + 2 * 2 * S * D * FF + 2 * 2 * S * S * D) +
                            2 * (S - 1) * 2 * D * D);
  const double out = B * 2 * kT * D * kF;
  const double flops = 2 * (forward_flops(B) - B * 2 * kT * kF * D) + 3 * (block + out);
  state.counters["GFLOP/s"] = benchmark::Counter(1e-9 * flops, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["peak_RSS_MB"] = peak_rss_mb();
}
void BM_commdm_train_step(benchmark::State& state) { commdm_train_step(state, pm::Precision::kFp32); }
void BM_commdm_train_step_bf16(benchmark::State& state) { commdm_train_step(state, pm::Precision::kBf16); }
BENCHMARK(BM_commdm_train_step)->ArgName("B")->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);
BENCHMARK(BM_commdm_train_step_bf16)->ArgName("B")->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);

// CLIP ViT-B/32's text tower (width 512, 12 layers, 8 heads, QuickGELU) on B prompts of L tokens
// (MDM's HumanML3D context is 22, so encode() runs at most 22 positions). Checked first: finite, and
// row 0 equal (to 1e-5) to a batch-1 forward of the same ids.
void BM_clip_encode(benchmark::State& state) {
  const int64_t B = state.range(0), L = 22;
  pm::Generator init(3);
  const pm::nn::ClipTextModel clip(pm::nn::ClipTextConfig{}, init);
  std::vector<int64_t> ids(B * L);
  for (int64_t b = 0; b < B; ++b)
    for (int64_t l = 0; l < L; ++l) ids[b * L + l] = l == 0 ? 49406 : l == L - 1 ? 49407 : (b * 131 + l * 977) % 49000;
  const pm::IndexTensor tok(pm::Shape{B, L}, ids);
  pm::NoGradGuard no_grad;
  try {
    const pm::Tensor a = clip.forward(tok);
    for (int64_t i = 0; i < a.numel(); ++i) PM_CHECK(std::isfinite(a.data()[i]), "CLIP: non-finite output at ", i);
    const pm::Tensor one = clip.forward(pm::IndexTensor(pm::Shape{1, L}, std::vector<int64_t>(ids.begin(), ids.begin() + L)));
    pm::bench::check_close(one.data(), a.data(), static_cast<long>(one.numel()), 1e-5, "CLIP row 0");
  } catch (const std::exception& e) {
    state.SkipWithError(e.what());
    return;
  }
  timed_loop(state, [&] { benchmark::DoNotOptimize(clip.forward(tok).data()); });
  const double W = 512, per_token = 12 * (2 * W * 3 * W + 2 * W * W + 2 * 2 * W * 4 * W + 2 * 2 * L * W);
  state.counters["GFLOP/s"] =
      benchmark::Counter(1e-9 * (B * L * per_token + B * 2 * W * W), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_clip_encode)->ArgName("B")->Arg(1)->Arg(32)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  pm::bench::add_context();
  benchmark::RunSpecifiedBenchmarks();
}
