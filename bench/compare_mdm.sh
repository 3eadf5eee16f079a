#!/usr/bin/env bash
# The MDM denoiser against PyTorch, side by side in one run: builds bench_mdm (Release, if
# needed), runs it and ../shared/peer/torch_mdm_step.py (Debian python3-torch) with the same
# thread count on the same shapes, and prints times and the speed-up of priormdm over PyTorch.
# Usage: bench/compare_mdm.sh   (env: THREADS=2, BUILD_DIR=build, PEER=path/to/torch_mdm_step.py)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${BUILD_DIR:-$root/build}"
threads="${THREADS:-2}"
peer="${PEER:-$root/../shared/peer/torch_mdm_step.py}"
[[ -f "$build/CMakeCache.txt" ]] || cmake -S "$root" -B "$build" >/dev/null
cmake --build "$build" -j2 --target bench_mdm >/dev/null
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
OMP_NUM_THREADS="$threads" "$build/bench/bench_mdm" --benchmark_format=json --benchmark_min_time=1 >"$tmp/ours.json"
/usr/bin/python3 "$peer" "$threads" >"$tmp/torch.txt"
/usr/bin/python3 - "$tmp/ours.json" "$tmp/torch.txt" "$threads" <<'PY'
import json, re, sys
ours = {}
for b in json.load(open(sys.argv[1]))["benchmarks"]:
    name = re.sub(r"/iterations:\d+", "", b["run_name"].removesuffix("/real_time"))
    ours[name] = None if b.get("error_occurred") else (b["real_time"], b.get("GFLOP/s"))
torch = {}
for line in open(sys.argv[2]):
    m = re.match(r"(infer|train) step batch (\d+)( bf16 autocast)?: ([\d.]+) ms", line)
    if m and not m.group(3):
        torch[("BM_mdm_forward" if m.group(1) == "infer" else "BM_mdm_train_step") + "/B:" + m.group(2)] = float(m.group(4))
print(f"MDM denoiser (D 512, 8 layers, T 196), {sys.argv[3]} threads, fp32")
print(f"{'benchmark':28} {'priormdm ms':>12} {'GFLOP/s':>8} {'PyTorch ms':>11} {'speed-up':>9}")
for name, r in ours.items():
    t = torch.get(name)
    if r is None:
        print(f"{name:28} {'ERROR':>12}")
        continue
    print(f"{name:28} {r[0]:12.1f} {r[1] or 0:8.1f} {t if t else float('nan'):11.1f} {(t / r[0]) if t else float('nan'):8.2f}x")
PY
