#!/usr/bin/python3
"""PyTorch's side of bench/compare for the training steps ../shared/peer/torch_mdm_step.py leaves out:
the MDM training step under bf16 autocast, and the ComMDM training step (two persons through a frozen
MDM-shaped prior, the communication block trained) in fp32 and bf16 autocast. The model is the peer's
MDMish (D 512, ff 1024, 8 layers, 4 heads, F 263, T 196); the block is ComMDM's (split 8,
in_both_out_cur: aggregation 1024 -> 512, canon_agg 8 -> 512, a 2-layer post-norm encoder with
4 heads and ff 1024, canon_out 512 -> 4), as bench/bench_mdm.cpp's BM_commdm_train_step.
Prints one line per measurement:  <name>: <ms> ms   and, with --memory, only the process's peak
resident memory after the one named step (run it in a fresh process per step).

Usage: bench/torch_steps.py [--threads 2] [--only mdm_bf16|commdm|commdm_bf16|mdm] [--memory]
"""
import argparse
import contextlib
import resource
import time

import torch

D, FF, L, H, F, N = 512, 1024, 8, 4, 263, 196


class MDMish(torch.nn.Module):
    def __init__(s):
        super().__init__()
        s.inp = torch.nn.Linear(F, D)
        s.t1 = torch.nn.Linear(D, D)
        s.t2 = torch.nn.Linear(D, D)
        s.txt = torch.nn.Linear(512, D)
        s.enc = torch.nn.TransformerEncoder(torch.nn.TransformerEncoderLayer(D, H, FF, 0.1, "gelu"), L)
        s.out = torch.nn.Linear(D, F)

    def start(s, x, temb, txt):
        cond = s.t2(torch.nn.functional.silu(s.t1(temb))) + s.txt(txt)
        return s.enc(torch.cat([cond[None], s.inp(x)], 0).float())  # (N+1, B, D)

    def forward(s, x, temb, txt):
        return s.out(s.start(x, temb, txt)[1:])


class Block(torch.nn.Module):
    def __init__(s):
        super().__init__()
        s.aggregation = torch.nn.Linear(2 * D, D)
        s.canon_agg = torch.nn.Linear(8, D)
        s.canon_out = torch.nn.Linear(D, 4)
        s.model = torch.nn.TransformerEncoder(torch.nn.TransformerEncoderLayer(D, H, FF, 0.1, "gelu"), 2)


def best_time(step, reps):
    step()  # warm-up, as bench_mdm
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        step()
        best = min(best, time.perf_counter() - t)
    return best


def mdm_step(bf16, B=64):
    m = MDMish().train()
    opt = torch.optim.AdamW(m.parameters(), 1e-4)
    x, te, tx, y = torch.randn(N, B, F), torch.randn(B, D), torch.randn(B, 512), torch.randn(N, B, F)
    ctx = (lambda: torch.autocast("cpu", dtype=torch.bfloat16)) if bf16 else contextlib.nullcontext

    def step():
        opt.zero_grad()
        with ctx():
            loss = ((m(x, te, tx) - y) ** 2).mean()
        loss.backward()
        opt.step()

    return step


def commdm_step(bf16, B=64):
    prior = MDMish().eval()
    for p in prior.parameters():
        p.requires_grad_(False)
    block = Block().train()
    opt = torch.optim.AdamW(block.parameters(), 1e-4)
    x, other, y = torch.randn(N + 1, B, F), torch.randn(N + 1, B, F), torch.randn(N + 1, B, F)
    te, tx = torch.randn(B, D), torch.randn(B, 512)
    ctx = (lambda: torch.autocast("cpu", dtype=torch.bfloat16)) if bf16 else contextlib.nullcontext

    def step():
        opt.zero_grad()
        with ctx():
            mid, mid_o = prior.start(x[1:], te, tx), prior.start(other[1:], te, tx)  # (N+1, B, D) each
            h = block.aggregation(torch.cat([mid, mid_o], 2))
            c = block.canon_agg(torch.cat([x[0, :, :4], other[0, :, :4]], 1))
            z = block.model(torch.cat([c[None], h], 0).float())  # (N+2, B, D)
            canon = torch.nn.functional.pad(block.canon_out(z[0]), (0, F - 4))
            out = torch.cat([canon[None], prior.out((mid + z[1:])[1:])], 0)
            loss = ((out.float() - y) ** 2).mean()
        loss.backward()
        opt.step()

    return step


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--only", default="")
    ap.add_argument("--memory", action="store_true")
    ap.add_argument("--reps", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    cases = {"mdm": lambda: mdm_step(False), "mdm_bf16": lambda: mdm_step(True),
             "commdm": lambda: commdm_step(False), "commdm_bf16": lambda: commdm_step(True)}
    names = [a.only] if a.only else ["mdm_bf16", "commdm", "commdm_bf16"]
    for name in names:
        step = cases[name]()
        if a.memory:
            step()
            print(f"{name} peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB", flush=True)
        else:
            print(f"{name} train step batch 64: {best_time(step, a.reps) * 1e3:.1f} ms", flush=True)


if __name__ == "__main__":
    main()
