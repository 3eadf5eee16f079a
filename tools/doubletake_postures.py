#!/usr/bin/env python3
"""What the handshakes carry into the intervals DoubleTake loses (a posture, a turn, a speed).

Reads the long motions `eval doubletake --dump DIR` wrote, its `--json` and the corpus it ran on.
For the first take and for DoubleTake it prints every middle interval that naive gets right and the
method does not: its family and its neighbours', its pelvis height on its own (scored) first,
lowest and last frames, how far it turns (the range of its hips' heading) and its mean root speed,
beside naive's, and a cause where one of these applies:
  - posture: it starts or ends seated (pelvis below --seated m) where naive's does not;
  - turn: otherwise, it turns more than --turn degrees beyond naive's;
  - speed: otherwise, its mean root speed differs from naive's by more than --speed m/s.
Then, per method:
  - the middle intervals lost and gained against naive, and how many of the lost ones have each cause;
  - the middle intervals whose own frames start seated where naive's do not;
  - the handshakes in which the pelvis crosses --seated: a sit or a get-up inside the frames two
    neighbours share, which the evaluator never sees (for naive, the same frames are the last 20
    sampled for the interval before, which nothing scores either);
  - by the family of the interval before: middle intervals, lost and gained.
A caption that several families share (in the procedural corpus, some jog and run captions) is
shown as "jog|run".

    python3 tools/doubletake_postures.py --dump DIR --json EVAL.json --data CORPUS

Needs numpy and h5py (Debian: python3-numpy python3-h5py)."""
import argparse
import collections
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


def fail(what, expected, e):
    sys.exit(f"doubletake_postures: {what}: expected {expected} ({e})")


def caption_families(data):
    """Each caption of the corpus's texts/ mapped to its clips' families (families.txt), "a|b" when
    clips of several families share it."""
    path = os.path.join(data, "families.txt")
    try:
        with open(path) as f:
            fam = dict(line.split() for line in f if line.strip())
    except (OSError, ValueError) as e:
        fail(path, "'NAME FAMILY' lines", e)
    families = collections.defaultdict(set)
    texts = os.path.join(data, "texts")
    try:
        for name in os.listdir(texts):
            with open(os.path.join(texts, name)) as f:
                for line in f:
                    if line.strip():
                        families[line.strip().split("#")[0]].add(fam.get(name[:-4], "?"))
    except OSError as e:
        fail(texts, "the corpus's caption files", e)
    return {c: "|".join(sorted(v)) for c, v in families.items()}


def read_sequence(path, intervals):
    """The captions; per interval its own frames' (pelvis heights, heading range in degrees, mean
    root speed in m/s); and each handshake's pelvis heights."""
    try:
        with h5py.File(path, "r") as f:
            joints, seg, kind = f["joints"][0], f["segment"][:], f["frame_kind"][:]
            fps = float(f.attrs["fps"])
            texts = [t.decode() if isinstance(t, bytes) else str(t) for t in f.attrs["texts"]]
    except (OSError, KeyError) as e:
        fail(path, "a motion file from eval doubletake --dump", e)
    if len(texts) != intervals:
        sys.exit(f"doubletake_postures: {path}: expected {intervals} texts (the JSON's intervals), found {len(texts)}")
    y = joints[:, 0, 1]
    across = joints[:, 1] - joints[:, 2]  # left hip - right hip (SMPL order)
    yaw = np.degrees(np.unwrap(np.arctan2(across[:, 2], across[:, 0])))
    own = []
    for k in range(intervals):
        i = np.where((seg == k) & (kind != HANDSHAKE))[0]
        if len(i) < 2:
            sys.exit(f"doubletake_postures: {path}: interval {k} has {len(i)} own frames; expected at least 2")
        step = np.linalg.norm(np.diff(joints[i][:, 0][:, [0, 2]], axis=0), axis=1)
        own.append((y[i], float(np.ptp(yaw[i])), float(step.mean() * fps)))
    shakes = [y[(seg == k) & (kind == HANDSHAKE)] for k in range(intervals - 1)]
    return texts, own, shakes


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n    python3")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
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
        right = {m["method"]: m["intervals"]["right"] for m in ev["methods"]}
    except (OSError, ValueError, KeyError, TypeError) as e:
        fail(a.json, "the JSON of eval doubletake --json", e)
    for m in METHODS:
        if m not in right or len(right[m]) != K * S:
            sys.exit(f"doubletake_postures: {a.json}: expected method {m} with {K * S} per-interval entries")
    fam = caption_families(a.data)
    family = lambda text: fam.get(text, "?")  # noqa: E731
    seqs = {m: [read_sequence(os.path.join(a.dump, f"{m}_{s}.h5"), K) for s in range(S)] for m in METHODS}
    seated = lambda height: bool(height < a.seated)  # noqa: E731

    def sits_in_handshakes(m):
        return sum(1 for s in range(S) for h in seqs[m][s][2]
                   if len(h) and (h.min() < a.seated) != (h.max() < a.seated))

    for m in METHODS[1:]:
        print(f"{m}: middle intervals naive gets right and {m} does not")
        causes = collections.Counter()  # of the lost intervals
        seated_start = 0
        by_prev = collections.defaultdict(lambda: [0, 0, 0])  # family before -> middle intervals, lost, gained
        for s in range(S):
            texts, own, _ = seqs[m][s]
            _, naive_own, _ = seqs["naive"][s]
            for k in range(1, K - 1):
                (y, turn, speed), (yn, turn_n, speed_n) = own[k], naive_own[k]
                was, now = right["naive"][s * K + k], right[m][s * K + k]
                lost, gained = bool(was and not now), bool(now and not was)
                prev = by_prev[family(texts[k - 1])]
                prev[0], prev[1], prev[2] = prev[0] + 1, prev[1] + lost, prev[2] + gained
                starts_seated = seated(y[0]) and not seated(yn[0])
                seated_start += starts_seated
                if not lost:
                    continue
                cause = ("posture" if starts_seated or (seated(y[-1]) and not seated(yn[-1]))
                         else "turn" if turn > turn_n + a.turn
                         else "speed" if abs(speed - speed_n) > a.speed else "")
                causes[cause or "none"] += 1
                print(f"  seq {s} interval {k:2d} {family(texts[k]):15s} after {family(texts[k - 1]):15s} "
                      f"before {family(texts[k + 1]):15s} {len(y):3d} frames, pelvis {y[0]:.2f}/{y.min():.2f}/"
                      f"{y[-1]:.2f} m, turns {turn:3.0f}°, {speed:.2f} m/s (naive {yn[0]:.2f}/{yn.min():.2f}/"
                      f"{yn[-1]:.2f}, {turn_n:3.0f}°, {speed_n:.2f})" + (f"  {cause}" if cause else ""))
        lost, gained = sum(v[1] for v in by_prev.values()), sum(v[2] for v in by_prev.values())
        print(f"  {lost} lost, {gained} gained; causes of the lost: {causes['posture']} posture, {causes['turn']} turn, "
              f"{causes['speed']} speed, {causes['none']} none of these")
        print(f"  {seated_start} middle intervals start seated where naive's do not; {sits_in_handshakes(m)} of "
              f"{S * (K - 1)} handshakes hold a sit or a get-up (naive's frames there: {sits_in_handshakes('naive')})")
        print("  by the family of the interval before: middle intervals, lost, gained")
        for f, (n, l, g) in sorted(by_prev.items(), key=lambda kv: (kv[1][2] - kv[1][1]) / kv[1][0]):
            print(f"    {f:15s} {n:4d} {l:4d} {g:4d}")


if __name__ == "__main__":
    main()
