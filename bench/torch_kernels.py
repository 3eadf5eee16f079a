#!/usr/bin/python3
"""PyTorch's side of bench/compare_kernels.sh: the kernels of bench/bench_kernels.cpp on the same
shapes, under the same benchmark names, one JSON object per line:
    {"name": "BM_sgemm/M:394/K:512/N:1024", "impl": "onednn", "GFLOP/s": 212.3, "time_us": 1946.1, ...}
GFLOP/s is timed the way Google Benchmark times bench_kernels: a mean over a window of calls.
Each shape is timed two ways:
  impl "torch":  the plain call (F.linear, torch.mm, torch.bmm). Debian's python3-torch sends fp32 GEMM
                 to the system BLAS, which on a stock install is the netlib reference: slow.
  impl "onednn": the same product through oneDNN (the mkldnn tensors of torch.utils.mkldnn), with the
                 weight reordered once up front as inference with to_mkldnn does. The peer worth beating.
  impl "bf16":   F.linear on bf16 operands (what autocast runs), under the name of our BM_gemm_bf16.
Not a test: it checks nothing about priormdm, it only times PyTorch.

Usage: bench/torch_kernels.py [--threads 2] [--reps 3] [--min-time 0.5] [--filter REGEX] [--impl all]
"""
import argparse
import json
import re
import time

import torch


def best_mean_time(fn, reps, min_seconds, max_seconds=4.0):
    """Seconds per call, measured as bench_kernels measures: the mean over a window of at least
    min_seconds of back-to-back calls, best of `reps` windows (the cores are shared, so the best
    window is the least disturbed one). Stops early after max_seconds: the netlib-BLAS path takes
    seconds per call on the big shape. Also returns the fastest single call."""
    fn()
    best_mean, best_call, start = float("inf"), float("inf"), time.perf_counter()
    for _ in range(reps):
        calls, t0 = 0, time.perf_counter()
        while True:
            t = time.perf_counter()
            fn()
            now = time.perf_counter()
            best_call = min(best_call, now - t)
            calls += 1
            if now - t0 >= min_seconds or now - start >= max_seconds:
                break
        best_mean = min(best_mean, (now - t0) / calls)
        if now - start >= max_seconds:
            break
    return best_mean, best_call


def mkldnn_linear(x, w):
    return torch._C._nn.mkldnn_linear(x, w, None)


def gemm_cases():
    """(name, impl, flops, fn): the GEMM section of bench_kernels.cpp."""
    g = torch.Generator().manual_seed(0)
    for m, k, n in [(394, 512, 1024), (394, 512, 1536), (12608, 512, 1024)]:
        flops = 2.0 * m * n * k
        x = torch.randn(m, k, generator=g)
        w = torch.randn(n, k, generator=g)  # (N, K): the linear-layer weight, C = x · wᵀ
        xm, wm = x.to_mkldnn(), w.to_mkldnn()
        yield f"BM_sgemm/M:{m}/K:{k}/N:{n}", "torch", flops, lambda x=x, w=w: torch.nn.functional.linear(x, w)
        yield f"BM_sgemm/M:{m}/K:{k}/N:{n}", "onednn", flops, lambda xm=xm, wm=wm: mkldnn_linear(xm, wm)
        # bf16 as autocast runs a linear: both operands bf16 (oneDNN; AMX or AVX512-BF16 where the CPU has them).
        xb, wb = x.bfloat16(), w.bfloat16()
        yield f"BM_gemm_bf16/M:{m}/K:{k}/N:{n}", "bf16", flops, lambda xb=xb, wb=wb: torch.nn.functional.linear(xb, wb)
        wt = w.t().contiguous()  # (K, N); oneDNN's linear reorders the weight anyway, so it has no nn variant
        yield f"BM_sgemm_nn/M:{m}/K:{k}/N:{n}", "torch", flops, lambda x=x, wt=wt: torch.mm(x, wt)
    b, m, k, n = 8, 197, 128, 197
    flops = 2.0 * b * m * n * k
    q = torch.randn(b, m, k, generator=g)
    kk = torch.randn(b, n, k, generator=g)
    yield f"BM_sgemm_batched/B:{b}/M:{m}/K:{k}/N:{n}", "torch", flops, lambda: torch.bmm(q, kk.transpose(1, 2))
    # oneDNN has no fp32 batched entry in this torch: one linear per item, operands converted up front.
    qm, km = [q[i].to_mkldnn() for i in range(b)], [kk[i].to_mkldnn() for i in range(b)]
    yield (f"BM_sgemm_batched/B:{b}/M:{m}/K:{k}/N:{n}", "onednn", flops,
           lambda: [mkldnn_linear(qm[i], km[i]) for i in range(b)])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=3, help="timing windows (best one reported)")
    ap.add_argument("--min-time", type=float, default=0.5, help="seconds per timing window")
    ap.add_argument("--filter", default=".")
    ap.add_argument("--impl", choices=["torch", "onednn", "bf16", "all"], default="all")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    with torch.no_grad():
        for name, impl, flops, fn in gemm_cases():
            if not re.search(args.filter, name) or args.impl not in ("all", impl):
                continue
            t, t_call = best_mean_time(fn, args.reps, args.min_time)
            print(json.dumps({"name": name, "impl": impl, "GFLOP/s": round(flops / t / 1e9, 2),
                              "time_us": round(t * 1e6, 1), "best_call_GFLOP/s": round(flops / t_call / 1e9, 2),
                              "threads": args.threads, "torch": torch.__version__}), flush=True)


if __name__ == "__main__":
    main()
