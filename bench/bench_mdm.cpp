// Google Benchmark for the full-size MDM denoiser (D 512, 8 layers, 4 heads, ff 1024, F 263,
// T 196): one eval-mode forward at batch 2 (one CFG pair), 20 and 64, and one training step
// (forward, backward, AdamW) at batch 64. bench/compare_mdm.sh runs PyTorch's
// ../shared/peer/torch_mdm_step.py beside it and prints the ratios.
// Before timing, each benchmark checks its forward: finite, identical on a second run, and row 0
// equal (to 1e-5) to row 0 of a batch-1 forward of the same input (batches must not mix).
#include <benchmark/benchmark.h>

#include <cmath>

#include "bench/common.h"
#include "nn/mdm.h"
#include "nn/optim.h"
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
  for (auto _ : state) benchmark::DoNotOptimize(s.model.forward(s.x, s.t, s.text, s.uncond).data());
  state.counters["GFLOP/s"] =
      benchmark::Counter(1e-9 * forward_flops(state.range(0)), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_mdm_forward)->ArgName("B")->Arg(2)->Arg(20)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_mdm_train_step(benchmark::State& state) {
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
}
BENCHMARK(BM_mdm_train_step)->ArgName("B")->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  pm::bench::add_context();
  benchmark::RunSpecifiedBenchmarks();
}
