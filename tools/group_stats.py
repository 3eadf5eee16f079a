#!/usr/bin/env python3
"""Per-scene statistics of a multi-person sample, from `priormdm two-person --npy FILE`.

For every scene: each person's walking direction (degrees, from the first to the last frame's
pelvis on the ground plane) and distance walked, and for every two persons the closest approach of
their pelvises on the ground plane and the fraction of frames closer than --overlap metres (the
interpenetration test of `eval commdm`). Pure Python (no numpy), so it runs on the CI image.

    build/priormdm two-person --text "three people walk side by side" --persons 3 --samples 2 \
        --seed 0 --out /tmp/g.h5 --npy /tmp/g.npy
    python3 tools/group_stats.py /tmp/g.npy
"""
import argparse
import ast
import math
import struct
import sys


def load_npy(path):
    """A little-endian float32 .npy (version 1 or 2) -> (shape, flat tuple of values)."""
    with open(path, "rb") as f:
        raw = f.read()
    if raw[:6] != b"\x93NUMPY":
        raise SystemExit(f"{path}: not a .npy file (no \\x93NUMPY magic)")
    major = raw[6]
    if major == 1:
        header_len, start = struct.unpack("<H", raw[8:10])[0], 10
    elif major in (2, 3):
        header_len, start = struct.unpack("<I", raw[8:12])[0], 12
    else:
        raise SystemExit(f"{path}: unsupported .npy version {major}")
    header = ast.literal_eval(raw[start:start + header_len].decode("latin1"))
    if header.get("descr") != "<f4" or header.get("fortran_order"):
        raise SystemExit(f"{path}: expected little-endian float32 in C order, got {header}")
    shape = tuple(header["shape"])
    n = math.prod(shape)
    body = raw[start + header_len:]
    if len(body) < 4 * n:
        raise SystemExit(f"{path}: truncated: expected {4 * n} bytes of data for shape {shape}, got {len(body)}")
    return shape, struct.unpack(f"<{n}f", body[:4 * n])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("npy", help="joints (S, P, T, 22, 3) as `two-person --npy` writes them")
    ap.add_argument("--overlap", type=float, default=0.3, help="pelvis distance that counts as overlapping (m)")
    args = ap.parse_args()
    shape, d = load_npy(args.npy)
    if len(shape) != 5 or shape[3] != 22 or shape[4] != 3:
        raise SystemExit(f"{args.npy}: expected joints of shape (S, P, T, 22, 3), got {shape}")
    S, P, T, J, _ = shape

    def pelvis(s, p, t):
        i = (((s * P + p) * T + t) * J) * 3
        return d[i], d[i + 2]  # x, z (y is up)

    for s in range(S):
        walks = []
        for p in range(P):
            (x0, z0), (x1, z1) = pelvis(s, p, 0), pelvis(s, p, T - 1)
            walks.append(f"p{p} {math.degrees(math.atan2(x1 - x0, z1 - z0)):+.0f} deg {math.hypot(x1 - x0, z1 - z0):.1f} m")
        pairs = []
        for a in range(P):
            for b in range(a + 1, P):
                dist = [math.dist(pelvis(s, a, t), pelvis(s, b, t)) for t in range(T)]
                close = sum(x < args.overlap for x in dist) / T
                pairs.append(f"{a}-{b} closest {min(dist):.2f} m, {100 * close:.0f} % under {args.overlap:g} m")
        print(f"scene {s}: " + ", ".join(walks) + " | " + "; ".join(pairs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
