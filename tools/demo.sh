#!/usr/bin/env bash
# The README's first command: installs the dependencies, builds, and generates a few motions with
# the built-in prior (data/models/prior.h5), writing the HDF5 motion file and the HTML viewer.
#   bash tools/demo.sh [OUT_DIR]     (default: demo/ in the repository, which git ignores)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-$root/demo}
bash "$root/tools/install_deps.sh"
bash "$root/tools/build.sh"
mkdir -p "$out"
"$root/build/priormdm" info
"$root/build/priormdm" generate \
  --text "a person walks forward" \
  --text "a person jumps in place" \
  --text "a person waves with the right hand" \
  --seconds 6 --samples 2 --seed 0 \
  --out "$out/generate.h5" --html "$out/generate.html"
echo "demo: motions in $out/generate.h5; open $out/generate.html in a browser to watch them"
