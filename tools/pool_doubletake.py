#!/usr/bin/env python3
"""Pools `priormdm eval doubletake --json` files: each method's accuracy over all their intervals,
and its difference from naive's paired by interval, with the half-width of the normal 95 % interval
(1.96 * sd / sqrt(n), sd with n - 1), as train::paired_difference computes it for one file.

    tools/pool_doubletake.py docs/eval/doubletake_trans_emb_step19400_*.json

Needs each file's per-interval `right` lists (written since eval doubletake records them).
"""
import json
import math
import sys


def main(paths):
    if not paths:
        sys.exit("usage: pool_doubletake.py SCORES.json [SCORES.json ...]")
    right = {}
    for path in paths:
        with open(path) as f:
            scores = json.load(f)
        for m in scores["methods"]:
            r = m["intervals"].get("right")
            if r is None:
                sys.exit(f"{path}: method {m['method']} has no per-interval 'right' list "
                         "(written by eval doubletake since it records them; rerun it)")
            right.setdefault(m["method"], []).extend(r)
    naive = right.get("naive")
    if naive is None:
        sys.exit("no naive method in the files")
    n = len(naive)
    print(f"{len(paths)} files, {n} intervals")
    for name, r in right.items():
        if len(r) != n:
            sys.exit(f"method {name} has {len(r)} intervals, naive {n}")
        d = [a - b for a, b in zip(r, naive)]
        mean = sum(d) / n
        half = 1.96 * math.sqrt(sum((x - mean) ** 2 for x in d) / (n - 1) / n) if n > 1 else 0.0
        print(f"{name:12s} accuracy {100 * sum(r) / n:5.1f} %   against naive {100 * mean:+5.1f} ± {100 * half:.1f} points")


if __name__ == "__main__":
    main(sys.argv[1:])
