#!/usr/bin/env python3
"""What the handshakes carry into the intervals DoubleTake loses (a posture, a turn, a speed): reads the
long motions `eval doubletake --dump DIR` wrote and its `--json`, and prints, for each method, every
middle interval naive gets right and the method does not, with its neighbours' families and its
pelvis height on its own first, lowest and last frames, how far it turns (the range of its hips'
heading) and its mean root speed, beside naive's, then counts:
  - `seated start`: intervals whose own frames start seated (pelvis below --seated m) where naive's do not;
  - `posture-carried`: lost intervals that start or end seated where naive's do not;
  - `turn-carried`: the others that turn more than --turn degrees beyond naive's;
  - `speed-carried`: the others whose mean root speed differs from naive's by more than --speed m/s;
  - handshakes in which the pelvis crosses --seated (a sit or a get-up inside
    the frames the two neighbours share, which the evaluator never sees).

    python3 tools/doubletake_postures.py --dump DIR --json EVAL.json --data CORPUS

Needs numpy and h5py (Debian: python3-numpy python3-h5py)."""
import argparse
import json
import os
import sys

try:
    import h5py
    import numpy as np
except ImportError as e:  # a clear message, not a traceback
    sys.exit(f"doubletake_postures: needs numpy and h5py ({e}); apt-get install python3-numpy python3-h5py")

HANDSHAKE = 2  # data::kFrameHandshake
METHODS = ("naive", "first_take", "double_take")


def caption_families(data):
    """Each caption of the corpus's texts/ mapped to its clip's family (families.txt)."""
    path = os.path.join(data, "families.txt")
    try:
        with open(path) as f:
            fam = dict(line.split() for line in f if line.strip())
    except (OSError, ValueError) as e:
        sys.exit(f"doubletake_postures: {path}: expected 'NAME FAMILY' lines ({e})")
    out = {}
    texts = os.path.join(data, "texts")
    for name in sorted(os.listdir(texts)):
        with open(os.path.join(texts, name)) as f:
            for line in f:
                out.setdefault(line.split("#")[0], fam.get(name[:-4], "?"))
    return out


def read_sequence(path, intervals):
    """The captions; per interval, its own frames' pelvis heights, heading range (degrees) and mean
    root speed (m/s); and each handshake's pelvis heights."""
    try:
        with h5py.File(path, "r") as f:
            joints, seg, kind = f["joints"][0], f["segment"][:], f["frame_kind"][:]
            fps = float(f.attrs["fps"])
            texts = [t.decode() if isinstance(t, bytes) else str(t) for t in f.attrs["texts"]]
    except (OSError, KeyError) as e:
        sys.exit(f"doubletake_postures: {path}: expected a motion file from eval doubletake --dump ({e})")
    if len(texts) != intervals:
        sys.exit(f"doubletake_postures: {path}: expected {intervals} texts (the JSON's intervals), found {len(texts)}")
    y = joints[:, 0, 1]
    across = joints[:, 1] - joints[:, 2]  # left hip - right hip (SMPL order)
    yaw = np.degrees(np.unwrap(np.arctan2(across[:, 2], across[:, 0])))
    own = []
    for k in range(intervals):
        i = np.where((seg == k) & (kind != HANDSHAKE))[0]
        step = np.linalg.norm(np.diff(joints[i][:, 0][:, [0, 2]], axis=0), axis=1)
        own.append((y[i], float(np.ptp(yaw[i])), float(step.mean() * fps) if len(step) else 0.0))
    shakes = [y[(seg == k) & (kind == HANDSHAKE)] for k in range(intervals - 1)]
    return texts, own, shakes


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dump", required=True, help="the folder eval doubletake --dump wrote")
    ap.add_argument("--json", required=True, help="the same run's --json")
    ap.add_argument("--data", required=True, help="the corpus it ran on (families.txt, texts/)")
    ap.add_argument("--seated", type=float, default=0.65, help="pelvis height (m) below which a frame is seated")
    ap.add_argument("--turn", type=float, default=10, help="degrees of heading range beyond naive's that count as turning")
    ap.add_argument("--speed", type=float, default=0.5, help="m/s of mean root speed from naive's that count as a change")
    a = ap.parse_args()
    try:
        with open(a.json) as f:
            ev = json.load(f)
        K, S = ev["settings"]["intervals"], ev["settings"]["sequences"]
    except (OSError, ValueError, KeyError) as e:
        sys.exit(f"doubletake_postures: {a.json}: expected the JSON of eval doubletake --json ({e})")
    right = {m["method"]: m["intervals"]["right"] for m in ev["methods"]}
    for m in METHODS:
        if m not in right or len(right[m]) != K * S:
            sys.exit(f"doubletake_postures: {a.json}: expected method {m} with {K * S} per-interval entries")
    fam = caption_families(a.data)
    seqs = {m: [read_sequence(os.path.join(a.dump, f"{m}_{s}.h5"), K) for s in range(S)] for m in METHODS}
    seated = lambda v: bool(v < a.seated)  # noqa: E731  (a height)
    def sits_in_handshakes(m):
        return sum(1 for s in range(S) for h in seqs[m][s][2]
                   if len(h) and (h.min() < a.seated) != (h.max() < a.seated))

    for m in METHODS[1:]:
        print(f"{m}: middle intervals naive gets right and {m} does not")
        lost = gained = carried = turned = sped = seated_start = 0
        for s in range(S):
            texts, own, _ = seqs[m][s]
            _, naive_own, _ = seqs["naive"][s]
            for k in range(1, K - 1):
                (y, turn, speed), (yn, turn_n, speed_n) = own[k], naive_own[k]
                start, end = seated(y[0]), seated(y[-1])
                seated_start += bool(start and not seated(yn[0]))
                gained += bool(right[m][s * K + k] and not right["naive"][s * K + k])
                if not (right["naive"][s * K + k] and not right[m][s * K + k]):
                    continue
                lost += 1
                by_posture = (start and not seated(yn[0])) or (end and not seated(yn[-1]))
                by_turn = not by_posture and turn > turn_n + a.turn
                by_speed = not by_posture and not by_turn and abs(speed - speed_n) > a.speed
                carried, turned, sped = carried + by_posture, turned + by_turn, sped + by_speed
                print(f"  seq {s} interval {k:2d} {fam.get(texts[k], '?'):15s} after {fam.get(texts[k - 1], '?'):15s} "
                      f"before {fam.get(texts[k + 1], '?'):15s} {len(y):3d} frames, pelvis {y[0]:.2f}/{y.min():.2f}/"
                      f"{y[-1]:.2f} m, turns {turn:3.0f}°, {speed:.2f} m/s (naive {yn[0]:.2f}/{yn.min():.2f}/{yn[-1]:.2f}, "
                      f"{turn_n:3.0f}°, {speed_n:.2f})" + ("  posture" if by_posture else "  turn" if by_turn else
                                                            "  speed" if by_speed else ""))
        print(f"  {lost} lost ({gained} gained): {carried} posture-carried, {turned} turn-carried, {sped} speed-carried; {seated_start} intervals start seated where naive's "
              f"do not; {sits_in_handshakes(m)} of {S * (K - 1)} handshakes hold a sit or a get-up (naive's: "
              f"{sits_in_handshakes('naive')}, each its interval's own last frames)")


if __name__ == "__main__":
    main()
