#!/usr/bin/python3
"""PyTorch's side of bench/compare's DoubleTake row: the same work as `priormdm double-take` on the
built-in prior's shape (an MDM with D 256, 4 layers, 4 heads, ff 512, F 263, text width 256, random
weights: time and memory do not depend on their values), written as a PyTorch user would write
spec §4: the first take's K rows with classifier-free guidance (conditional and unconditional rows
in one forward) and the handshakes cross-faded after every step, then the second take's K - 1
unconditional transition rows, inpainted with the code's soft mask from q_sample at step 899 of
1000, on a cosine process respaced to --steps (fixed-small variances). Prints the sampling time
and the process's peak resident memory:

    first take: <s> s, second take: <s> s, total <s> s
    peak RSS: <MB> MB

Usage: bench/torch_double_take.py [--intervals 92] [--frames 150] [--steps 10] [--max-rows 0]
       [--threads 2] [--bf16]
--max-rows bounds the rows of one forward as priormdm's --max-rows does (0: all rows at once, what
a plain PyTorch loop does; guided rows count twice).
"""
import argparse
import math
import resource
import time

import torch

D, FF, L, H, F, TXT, MAX_LEN = 256, 512, 4, 4, 263, 256, 196


class Mdm(torch.nn.Module):
    """MDM's trans_enc layout: timestep MLP + text projection as one leading token, input and output
    projections, sinusoidal positions, a post-norm GELU encoder."""

    def __init__(s):
        super().__init__()
        s.inp = torch.nn.Linear(F, D)
        s.t1, s.t2 = torch.nn.Linear(D, D), torch.nn.Linear(D, D)
        s.txt = torch.nn.Linear(TXT, D)
        s.enc = torch.nn.TransformerEncoder(torch.nn.TransformerEncoderLayer(D, H, FF, 0.1, "gelu"), L)
        s.out = torch.nn.Linear(D, F)
        pos = torch.arange(5000.0)[:, None]
        div = torch.exp(torch.arange(0, D, 2).float() * (-math.log(10000.0) / D))
        pe = torch.zeros(5000, D)
        pe[:, 0::2], pe[:, 1::2] = torch.sin(pos * div), torch.cos(pos * div)
        s.register_buffer("pe", pe)

    def forward(s, x, t, text, uncond):
        """x (B, T, F), t (B,) timesteps, text (B, TXT), uncond (B,) bool -> x0 (B, T, F)."""
        temb = s.pe[t]
        cond = s.t2(torch.nn.functional.silu(s.t1(temb))) + s.txt(text * (~uncond)[:, None].float())
        h = torch.cat([cond[None], s.inp(x).transpose(0, 1)], 0)
        h = h + s.pe[: h.shape[0], None]
        return s.out(s.enc(h)[1:]).transpose(0, 1)


def process(steps, T=1000):
    """A cosine process respaced to `steps` evenly spaced timesteps (space_timesteps(T, [steps]))."""
    f = lambda u: math.cos((u / T + 0.008) / 1.008 * math.pi / 2) ** 2
    betas = [min(1 - f(i + 1) / f(i), 0.999) for i in range(T)]
    abar, acc = [], 1.0
    for b in betas:
        acc *= 1 - b
        abar.append(acc)
    frac = (T - 1) / (steps - 1) if steps > 1 else 0
    use = sorted({round(i * frac) for i in range(steps)})
    ab = torch.tensor([abar[i] for i in use], dtype=torch.float64)
    prev = torch.cat([torch.ones(1, dtype=torch.float64), ab[:-1]])
    beta = 1 - ab / prev
    var = beta * (1 - prev) / (1 - ab)
    return {"t": torch.tensor(use), "abar": ab, "c1": beta * prev.sqrt() / (1 - ab),
            "c2": (1 - prev) * (1 - beta).sqrt() / (1 - ab), "logvar": torch.log(torch.cat([var[1:2], var[1:]]))}


