#!/usr/bin/env python3
"""Draws a training loss log (the CSV `train prior` writes beside its checkpoint: step,loss) as an
SVG line chart: the raw loss in light grey, a 100-step running mean on top, log-scaled y.

    python3 tools/plot_loss.py CKPT.h5.loss.csv docs/prior_loss.svg [--title TEXT]

Plain Python (no numpy or matplotlib), so it runs on a bare Debian."""
import argparse
import csv
import math
import sys


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("csv")
    ap.add_argument("svg")
    ap.add_argument("--title", default="train prior: x0 MSE")
    ap.add_argument("--window", type=int, default=100)
    a = ap.parse_args()
    steps, loss = [], []
    with open(a.csv, newline="") as f:
        for n, row in enumerate(csv.reader(f), 1):
            if n == 1 and row and not row[0].strip().isdigit():
                continue  # header
            try:
                s, v = int(row[0]), float(row[1])
            except (ValueError, IndexError):
                sys.exit(f"{a.csv}:{n}: expected 'step,loss', got {row!r}")
            if v > 0 and math.isfinite(v):
                steps.append(s)
                loss.append(v)
    if len(steps) < 2:
        sys.exit(f"{a.csv}: fewer than two loss values")
    mean, acc = [], 0.0
    for i, v in enumerate(loss):
        acc += v
        if i >= a.window:
            acc -= loss[i - a.window]
        mean.append(acc / min(i + 1, a.window))
    W, H, L, R, T, B = 720, 360, 64, 16, 32, 40
    lo, hi = math.log10(min(loss)), math.log10(max(loss))
    x0, x1 = steps[0], steps[-1]
    px = lambda s: L + (s - x0) / max(1, x1 - x0) * (W - L - R)
    py = lambda v: T + (hi - math.log10(v)) / max(1e-9, hi - lo) * (H - T - B)
    path = lambda ys: " ".join(f"{px(s):.1f},{py(v):.1f}" for s, v in zip(steps, ys))
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
           f'<rect width="{W}" height="{H}" fill="white"/>',
           f'<text x="{L}" y="20" font-size="14">{a.title}</text>']
    for e in range(math.floor(lo), math.ceil(hi) + 1):
        for m in (1, 2, 5):
            v = m * 10 ** e
            if lo <= math.log10(v) <= hi:
                y = py(v)
                out.append(f'<line x1="{L}" x2="{W - R}" y1="{y:.1f}" y2="{y:.1f}" stroke="#eee"/>')
                out.append(f'<text x="{L - 6}" y="{y + 4:.1f}" text-anchor="end">{v:g}</text>')
    for k in range(6):
        s = x0 + (x1 - x0) * k / 5
        out.append(f'<text x="{px(s):.1f}" y="{H - B + 18}" text-anchor="middle">{int(s)}</text>')
    out.append(f'<text x="{(L + W - R) / 2}" y="{H - 6}" text-anchor="middle">step</text>')
    out.append(f'<polyline fill="none" stroke="#ccc" stroke-width="1" points="{path(loss)}"/>')
    out.append(f'<polyline fill="none" stroke="#1f77b4" stroke-width="2" points="{path(mean)}"/>')
    out.append(f'<text x="{W - R}" y="20" text-anchor="end" fill="#1f77b4">{a.window}-step mean; last {mean[-1]:.4f}</text>')
    out.append("</svg>")
    with open(a.svg, "w") as f:
        f.write("\n".join(out) + "\n")
    print(f"wrote {a.svg} ({len(steps)} steps)")


if __name__ == "__main__":
    main()
