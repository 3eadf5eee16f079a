#!/usr/bin/env bash
# One command for the kernel comparison: builds bench_kernels (Release, if needed), runs it and
# bench/torch_kernels.py on the same shapes with the same thread count, and prints one table:
# benchmark, our GFLOP/s, PyTorch's (default path and oneDNN), the ratios, and the fraction of peak.
# Not a regression gate: it prints numbers, it fails only if something does not build or run.
#
# Usage: bench/compare_kernels.sh [benchmark filter regex]   (env: THREADS=2, PEAK_GFLOPS=325,
#        BUILD_DIR=build, MIN_TIME=0.5, REPS=3)
# The 2 cores are shared, so both sides report the best of REPS windows of MIN_TIME seconds, each
# the mean over the calls in it (Google Benchmark repetitions; the same in bench/torch_kernels.py).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${BUILD_DIR:-$root/build}"
threads="${THREADS:-2}"
peak="${PEAK_GFLOPS:-325}"  # measured fp32 FMA peak of this machine's 2 cores
filter="${1:-.}"
min_time="${MIN_TIME:-0.5}"
reps="${REPS:-3}"

if [[ ! -f "$build/CMakeCache.txt" ]]; then cmake -S "$root" -B "$build" >/dev/null; fi
cmake --build "$build" -j2 --target bench_kernels >/dev/null

tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
OMP_NUM_THREADS="$threads" "$build/bench/bench_kernels" --benchmark_filter="$filter" \
  --benchmark_min_time="$min_time" --benchmark_repetitions="$reps" --benchmark_format=json >"$tmp/ours.json"
/usr/bin/python3 "$root/bench/torch_kernels.py" --threads "$threads" --filter "$filter" --reps "$reps" \
  --min-time "$min_time" >"$tmp/torch.jsonl"

/usr/bin/python3 - "$tmp/ours.json" "$tmp/torch.jsonl" "$peak" "$threads" <<'EOF'
import json, sys

ours_path, torch_path, peak, threads = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4]
ours = {}
for b in json.load(open(ours_path))["benchmarks"]:
    name = b["run_name"].removesuffix("/real_time")
    if b.get("error_occurred"):
        ours[name] = None
        print(f"ERROR {name}: {b.get('error_message')}", file=sys.stderr)
    elif b.get("run_type", "iteration") == "iteration":
        ours[name] = max(ours.get(name) or 0.0, b["GFLOP/s"])
theirs = {}
for line in open(torch_path):
    r = json.loads(line)
    theirs[(r["name"], r["impl"])] = r["GFLOP/s"]

def fmt(x, spec):
    return format(x, spec) if x is not None else "-"

rows = [("benchmark", "ours", "torch", "oneDNN", "ours/torch", "ours/oneDNN", "ours/peak")]
for name, g in ours.items():
    t, d = theirs.get((name, "torch")), theirs.get((name, "onednn"))
    rows.append((name, fmt(g, ".1f"), fmt(t, ".1f"), fmt(d, ".1f"),
                 fmt(g / t if g and t else None, ".2f"), fmt(g / d if g and d else None, ".2f"),
                 fmt(g / peak if g else None, ".0%")))
widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
print(f"GFLOP/s with {threads} threads; peak {peak:.0f} GFLOP/s; torch = default path "
      "(system BLAS), oneDNN = torch's mkldnn linear")
for i, r in enumerate(rows):
    print("  ".join(c.ljust(w) if j == 0 else c.rjust(w) for j, (c, w) in enumerate(zip(r, widths))))
    if i == 0:
        print("  ".join("-" * w for w in widths))
EOF