def forward_chunks(model, x, t, text, uncond, rows):
    if rows <= 0 or x.shape[0] <= rows:
        return model(x, t, text, uncond)
    return torch.cat([model(x[a:a + rows], t[a:a + rows], text[a:a + rows], uncond[a:a + rows])
                      for a in range(0, x.shape[0], rows)])


def sample(model, p, x, denoise, first, after_step, gen):
    for i in range(first, -1, -1):
        x0 = denoise(x, int(p["t"][i]))
        mean = float(p["c1"][i]) * x0 + float(p["c2"][i]) * x
        x = mean + (math.exp(0.5 * float(p["logvar"][i])) * torch.randn(x.shape, generator=gen) if i > 0 else 0)
        after_step(x)
    return x


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--intervals", type=int, default=92)
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--max-rows", type=int, default=0)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--bf16", action="store_true", help="torch.autocast(bf16) around the forwards")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    model = Mdm().eval()
    K, n, h, b, s = a.intervals, a.frames, 20, 10, 2.5
    assert K >= 2 and 2 * h + 2 * b + 10 <= n <= MAX_LEN
    p = process(a.steps)
    text = torch.randn(K, TXT)
    ctx = torch.autocast("cpu", dtype=torch.bfloat16) if a.bf16 else torch.autocast("cpu", enabled=False)

    def guided(x, t):
        rows = torch.cat([x, x])
        uncond = torch.cat([torch.zeros(K, dtype=torch.bool), torch.ones(K, dtype=torch.bool)])
        with torch.no_grad(), ctx:
            out = forward_chunks(model, rows, torch.full((2 * K,), t), torch.cat([text, text]), uncond, a.max_rows).float()
        c, u = out[:K], out[K:]
        return u + s * (c - u)

    ramp = torch.arange(h, dtype=torch.float32)[None, :, None] / h

    def blend(x):  # every interval has n frames: the handshake is x[i-1][n-h:n] and x[i][0:h]
        tau = (1 - ramp) * x[:-1, n - h:n] + ramp * x[1:, :h]
        x[:-1, n - h:n] = tau
        x[1:, :h] = tau

    t0 = time.perf_counter()
    x = sample(model, p, torch.randn((K, n, F), generator=gen), guided, len(p["t"]) - 1, blend, gen)
    t1 = time.perf_counter()

    m = n - 2 * h
    n2 = 2 * m + h
    rows = torch.cat([x[:-1, h:h + m], x[:-1, n - h:n], x[1:, h:h + m]], 1)  # [mid_i | handshake | mid_i+1]
    mask = torch.ones(n2)
    mask[m - b:m] = torch.arange(0.85, 0, -0.85 / b)[:b]
    mask[m + h:m + h + b] = torch.arange(0, 0.85, 0.85 / b)[:b]
    mask = mask[None, :, None]

    def inpainted(y, t):
        with torch.no_grad(), ctx:
            out = forward_chunks(model, y, torch.full((K - 1,), t), torch.zeros(K - 1, TXT),
                                 torch.ones(K - 1, dtype=torch.bool), a.max_rows).float()
        return mask * rows + (1 - mask) * out

    first = max(0, len(p["t"]) - 1 - round(100 * a.steps / 1000))
    ab = float(p["abar"][first])
    y = math.sqrt(ab) * rows + math.sqrt(1 - ab) * torch.randn(rows.shape, generator=gen)
    y = sample(model, p, y, inpainted, first, lambda _: None, gen)
    x[:-1, h + m - b:n] = y[:, m - b:m + h]
    x[1:, :h + b] = y[:, m:m + h + b]
    out = torch.cat([x[0]] + [x[i, h:] for i in range(1, K)])
    assert out.shape[0] == K * n - (K - 1) * h and torch.isfinite(out).all()
    t2 = time.perf_counter()
    print(f"first take: {t1 - t0:.2f} s, second take: {t2 - t1:.2f} s, total {t2 - t0:.2f} s")
    print(f"peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.1f} MB")


if __name__ == "__main__":
    main()
