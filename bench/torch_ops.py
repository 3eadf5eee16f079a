#!/usr/bin/python3
"""PyTorch peer of bench/bench_ops.cpp: the same ops on the same shapes, under the same benchmark
names, printed as JSON lines {"name", "ms", and "GB/s" or "GFLOP/s"} with the same byte and flop
counts as the C++ counters. Runs on the CPU with 2 threads, like the C++ side.

Usage: /usr/bin/python3 bench/torch_ops.py [--min-time SECONDS] [--filter SUBSTRING]
"""
import argparse
import json
import math
import time

import torch
import torch.nn.functional as F


def attention(q, k, v):
    # F.scaled_dot_product_attention exists from torch 2.0; Debian's 1.13 gets the explicit math.
    if hasattr(F, "scaled_dot_product_attention"):
        return F.scaled_dot_product_attention(q, k, v)
    s = torch.matmul(q, k.transpose(-2, -1)) * (1.0 / math.sqrt(q.shape[-1]))
    return torch.matmul(torch.softmax(s, dim=-1), v)


def timed(fn, min_time):
    fn()  # warm up (allocator, thread pool)
    iters, elapsed = 0, 0.0
    start = time.perf_counter()
    while elapsed < min_time or iters < 1:
        fn()
        iters += 1
        elapsed = time.perf_counter() - start
    return elapsed / iters


def report(name, seconds, key, per_iter):
    print(json.dumps({"name": name, "ms": round(seconds * 1e3, 4), key: round(per_iter / seconds, 3)}), flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--min-time", type=float, default=0.5)
    ap.add_argument("--filter", default="")
    args = ap.parse_args()
    torch.set_num_threads(2)
    torch.manual_seed(0)
    cases = []

    for r, d in [(394, 512), (12608, 512)]:
        x, w, b = torch.randn(r, d), torch.randn(d), torch.randn(d)
        xg, wg, bg = (t.clone().requires_grad_(True) for t in (x, w, b))
        seed = torch.randn(r, d)

        def ln_fwd(x=x, w=w, b=b, d=d):
            with torch.no_grad():
                F.layer_norm(x, (d,), w, b)

        def ln_bwd(x=xg, w=wg, b=bg, d=d, seed=seed):
            for t in (x, w, b):
                t.grad = None
            F.layer_norm(x, (d,), w, b).backward(seed)

        cases.append((f"BM_layer_norm_fwd/R:{r}/D:{d}/real_time", ln_fwd, "GB/s", 2.0 * r * d * 4 * 1e-9))
        cases.append((f"BM_layer_norm_fwd_bwd/R:{r}/D:{d}/real_time", ln_bwd, "GB/s", 6.0 * r * d * 4 * 1e-9))

    for bh, t in [(8, 197), (256, 197)]:
        x = torch.randn(bh, t, t)
        xg = x.clone().requires_grad_(True)
        seed = torch.randn(bh, t, t)
        n = bh * t * t

        def sm_fwd(x=x):
            with torch.no_grad():
                torch.softmax(x, dim=-1)

        def sm_bwd(x=xg, seed=seed):
            x.grad = None
            torch.softmax(x, dim=-1).backward(seed)

        cases.append((f"BM_softmax_fwd/BH:{bh}/T:{t}/real_time", sm_fwd, "GB/s", 2.0 * n * 4 * 1e-9))
        cases.append((f"BM_softmax_fwd_bwd/BH:{bh}/T:{t}/real_time", sm_bwd, "GB/s", 6.0 * n * 4 * 1e-9))

    for b, h, t, e in [(2, 4, 197, 128), (64, 4, 197, 128)]:
        q, k, v = (torch.randn(b, h, t, e) for _ in range(3))
        qg, kg, vg = (x.clone().requires_grad_(True) for x in (q, k, v))
        seed = torch.randn(b, h, t, e)
        flops = 4.0 * b * h * t * t * e * 1e-9

        def at_fwd(q=q, k=k, v=v):
            with torch.no_grad():
                attention(q, k, v)

        def at_bwd(q=qg, k=kg, v=vg, seed=seed):
            for x in (q, k, v):
                x.grad = None
            attention(q, k, v).backward(seed)

        cases.append((f"BM_attention_fwd/B:{b}/H:{h}/T:{t}/E:{e}/real_time", at_fwd, "GFLOP/s", flops))
        cases.append((f"BM_attention_fwd_bwd/B:{b}/H:{h}/T:{t}/E:{e}/real_time", at_bwd, "GFLOP/s", 3.0 * flops))

    for name, fn, key, per_iter in cases:
        if args.filter in name:
            report(name, timed(fn, args.min_time), key, per_iter)


if __name__ == "__main__":
    main()
